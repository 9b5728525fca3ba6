"""Saving that cannot destroy a map, loading that cannot run code or blow up, and input guard rails."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import binom

from semgraph.conceptual import ConceptualMap, MapFormatError, QueryError, load_map, save_map
from semgraph.conceptual.observation_models import MAX_COUNT_LIMIT, MAX_DETECTIONS, detection_likelihood

ROOT = Path(__file__).resolve().parents[2]


def small_map() -> ConceptualMap:
    cmap = ConceptualMap("office")
    cmap.add_room("a", places=["p1"])
    cmap.add_room("b", places=["p2"])
    cmap.connect_rooms("a", "b")
    cmap.set_place_property("p1", "appearance", "kitchen")
    cmap.set_place_property("p2", "appearance", "office")
    cmap.infer()
    return cmap


# ----------------------------------------------------------------------------- atomic save
@pytest.mark.parametrize("failing", ["fsync", "replace", "write"])
def test_a_failing_save_leaves_the_old_map_loadable(tmp_path, monkeypatch, failing):
    path = tmp_path / "map.json"
    cmap = small_map()
    save_map(cmap, path)
    before = path.read_bytes()
    cmap.add_room("c", places=["p3"])
    cmap.set_place_property("p3", "appearance", "hallway")

    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    if failing == "write":
        real_fdopen = os.fdopen

        class FillsUp:  # the first 100 bytes go out, then the disk is full
            def __init__(self, fh):
                self.fh = fh

            def __enter__(self):
                return self

            def __exit__(self, *exc):
                self.fh.close()

            def write(self, data):
                if self.fh.tell() >= 100:
                    disk_full()
                return self.fh.write(bytes(data)[:100])

            def __getattr__(self, name):
                return getattr(self.fh, name)

        monkeypatch.setattr(os, "fdopen", lambda *a, **k: FillsUp(real_fdopen(*a, **k)))
    else:
        monkeypatch.setattr(os, failing, disk_full)
    with pytest.raises(OSError, match="No space left"):
        save_map(cmap, path)
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert set(load_map(path).rooms) == {"a", "b"}
    assert [p.name for p in tmp_path.iterdir()] == ["map.json"]  # no temp file left behind


def test_save_keeps_the_file_mode_and_replaces_content(tmp_path):
    path = tmp_path / "map.json"
    save_map(small_map(), path)
    os.chmod(path, 0o640)
    cmap = small_map()
    cmap.add_room("c")
    save_map(cmap, path)
    assert (path.stat().st_mode & 0o777) == 0o640
    assert "c" in load_map(path).rooms


def test_killing_a_save_mid_write_leaves_the_old_map_loadable(tmp_path):
    """SIGKILL a process that keeps re-saving a large map (several MB), at several moments; the
    file on disk is always a complete map (the old one or the new one), never truncated."""
    path = tmp_path / "map.json"
    script = textwrap.dedent(f"""
        import sys
        from semgraph.conceptual import ConceptualMap, save_map
        cmap = ConceptualMap("office")
        for i in range(300):
            cmap.add_room(f"r{{i}}", places=[f"p{{i}}"])
            cmap.set_place_property(f"p{{i}}", "appearance", "office")
            if i:
                cmap.connect_rooms(f"r{{i - 1}}", f"r{{i}}")
        cmap.infer()
        save_map(cmap, {str(path)!r})
        print("saved", flush=True)
        while True:
            save_map(cmap, {str(path)!r})
    """)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, env=env, text=True)
    try:
        assert proc.stdout.readline().strip() == "saved"
        size = path.stat().st_size
        assert size > 100_000  # large enough that a save takes many write calls
        rng = np.random.default_rng(0)
        for _ in range(3):  # sample the file while saves are under way
            time.sleep(float(rng.uniform(0.05, 0.4)))
            assert len(load_map(path).rooms) == 300
        time.sleep(float(rng.uniform(0.05, 0.3)))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert len(load_map(path).rooms) == 300
    leftovers = [p for p in tmp_path.iterdir() if p.name != "map.json"]
    assert all(p.name.startswith(".map.json.") for p in leftovers)  # at most the killed temp file


# ----------------------------------------------------------------------------- loading
def test_deeply_nested_json_is_a_clear_error(tmp_path):
    path = tmp_path / "deep.json"
    path.write_text('{"rooms": [], "description": ' + "[" * 200_000 + "]" * 200_000 + "}")
    with pytest.raises(MapFormatError, match="nested too deeply"):
        load_map(path)


def test_loading_never_executes_code(tmp_path):
    marker = tmp_path / "pwned"
    payload = {"rooms": [{"id": "a"}], "description": f"__import__('os').system('touch {marker}')",
               "ontology": "office"}
    path = tmp_path / "map.json"
    path.write_text(json.dumps(payload))
    load_map(path)
    assert not marker.exists()
    # a pickle is not a map file
    import pickle

    class Boom:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    path.write_bytes(pickle.dumps(Boom()))
    with pytest.raises(MapFormatError):
        load_map(path)
    assert not marker.exists()


def test_huge_max_count_is_refused_quickly_naming_the_key(tmp_path):
    path = tmp_path / "map.json"
    path.write_text(json.dumps({"settings": {"max_count": 10_000_000}, "rooms": [{"id": "a"}]}))
    with pytest.raises(MapFormatError, match=r"settings\.max_count.*1000"):
        load_map(path)  # refused before any table is built (it took 4.7 GB before)
    with pytest.raises(ValueError, match="max_count"):
        ConceptualMap("office", max_count=MAX_COUNT_LIMIT + 1)
    with pytest.raises(ValueError, match="max_count"):
        ConceptualMap("office", max_count=2.5)


def test_huge_detection_counts_are_fast_or_refused(tmp_path):
    cmap = small_map()
    before = cmap.expected_count("a", "computer")
    cmap.observe_objects("a", "computer", 10**9)  # absurd but well defined: many false alarms (the
    # old loop over every split of the detections would spin here)
    dist = cmap.object_count("a", "computer").probabilities
    assert np.all(np.isfinite(dist)) and dist.sum() == pytest.approx(1.0)
    assert cmap.expected_count("a", "computer") > before  # more detections never lower the count
    with pytest.raises(ValueError, match="limit"):
        cmap.observe_objects("a", "computer", 10**12)
    path = tmp_path / "map.json"
    path.write_text(json.dumps({"rooms": [{"id": "a"}],
                                "objects": [{"room": "a", "class": "computer", "detected": 10**12}]}))
    with pytest.raises(MapFormatError, match=r"objects\[0\].*limit"):
        load_map(path)


def _brute_detection(d, tp, tn, max_count, r=0.5):
    """p(d | n) summed over every split of d into true detections and false alarms."""
    out = np.zeros(max_count + 1)
    for k in range(d + 1):
        m = d - k
        p_fa = tn if m == 0 else (1 - tn) * (1 - r) * r ** (m - 1)
        out += binom.pmf(k, np.arange(max_count + 1), tp) * p_fa
    return out


@settings(max_examples=60, deadline=None)
@given(d=st.integers(0, 60), tp=st.floats(0.05, 1.0), tn=st.floats(0.0, 1.0), max_count=st.integers(1, 20))
def test_detection_likelihood_equals_the_full_sum(d, tp, tn, max_count):
    brute = _brute_detection(d, tp, tn, max_count)
    if not brute.max() > 1e-250:
        return
    got = detection_likelihood(d, tp, tn, max_count)
    np.testing.assert_allclose(got / got.max(), brute / brute.max(), rtol=1e-9, atol=1e-12)
    if brute.max() > 1e-200:  # representable: the absolute probabilities p(d | n)
        np.testing.assert_allclose(got, brute, rtol=1e-9, atol=1e-300)


def test_detection_limit_constant():
    with pytest.raises(ValueError, match="limit"):
        detection_likelihood(MAX_DETECTIONS + 1, 0.7, 0.9)
    with pytest.raises(ValueError, match="whole number"):
        detection_likelihood(2.5, 0.7, 0.9)


# ----------------------------------------------------------------------------- queries
def test_conflicting_conditions_on_one_variable_are_an_error():
    cmap = small_map()
    with pytest.raises(QueryError, match="conflicting conditions on a.category"):
        cmap.query("P(a | a = kitchen, a = bathroom)")
    with pytest.raises(QueryError, match="conflicting"):
        cmap.query("P(b = office | a = kitchen, a.category = bathroom)")
    with pytest.raises(QueryError, match="conflicting"):
        cmap.query("P(computer in b | a.computer = 1, a.computer = 2)")
    # the same value twice is not a conflict
    assert cmap.query("P(a = kitchen | a = kitchen, a.category = kitchen)") == pytest.approx(1.0)
