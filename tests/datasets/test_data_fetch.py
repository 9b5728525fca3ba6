"""``semgraph data fetch`` against a local file:// mirror made from the real data folder (no network)."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest

from semgraph.cli import main
from semgraph.datasets.fetch import FetchError, fetch, load_manifest

pytestmark = pytest.mark.realdata


def _mirror(tmp_path: Path, shared_data: Path, names) -> str:
    """Lay the files of ``names`` out as BASE/OWNER/REPO/COMMIT/PATH, like raw.githubusercontent.com."""
    man = load_manifest()
    base = tmp_path / "mirror"
    for n in names:
        for e in man["datasets"][n]["files"]:
            dst = base / e["repo"] / e["commit"] / e["src"]
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(shared_data / e["path"], dst)
    return base.as_uri()


def test_manifest_matches_the_shared_data(shared_data):
    man = load_manifest()
    assert set(man["datasets"]) == {"uai2014", "libdai", "cogx", "cold", "floorplans", "ipa", "posegraphs", "carmen"}
    files = [e for d in man["datasets"].values() for e in d["files"]]
    assert len(files) == 632  # the data README's 633 files minus the README itself
    for e in files[::25]:  # spot check against an independent hash of the real file
        assert hashlib.sha256((shared_data / e["path"]).read_bytes()).hexdigest() == e["sha256"]


def test_fetch_from_mirror_layout_verify_and_skip(tmp_path, shared_data):
    url = _mirror(tmp_path, shared_data, ["libdai", "posegraphs"])
    dest = tmp_path / "data"
    rep = fetch(dest, ["libdai", "posegraphs"], base_url=url, progress=False)
    assert len(rep.downloaded) == 19 and not rep.present
    for rel in ("libdai/testfast.fg", "posegraphs/python-graphslam/input_INTEL_optimized.g2o",
                "posegraphs/submapping/M3500_P_toro.graph"):
        assert (dest / rel).read_bytes() == (shared_data / rel).read_bytes()
    assert not list(dest.rglob("*.part"))
    again = fetch(dest, ["libdai"], base_url=url, progress=False)
    assert not again.downloaded and len(again.present) == 11


def test_fetch_resumes_a_partial_download(tmp_path, shared_data):
    url = _mirror(tmp_path, shared_data, ["carmen"])
    dest = tmp_path / "data"
    rel = "carmen/intel-corrected.log.gz"
    full = (shared_data / rel).read_bytes()
    part = dest / (rel + ".part")
    part.parent.mkdir(parents=True)
    part.write_bytes(full[: len(full) // 3])
    rep = fetch(dest, ["carmen"], base_url=url, progress=False)
    assert rel in rep.resumed and (dest / rel).read_bytes() == full
    assert rep.bytes == sum(e["size"] for e in load_manifest()["datasets"]["carmen"]["files"]) - len(full) // 3


def test_fetch_rejects_a_corrupt_file(tmp_path, shared_data):
    url = _mirror(tmp_path, shared_data, ["libdai"])
    man = load_manifest()
    e = next(e for e in man["datasets"]["libdai"]["files"] if e["path"] == "libdai/alarm.fg")
    bad = Path(url[len("file://"):]) / e["repo"] / e["commit"] / e["src"]
    data = bytearray(bad.read_bytes())
    data[100] ^= 1
    bad.write_bytes(bytes(data))
    dest = tmp_path / "data"
    with pytest.raises(FetchError, match=r"libdai/alarm.fg: downloaded .* sha256"):
        fetch(dest, ["libdai"], base_url=url, progress=False)
    assert not (dest / "libdai" / "alarm.fg").exists() and not (dest / "libdai" / "alarm.fg.part").exists()


def test_cli_fetch_and_errors(tmp_path, shared_data, capsys):
    url = _mirror(tmp_path, shared_data, ["libdai"])
    dest = tmp_path / "data"
    assert main(["data", "fetch", "--only", "libdai", "--dest", str(dest), "--mirror", url, "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "11 files downloaded" in out and f"SEMGRAPH_DATA={dest.resolve()}" in out
    assert main(["data", "fetch", "--only", "nosuch", "--dest", str(dest), "--mirror", url, "--quiet"]) != 0
    assert "unknown data set 'nosuch'" in capsys.readouterr().err
    # a data set whose files are missing from the mirror: a clear one-line error, no traceback
    assert main(["data", "fetch", "--only", "ipa", "--dest", str(dest), "--mirror", url, "--quiet"]) != 0
    err = capsys.readouterr().err
    assert "not found in the mirror" in err and "Traceback" not in err
