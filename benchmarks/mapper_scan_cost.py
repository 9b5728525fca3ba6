"""Where the mapper's per-scan time goes: CPU time of each stage of ``SemanticMapper`` per laser scan.

Usage::

    nice python benchmarks/mapper_scan_cost.py                       # floor6_base_cloudy_a1 + floor6_cloudy_a1
    nice python benchmarks/mapper_scan_cost.py --sequences floor6_cloudy_a1 --max-steps 400
    nice python benchmarks/mapper_scan_cost.py --logs ../shared/data/carmen/intel-corrected.log.gz

SIMULATION (a simulated robot on recorded COLD Stockholm routes, default mapper settings), and with
``--logs`` real robot logs (real laser and odometry, the real-log SLAM front end).  Each stage
(SLAM front end ``ScanSLAM.add_scan``, submap ray casting, grid composition, doorway score, place tracker, room update,
placeholder refresh every ``placeholder_every`` scans, the queued placeholder evaluations of the scans
after it, conceptual inference) is wrapped with a ``time.thread_time`` timer (CPU time of the mapper's
thread: the cost on one core, robust to other jobs on a shared machine; BLAS limited to one thread); the
whole ``process`` call per scan is timed the same way.  Per sequence, the same message stream runs
through three mappers side by side in this process: the former behaviour (``placeholder_budget`` 0: every
placeholder's properties in the refresh's scan; ``grid_updates_per_scan`` 0: the grid composed from the
submaps only when read, i.e. at the refresh), both spread over the scans without and with
``defer_on_loop_search`` (the default: that work waits in a scan whose front end searched for a closure).  The first run's first inference
includes numba's one-off compilation (a start-up cost: a warm-up run on a few scans comes first).

Writes ``benchmarks/results/mapper_scan_cost.{json,md}`` (atomically).
"""

from __future__ import annotations

import argparse
import collections
import datetime
import json
import os
import platform
import time
import warnings
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
GOAL_P99_MS = 100.0


def _run(messages, cfg, np):
    from semgraph.mapper import SemanticMapper

    m = SemanticMapper(cfg)
    stages: dict[str, list[tuple[int, float]]] = collections.defaultdict(list)

    def wrap(obj, name: str, label: str) -> None:
        f = getattr(obj, name)

        def timed(*a, **k):
            c = time.thread_time()
            r = f(*a, **k)
            stages[label].append((m.scans, 1e3 * (time.thread_time() - c)))
            return r

        setattr(obj, name, timed)

    for obj, name, label in ((m.slam, "add_scan", "SLAM front end"), (m._submaps, "add_scan", "submap ray casting"),
                             (m._submaps, "compose", "grid compose"),
                             (m, "_doorway_score", "doorway score"), (m.tracker, "observe", "place tracker"),
                             (m, "_update_rooms", "rooms"), (m, "_refresh_placeholders", "placeholder refresh"),
                             (m, "_evaluate_queued_placeholders", "queued placeholder evaluation"),
                             (m.cmap, "infer", "inference")):
        wrap(obj, name, label)
    per = []
    for msg in messages:
        c = time.thread_time()
        m.process(msg)
        if msg.kind == "laser_scan":
            per.append((m.scans, 1e3 * (time.thread_time() - c)))
    per = np.array(per)
    row = {"scans": len(per), "p50_ms": float(np.percentile(per[:, 1], 50)), "p99_ms": float(np.percentile(per[:, 1], 99)),
           "max_ms": float(per[:, 1].max()), "stages": {}}
    for label, v in stages.items():
        a = np.array(v)[:, 1]
        row["stages"][label] = {"calls": len(a), "p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
                                "max_ms": float(a.max()), "total_ms": float(a.sum())}
    row["slowest"] = []
    for s, t in per[np.argsort(-per[:, 1])[:5]]:
        parts = {k: round(sum(x for si, x in v if si in (s - 1, s)), 1) for k, v in stages.items()}
        row["slowest"].append({"scan": int(s), "ms": round(float(t), 1), "stages": {k: x for k, x in parts.items() if x}})
    row["placeholders_at_end"] = len(m.tracker.tmap.placeholders())
    return row


