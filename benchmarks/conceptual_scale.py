#!/usr/bin/env python
"""Scale of the conceptual map at 10 000 rooms: incremental edits, what-if queries, history, saving.

The map is the synthetic office map of ``benchmarks/conceptual_speed.py`` (Delaunay room graph,
5 places per room with shape/size/appearance soft evidence, object searches in 30 % and category
assertions in 5 % of the rooms; seeded). Measured in one process, medians over repeats:

* **add room + re-infer**: a new room with 5 observed places, connected to two existing rooms, then
  ``infer()`` (warm start; records a history event); the engine extends its compiled arrays by the
  appended variables and factors (:mod:`semgraph.chaingraph.incremental`) instead of recompiling --
  the ``compile`` column is that extension, and the run counts how many edits were applied that way;
* **what-if query**: ``P(roomA = kitchen | roomB = office)`` through the query language -- a
  read-only view warm-started from the map's messages (``ConceptualMap.given``) -- side by side with
  the editable copy with a cold BP run (``ConceptualMap.what_if``, the former implementation of
  query conditions); the map must be unchanged afterwards (checked);
* **warm property update**: one place's appearance changes significantly, then ``infer()`` with the
  default (compact) history recording; side by side: recording a full snapshot of every room per
  event (the version-1 history scheme) and no recording;
* **save** after ``--events`` property-update events: ``save_map`` time (the map's first save) and
  file size, and the median time of the next saves, each after one more event (unchanged places and
  recorded events reuse their text from the previous save); the size a
  version-1 file would have had (one full snapshot per event) is computed from the JSON length of one
  snapshot times the number of events (labelled *computed*, not written).

Writes ``benchmarks/results/conceptual_scale.{json,md}``.
Run: ``python benchmarks/conceptual_scale.py [--rooms 10000] [--repeats 5] [--events 21]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from conceptual_speed import PLACES_PER_ROOM, build, make_scenario  # noqa: E402

from semgraph.conceptual import save_map  # noqa: E402
from semgraph.config import PROJECT_ROOT  # noqa: E402
from semgraph.ontology import load_ontology  # noqa: E402

RESULTS = PROJECT_ROOT / "benchmarks" / "results"


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def _new_appearance(cmap, place, rng, n_app):
    old = cmap.places[place].properties["appearance"]
    new = np.full(n_app, 0.02)
    new[(int(np.argmax(old)) + 1 + rng.integers(n_app - 1)) % n_app] = 1.0
    return new


def measure(n_rooms: int, repeats: int, events: int, seed: int, onto) -> dict:
    rng = np.random.default_rng(seed + 5)
    sc = make_scenario(n_rooms, seed, onto)
    t_build, cmap = _timed(lambda: build(sc))
    t_first, res = _timed(cmap.infer)
    assert res.converged, "first inference did not converge"
    n_app = len(onto.property_values("appearance"))
    out: dict = {"rooms": n_rooms, "variables": cmap.graph.num_variables, "factors": cmap.graph.num_factors,
                 "build_s": t_build, "first_infer_s": t_first}

    # --- warm property updates: compact history (default) / full snapshot per event / no history
    compact, full, bare, iters = [], [], [], []
    for i in range(3 * repeats):
        room = sc.rooms[rng.integers(n_rooms)]
        place = sc.places[room][i % PLACES_PER_ROOM]
        new = _new_appearance(cmap, place, rng, n_app)
        kind = i % 3
        t0 = time.perf_counter()
        assert cmap.set_place_property(place, "appearance", new)
        if kind == 0:
            r = cmap.infer()
        elif kind == 1:
            r = cmap.infer(record=False)
            snap = cmap.snapshot()  # what the version-1 history stored at every event
        else:
            r = cmap.infer(record=False)
        dt = time.perf_counter() - t0
        assert r.converged
        (compact, full, bare)[kind].append(dt)
        if kind == 0:
            iters.append(r.iterations)
    out["update_compact_history_s"] = statistics.median(compact)
    out["update_full_snapshot_s"] = statistics.median(full)
    out["update_no_history_s"] = statistics.median(bare)
    out["update_iterations"] = int(statistics.median(iters))
    out["snapshot_json_bytes"] = len(json.dumps(snap, separators=(",", ":")))

    # --- what-if: warm-started view vs editable copy + cold BP
    n_hist = len(cmap.history)
    probe = [sc.rooms[k] for k in rng.choice(n_rooms, 5, replace=False)]
    before = {r: cmap.category(r).probabilities.copy() for r in probe}
    warm, cold, diffs = [], [], []
    for _ in range(repeats):
        a, b = (sc.rooms[k] for k in rng.choice(n_rooms, 2, replace=False))
        q = f"P({a} = kitchen | {b} = single_office)"
        t_w, p_w = _timed(lambda: cmap.query(q))
        t_c, p_c = _timed(lambda: cmap.what_if({b: "single_office"}).category(a)["kitchen"])
        warm.append(t_w)
        cold.append(t_c)
        diffs.append(abs(p_w - p_c))
    unchanged = (len(cmap.history) == n_hist and not cmap.needs_inference
                 and all(np.array_equal(before[r], cmap.category(r).probabilities) for r in probe))
    assert unchanged, "a what-if query changed the map"
    out.update({"what_if_warm_s": statistics.median(warm), "what_if_copy_cold_s": statistics.median(cold),
                "what_if_max_abs_diff": max(diffs), "map_unchanged_after_what_if": unchanged})

    # --- add a room + re-infer
    adds = []
    for k in range(repeats):
        name = f"new{k}"
        places = [f"{name}.p{j}" for j in range(PLACES_PER_ROOM)]
        nb = [sc.rooms[j] for j in rng.choice(n_rooms, 2, replace=False)]
        t0 = time.perf_counter()
        cmap.add_room(name, places=places)
        for p in places:
            cmap.set_place_property(p, "appearance", "office")
            cmap.set_place_property(p, "size", "medium")
        for n in nb:
            cmap.connect_rooms(name, n)
        r = cmap.infer()
        adds.append(time.perf_counter() - t0)
        assert r.converged
    out["add_room_infer_s"] = statistics.median(adds)
    out["add_room_compile_s"] = cmap.engine.compile_seconds
    out["incremental_compiles"] = cmap.engine.incremental_compiles
    assert cmap.engine.incremental_compiles >= repeats, "an added room recompiled the whole graph"

    # --- history and save after `events` further property-update events
    for i in range(events):
        room = sc.rooms[rng.integers(n_rooms)]
        place = sc.places[room][i % PLACES_PER_ROOM]
        cmap.set_place_property(place, "appearance", _new_appearance(cmap, place, rng, n_app))
        cmap.infer()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "map.json"
        t_save, _ = _timed(lambda: save_map(cmap, path))
        size = path.stat().st_size
        # the next save after one more event: unchanged places and recorded events reuse their text
        resaves = []
        for i in range(repeats):
            room = sc.rooms[rng.integers(n_rooms)]
            place = sc.places[room][i % PLACES_PER_ROOM]
            cmap.set_place_property(place, "appearance", _new_appearance(cmap, place, rng, n_app))
            cmap.infer()
            resaves.append(_timed(lambda: save_map(cmap, path))[0])
        t_resave = statistics.median(resaves)
        t_nohist, _ = _timed(lambda: save_map(cmap, path, history=False))
        size_nohist = path.stat().st_size
    n_events = len(cmap.history)
    # bytes of each event in the file (its JSON line, formatted by the save above): the first event
    # records every room, later ones the rooms they changed -- the file grows with events, not rooms x events
    event_bytes = [len(line) for line in cmap.history._json_lines]
    out.update({"first_event_bytes": event_bytes[0], "later_event_bytes_mean": float(np.mean(event_bytes[1:])),
                "later_event_rooms_mean": float(np.mean([len(cmap.history.changes(i)) for i in range(1, n_events)]))})
    out.update({"history_events": n_events, "history_room_records": cmap.history.stored_rooms,
                "save_s": t_save, "resave_after_event_s": t_resave, "file_bytes": size,
                "save_no_history_s": t_nohist,
                "file_no_history_bytes": size_nohist,
                "v1_history_bytes_computed": n_events * out["snapshot_json_bytes"]})
    return out


TARGETS = (("add room + infer", "add_room_infer_s", 0.050), ("what-if", "what_if_warm_s", 0.100),
           ("update + history", "update_compact_history_s", 0.010), ("save", "save_s", 2.0))


def _targets(row: dict) -> str:
    return ", ".join(f"{name} <= {lim * 1e3:g} ms: {'met' if row[key] <= lim else 'NOT met'} ({row[key] * 1e3:.0f} ms)"
                     for name, key, lim in TARGETS)


def markdown(rows: list[dict], meta: dict) -> str:
    lines = [
        "# Conceptual map at scale: incremental edits, what-if, history, save",
        "",
        f"`{meta['command']}` on {meta['machine']} ({meta['date']}). All figures **measured** in this run, "
        "medians over the repeats; the machine is shared (2 cores, several jobs at once), so absolute times "
        "vary by 2x or more between runs -- compare the columns of one row.",
        "",
        "| rooms | variables | add room + infer | what-if (warm view) | what-if (copy + cold BP) | "
        "update + compact history | update + full snapshot | update, no history | first save | next save | file | "
        "file without history | v1-style history (computed) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['rooms']} | {r['variables']} | {r['add_room_infer_s'] * 1e3:.0f} ms "
            f"(compile {r['add_room_compile_s'] * 1e3:.0f} ms) | {r['what_if_warm_s'] * 1e3:.1f} ms | "
            f"{r['what_if_copy_cold_s'] * 1e3:.0f} ms | {r['update_compact_history_s'] * 1e3:.1f} ms | "
            f"{r['update_full_snapshot_s'] * 1e3:.1f} ms | {r['update_no_history_s'] * 1e3:.1f} ms | "
            f"{r['save_s']:.2f} s | {r['resave_after_event_s']:.2f} s | {r['file_bytes'] / 1e6:.1f} MB | "
            f"{r['file_no_history_bytes'] / 1e6:.1f} MB | "
            f"{r['v1_history_bytes_computed'] / 1e6:.0f} MB |")
    lines += [
        "",
        "* history: after the runs above the map holds "
        + ", ".join(f"{r['history_events']} events with {r['history_room_records']} room records "
                    f"({r['rooms']} rooms)" for r in rows)
        + "; the saved file grows by those records, not by rooms x events.",
        "* what-if answers of the two methods differ by at most "
        + ", ".join(f"{r['what_if_max_abs_diff']:.1e}" for r in rows)
        + " (BP tolerance 1e-9); the map was checked unchanged after the queries.",
        "* add room: the structure change extends the compiled arrays (`compile` column: the last "
        "extension) instead of recompiling "
        + ", ".join(f"({r.get('incremental_compiles', 0)} structure changes extended in place, none "
                    f"recompiled, at {r['rooms']} rooms)" for r in rows)
        + "; the BP run is a warm residual queue from the appended factors, then a verification of every "
        "factor whose inputs changed since the last fully verified run.",
        "* targets of issue 12 at 10 000 rooms: "
        + "; ".join(_targets(r) for r in rows if r["rooms"] == 10000) + " (first save; next save in its column).",
        f"* load average (1, 5, 15 min) at the start and end of the run: {meta.get('load_start')} and "
        f"{meta.get('load_end')} -- the machine is shared; compare columns of one row. Reference workload "
        f"(`machine_probe`: a 2-million-float copy and a 200 000-step Python loop) at start and end: "
        f"{meta.get('machine_probe_s')} s.",
        "* file size per event: " + ", ".join(
            f"{r['first_event_bytes'] / 1e6:.2f} MB for the first event (every room), then "
            f"{r['later_event_bytes_mean'] / 1e3:.1f} kB per event ({r['later_event_rooms_mean']:.1f} rooms "
            f"recorded on average) at {r['rooms']} rooms" for r in rows if "first_event_bytes" in r)
        + " -- later events cost about the same at every map size.",
    ]
    return "\n".join(lines) + "\n"


def machine_probe(repeats: int = 5) -> float:
    """Median seconds of a fixed reference workload (copying a 2-million-entry float array, the size
    of the 10 000-room map's unary array, and a 200 000-step Python loop): how fast the shared machine
    is at the moment of the run."""
    a = np.random.default_rng(0).random(2_000_000)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        a.copy()
        sum(i * i for i in range(200_000))
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rooms", type=int, nargs="+", default=[10000])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--events", type=int, default=21)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args(argv)
    onto = load_ontology("office")
    rows = []
    load_start = [round(x, 2) for x in os.getloadavg()]
    probe_start = machine_probe()
    t_start = time.perf_counter()
    for n in args.rooms:
        row = measure(n, args.repeats, args.events, args.seed, onto)
        rows.append(row)
        print(json.dumps(row), flush=True)
    meta = {
        "command": "python benchmarks/conceptual_scale.py" + "".join(
            f" --{k} {v if not isinstance(v, list) else ' '.join(map(str, v))}"
            for k, v in (("rooms", args.rooms), ("repeats", args.repeats), ("events", args.events))),
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip()
        + f", Python {platform.python_version()}",
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "seed": args.seed,
        "total_seconds": time.perf_counter() - t_start,
        "load_start": load_start,
        "load_end": [round(x, 2) for x in os.getloadavg()],
        "machine_probe_s": [round(probe_start, 4), round(machine_probe(), 4)],
    }
    if not args.no_save:
        RESULTS.mkdir(parents=True, exist_ok=True)
        (RESULTS / "conceptual_scale.json").write_text(json.dumps({"meta": meta, "results": rows}, indent=1))
        (RESULTS / "conceptual_scale.md").write_text(markdown(rows, meta))
        print(f"wrote {RESULTS / 'conceptual_scale.json'} and .md ({meta['total_seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