def main(argv=None) -> int:
    for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(v, "1")  # before numpy: one core
    import numpy as np

    from semgraph.atomicio import atomic_write_text
    from semgraph.evaluation.runs import grid_bounds_for
    from semgraph.mapper import MapperConfig
    from semgraph.simulation import SimulatedRobot

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequences", nargs="+", default=["floor6_base_cloudy_a1", "floor6_cloudy_a1"])
    ap.add_argument("--max-steps", type=int, default=400, help="steps of each simulated route")
    ap.add_argument("--logs", nargs="*", default=[], metavar="LOG",
                    help="real robot logs (CARMEN / ROS bags, :func:`semgraph.robot_logs.read_log`) to run as well, "
                    "with the real-log front end (real_log_config) and run_log's grid bounds")
    ap.add_argument("--no-save", action="store_true", help="print only")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", UserWarning)
    default_budget = MapperConfig().placeholder_budget
    load0 = os.getloadavg()
    rows = []
    warm_robot = SimulatedRobot.from_cold("Stockholm", args.sequences[0], max_steps=30)
    _run(list(warm_robot.run()), MapperConfig(grid_bounds=grid_bounds_for(warm_robot)), np)  # numba compile
    inputs = []
    for seq in args.sequences:
        robot = SimulatedRobot.from_cold("Stockholm", seq, max_steps=args.max_steps)
        inputs.append((seq, list(robot.run()), {"grid_bounds": grid_bounds_for(robot)}))
    for path in args.logs:
        from semgraph.robot_logs import read_log
        from semgraph.slam.scan_slam import real_log_config

        log = read_log(path)
        xmin, ymin, xmax, ymax = log.extent(margin=12.0)
        r = max(abs(xmin), abs(xmax), abs(ymin), abs(ymax))  # as semgraph.log_run.run_log
        inputs.append((f"REAL LOG {Path(path).name}", log.messages, {"grid_bounds": (-r, -r, r, r), "slam": real_log_config()}))
    default_updates = MapperConfig().grid_updates_per_scan
    default_defer = MapperConfig().defer_on_loop_search
    for seq, messages, extra in inputs:
        for budget, updates, defer in ((0, 0, False), (default_budget, default_updates, False),
                                       (default_budget, default_updates, default_defer)):
            row = _run(messages, MapperConfig(**extra, placeholder_budget=budget, grid_updates_per_scan=updates,
                                              defer_on_loop_search=defer), np)
            row.update(sequence=seq, placeholder_budget=budget, grid_updates_per_scan=updates, defer_on_loop_search=defer)
            rows.append(row)
            print(f"{seq}, placeholder_budget {budget}, grid_updates_per_scan {updates}, defer_on_loop_search {defer}: "
                  f"{row['scans']} scans, whole mapper per scan p50 "
                  f"{row['p50_ms']:.1f} ms, p99 {row['p99_ms']:.1f} ms, max {row['max_ms']:.1f} ms")
            for label, st in row["stages"].items():
                print(f"  {label:30s} calls {st['calls']:4d}  p50 {st['p50_ms']:7.1f}  p99 {st['p99_ms']:7.1f}  "
                      f"max {st['max_ms']:7.1f}  total {st['total_ms']:8.0f} ms")
            for s in row["slowest"]:
                print(f"  scan {s['scan']}: {s['ms']:.0f} ms", s["stages"])
    load1 = os.getloadavg()
    report = {"script": "benchmarks/mapper_scan_cost.py", "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="minutes"),
              "machine": f"{platform.machine()}, {os.cpu_count()} cores", "load_start_end": [list(load0), list(load1)],
              "measure": "CPU time of the mapper's thread (time.thread_time) per laser scan, BLAS on one thread",
              "world": "SIMULATION: simulated robot on recorded COLD Stockholm routes"
              + (f"; REAL: robot logs {', '.join(Path(p).name for p in args.logs)}" if args.logs else ""), "goal_p99_ms": GOAL_P99_MS,
              "max_steps": args.max_steps, "sequences": args.sequences, "logs": list(args.logs), "runs": rows}
    if not args.no_save:
        RESULTS.mkdir(exist_ok=True)
        atomic_write_text(RESULTS / "mapper_scan_cost.json", json.dumps(report, indent=1))
        atomic_write_text(RESULTS / "mapper_scan_cost.md", _markdown(report))
        print(f"wrote {RESULTS / 'mapper_scan_cost.md'}")
    return 0


def _setting(row: dict) -> str:
    """``budget / updates / defer`` of a run (runs saved before the defer option: "no")."""
    defer = "yes" if row.get("defer_on_loop_search") else "no"
    return f"{row['placeholder_budget']} / {row.get('grid_updates_per_scan', 0)} / {defer}"


def _markdown(rep: dict) -> str:
    lines = ["# Where the mapper's per-scan time goes (measured, CPU time of the mapper's thread, one core)", "",
             f"`python benchmarks/mapper_scan_cost.py --sequences {' '.join(rep['sequences'])} --max-steps {rep['max_steps']}"
             + (f" --logs {' '.join(rep['logs'])}" if rep["logs"] else "") + f"` on {rep['machine']}, {rep['date']}; "
             f"load average (1, 5, 15 min) at start / end {rep['load_start_end'][0]} / {rep['load_start_end'][1]}. "
             f"{rep['world']}, default mapper settings; each sequence's messages go through three mappers side by side: "
             "the former behaviour (`placeholder_budget` 0: every placeholder's properties computed in the refresh's "
             "scan; `grid_updates_per_scan` 0: the grid composed from its submaps only when read, i.e. at the "
             "refresh), both spread over the scans, and the defaults (spread, and `defer_on_loop_search`: that work "
             "waits in a scan whose SLAM front end searched for a loop closure). CPU time, not wall time.", "",
             "| sequence | placeholder budget / grid updates per scan / defer on loop search | scans | whole mapper p50 / p99 / max ms | goal p99 <= 100 ms | "
             "placeholder refresh p99 / max ms | SLAM front end p99 ms | doorway score p99 ms | inference p99 ms |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rep["runs"]:
        st = r["stages"]

        def p99(k, st=st):
            return f"{st[k]['p99_ms']:.1f}" if k in st else "-"

        ph = st.get("placeholder refresh")
        ph_text = f"{ph['p99_ms']:.0f} / {ph['max_ms']:.0f}" if ph else "-"
        lines.append(f"| {r['sequence']} | {_setting(r)} | {r['scans']} | {r['p50_ms']:.1f} / {r['p99_ms']:.1f} / "
                     f"{r['max_ms']:.0f} | {'met' if r['p99_ms'] <= rep['goal_p99_ms'] else 'NOT met'} | "
                     f"{ph_text} | {p99('SLAM front end')} | "
                     f"{p99('doorway score')} | {p99('inference')} |")
    lines += ["", "Slowest scans per run (stages of that scan and the one before):", ""]
    for r in rep["runs"]:
        lines.append(f"* {r['sequence']}, {_setting(r)}: " +
                     "; ".join(f"scan {s['scan']} {s['ms']:.0f} ms {s['stages']}" for s in r["slowest"][:3]))
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
