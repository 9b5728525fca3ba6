"""The mapper's pose graph against the simulator's true poses: demo tour and every COLD Stockholm floor-6 route.

Usage::

    nice python benchmarks/mapper_slam.py              # writes benchmarks/results/mapper_slam.{json,md,png}
    nice python benchmarks/mapper_slam.py --routes floor6_cloudy_a1 --max-steps 300   # quick look

SIMULATION: a simulated robot (noisy odometry, 360-degree laser ray-cast in the floor's map) drives the
demo's tour of the bundled floor plan (``semgraph demo``: ``semgraph.evaluation.runs.demo_robot``) and every recorded
COLD Stockholm floor-6 route (``SimulatedRobot.from_cold``).  The whole :class:`semgraph.mapper.SemanticMapper`
(scan matching, loop closures, places, doorways, rooms, placeholders, conceptual inference) consumes the
stream; the :class:`~semgraph.messages.GroundTruth` side channel is read only here, by the
benchmark, never by the mapper.

Measured per run:

* absolute trajectory error (ATE): position error of every pose of the mapper's final estimate against
  the true pose expressed in the start frame (the map frame is the robot's start pose: no fitting),
  RMS and max in metres, max heading error in degrees; the same for dead reckoning (the composed
  odometry of the same stream -- what the odometry-only pose graph returned before scan matching);
* loop closures accepted and the largest disagreement of a closure with the true relative pose;
* per-scan cost: CPU time of the calling thread (``time.thread_time``, i.e. the cost on one core,
  robust to the other jobs of a shared machine; BLAS is limited to one thread) of ``mapper.process``
  on each laser scan (the whole pipeline for that scan, including scan matching, closure search,
  iSAM2, places, rooms, placeholders and conceptual inference) and of the SLAM front end alone
  (``ScanSLAM.add_scan``), percentiles in milliseconds; the wall-clock percentiles and the load
  average are recorded too.
* the occupancy grid is composed from keyframe submaps when it is read (``mapper.grid``; the mapper
  itself reads it for the placeholder refresh every 50 scans).  A user who needs the map after every
  scan (display, navigation) pays that composition too, so the benchmark reads ``mapper.grid`` after
  every scan and reports its cost and the per-scan sum ``process + grid read`` (the headline figure);
  ``--no-grid-read`` leaves the reads to the mapper.

The PNG shows the demo's trajectories (truth, dead reckoning, SLAM) over the mapper's occupancy grid.
"""

from __future__ import annotations

import argparse
import json
import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # one core: the per-scan figures are single-threaded CPU time
import time
import warnings
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def _between(a, b):
    from semgraph.slam.scan_slam import between

    return between(a, b)


def run_robot(robot, label: str, config=None, read_grid: bool = True) -> dict:
    """Drive ``robot`` through the mapper; ATE, closures and per-scan timings (``read_grid``: read the
    composed occupancy grid after every scan and time it separately)."""
    from semgraph.evaluation.runs import grid_bounds_for
    from semgraph.mapper import MapperConfig, SemanticMapper
    from semgraph.slam.scan_slam import compose

    cfg = config or MapperConfig()
    cfg.grid_bounds = grid_bounds_for(robot)
    mapper = SemanticMapper(cfg)
    truth: dict[int, np.ndarray] = {}
    dead = [np.zeros(3)]
    scan_ms, scan_cpu_ms, grid_cpu_ms = [], [], []
    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
    for msg in robot.run():
        if msg.kind == "ground_truth":
            truth[msg.step] = np.asarray(msg.pose)
            continue
        if msg.kind == "odometry":
            dead.append(compose(dead[-1], msg.delta))
        t, c = time.perf_counter(), time.thread_time()
        mapper.process(msg)
        if msg.kind == "laser_scan":
            scan_ms.append(1e3 * (time.perf_counter() - t))
            scan_cpu_ms.append(1e3 * (time.thread_time() - c))
            if read_grid:
                c = time.thread_time()
                mapper.grid  # noqa: B018 (composes the grid at the current poses)
                grid_cpu_ms.append(1e3 * (time.thread_time() - c))
    mapper.finish()
    seconds = time.perf_counter() - t0
    steps = sorted(truth)
    p0 = truth[steps[0]]
    rel = np.array([_between(p0, truth[k]) for k in steps])
    est = np.array([mapper.poses[k] for k in steps])
    dr = np.array(dead)[steps]

    ms = np.array(scan_cpu_ms)
    wall = np.array(scan_ms)
    out = _scores(label, rel, dr, est, mapper.slam)
    grid = np.array(grid_cpu_ms) if read_grid else None
    out.update(mapper_scan_ms=_percentiles(ms), mapper_scan_wall_ms=_percentiles(wall, ("p50", "p99")),
               grid_read_ms=None if grid is None else _percentiles(grid),
               mapper_with_grid_ms=None if grid is None else _percentiles(ms + grid),
               submaps={"submaps": len(mapper._submaps.submaps), "placements": mapper._submaps.n_placements,
                        "re_ray_cast": mapper._submaps.n_rebuilds},
               seconds=seconds, load_average=[load0, os.getloadavg()[0]], summary=mapper.summary())
    out["_arrays"] = (rel, dr, est, mapper)
    out["mode"] = "whole mapper"
    return out


def _percentiles(ms: np.ndarray, qs=("p50", "p90", "p99")) -> dict:
    return {q: float(np.percentile(ms, int(q[1:]))) for q in qs} | {"max": float(ms.max())}


def run_slam_only(robot, label: str) -> dict:
    """ATE of the SLAM front end alone on ``robot``'s odometry + laser stream.  The mapper's poses are
    exactly this front end's (nothing else in the mapper writes them), so the ATE equals the whole
    mapper's on the same stream; per-scan cost here is the front end's only."""
    from semgraph.slam.scan_slam import ScanSLAM, compose

    slam = ScanSLAM()
    truth, dead = {}, [np.zeros(3)]
    t0, load0 = time.perf_counter(), os.getloadavg()[0]
    for msg in robot.run():
        if msg.kind == "ground_truth":
            truth[msg.step] = np.asarray(msg.pose)
        elif msg.kind == "odometry":
            dead.append(compose(dead[-1], msg.delta))
            slam.add_odometry(msg.delta, msg.covariance)
        elif msg.kind == "laser_scan":
            slam.add_scan(msg.ranges, msg.angles, msg.max_range, msg.min_range)
    slam.pose_graph.update(compute_error=False)
    slam.refresh()
    steps = sorted(truth)
    rel = np.array([_between(truth[steps[0]], truth[k]) for k in steps])
    est = np.array([slam.poses[k] for k in steps])
    row = _scores(label, rel, np.array(dead)[steps], est, slam)
    row.update(seconds=time.perf_counter() - t0, load_average=[load0, os.getloadavg()[0]], mode="SLAM front end only",
               mapper_scan_ms=None, mapper_scan_wall_ms=None, grid_read_ms=None, mapper_with_grid_ms=None)
    return row


def _ate(p, rel):
    e = np.hypot(*(p[:, :2] - rel[:, :2]).T)
    h = np.abs((p[:, 2] - rel[:, 2] + np.pi) % (2 * np.pi) - np.pi)
    return {"rms_m": float(np.sqrt(np.mean(e**2))), "max_m": float(e.max()), "max_heading_deg": float(np.degrees(h.max()))}


def _scores(label, rel, dr, est, slam) -> dict:
    closure_err = [float(np.hypot(*(_between(rel[lc.key_from], rel[lc.key_to])[:2] - lc.measurement[:2])))
                   for lc in slam.loop_closures]
    front = np.array(slam.cpu_seconds) * 1e3
    return {"run": label, "steps": len(rel), "ate_slam": _ate(est, rel), "ate_dead_reckoning": _ate(dr, rel),
            "loop_closures": len(slam.loop_closures), "scan_factors": slam.n_scan_factors,
            "max_closure_error_m": max(closure_err) if closure_err else None,
            "slam_scan_ms": _percentiles(front)}


def main(argv=None) -> int:
    from semgraph.datasets import cold
    from semgraph.evaluation.runs import demo_robot
    from semgraph.simulation import SimulatedRobot

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--routes", nargs="*", default=None, help="COLD Stockholm sequences (default: every floor-6 route)")
    ap.add_argument("--no-demo", action="store_true")
    ap.add_argument("--max-steps", type=int, default=None)
    ap.add_argument("--out", default=str(RESULTS / "mapper_slam"))
    ap.add_argument("--no-grid-read", action="store_true",
                    help="do not read the composed grid after every scan (only the mapper's own reads)")
    ap.add_argument("--slam-only-routes", action="store_true",
                    help="COLD routes through the SLAM front end only (same poses as the mapper, much cheaper)")
    args = ap.parse_args(argv)
    import sys

    args.argv = list(sys.argv[1:] if argv is None else argv)
    routes = args.routes if args.routes is not None else [s for s in cold.list_sequences("Stockholm") if s.startswith("floor6")]
    rows = []
    warnings.simplefilter("ignore", UserWarning)
    if not args.no_demo:
        row = run_robot(demo_robot(max_steps=args.max_steps), "demo (Off-2 floor plan)", read_grid=not args.no_grid_read)
        _figure(row, Path(args.out + ".png"))
        rows.append(row)
        print(_line(row), flush=True)
    for seq in routes:
        robot = SimulatedRobot.from_cold("Stockholm", seq, max_steps=args.max_steps)
        label = f"COLD Stockholm {seq}"
        row = run_slam_only(robot, label) if args.slam_only_routes else run_robot(robot, label, read_grid=not args.no_grid_read)
        rows.append(row)
        print(_line(row), flush=True)
        _write(rows, args, partial=True)
    _write(rows, args, partial=False)
    return 0


def _write(rows, args, partial: bool) -> None:
    for r in rows:
        r.pop("_arrays", None)
    mapper = [r["mapper_scan_ms"]["p99"] for r in rows if r.get("mapper_scan_ms")]
    with_grid = [r["mapper_with_grid_ms"]["p99"] for r in rows if r.get("mapper_with_grid_ms")]
    all_ms = {"mapper_scan_ms": max(mapper) if mapper else None,
              "mapper_with_grid_ms": max(with_grid) if with_grid else None,
              "slam_scan_ms": max(r["slam_scan_ms"]["p99"] for r in rows)}
    result = {"benchmark": "mapper_slam", "command": "nice python benchmarks/mapper_slam.py " + " ".join(args.argv),
              "partial": partial, "runs": rows,
              "goal": {"ate_rms_m": 0.3, "ate_max_m": 1.0, "scan_ms_p99": 100.0},
              "worst": {"ate_rms_m": max(r["ate_slam"]["rms_m"] for r in rows),
                        "ate_max_m": max(r["ate_slam"]["max_m"] for r in rows),
                        "mapper_scan_ms_p99": all_ms["mapper_scan_ms"],
                        "mapper_with_grid_ms_p99": all_ms["mapper_with_grid_ms"], "slam_scan_ms_p99": all_ms["slam_scan_ms"]}}
    Path(args.out + ".json").write_text(json.dumps(result, indent=1))
    Path(args.out + ".md").write_text(_markdown(result))
    if not partial:
        print(_markdown(result))


def _p(r: dict, key: str, q: str = "p99") -> str:
    return "-" if not r.get(key) else format(r[key][q], ".0f")


def _line(r: dict) -> str:
    return (f"{r['run']}: {r['steps']} steps, ATE {r['ate_slam']['rms_m']:.3f} m RMS / {r['ate_slam']['max_m']:.3f} m max "
            f"(dead reckoning {r['ate_dead_reckoning']['rms_m']:.2f} / {r['ate_dead_reckoning']['max_m']:.2f}), "
            f"{r['loop_closures']} closures, mapper p99 {_p(r, 'mapper_scan_ms')} ms/scan, with grid read "
            f"{_p(r, 'mapper_with_grid_ms')} ms/scan, SLAM p99 {r['slam_scan_ms']['p99']:.0f} ms/scan, "
            f"load {r['load_average'][0]:.1f}")


def _markdown(res: dict) -> str:
    lines = ["# Mapper pose graph vs. the simulator's true poses (measured)", "",
             "SIMULATION (simulated robot on the demo floor plan and on COLD Stockholm floor 6 ground-truth maps). "
             "ATE = position error against the true pose in the start frame (no fitting). Per-scan costs are CPU time "
             "of the mapper's thread (one core) on a shared 2-core machine; the load average (1 min) is given per run. "
             "*mapper* = `SemanticMapper.process` on the scan (scan matching, closures, iSAM2, places, rooms, "
             "placeholders every 50 scans, inference); *grid read* = composing `mapper.grid` (occupancy grid from the "
             "keyframe submaps at the current poses) right after every scan, as a user drawing or navigating the map "
             "at the laser rate would; *mapper + grid* = their per-scan sum (the headline).", "",
             "| run | steps | ATE RMS [m] | ATE max [m] | max heading err [deg] | dead reckoning RMS / max [m] | "
             "closures | max closure err [m] | mapper ms/scan p50 / p99 | grid read ms p50 / p99 | "
             "mapper + grid ms/scan p50 / p99 / max | SLAM ms/scan p50 / p99 | load |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["runs"]:
        a, d = r["ate_slam"], r["ate_dead_reckoning"]
        ce = "-" if r["max_closure_error_m"] is None else f"{r['max_closure_error_m']:.3f}"
        mm = "- (SLAM only)" if not r.get("mapper_scan_ms") else f"{_p(r, 'mapper_scan_ms', 'p50')} / {_p(r, 'mapper_scan_ms')}"
        gr = f"{_p(r, 'grid_read_ms', 'p50')} / {_p(r, 'grid_read_ms')}" if r.get("grid_read_ms") else "-"
        mg = (f"{_p(r, 'mapper_with_grid_ms', 'p50')} / {_p(r, 'mapper_with_grid_ms')} / {_p(r, 'mapper_with_grid_ms', 'max')}"
              if r.get("mapper_with_grid_ms") else "-")
        lines.append(f"| {r['run']} | {r['steps']} | {a['rms_m']:.3f} | {a['max_m']:.3f} | {a['max_heading_deg']:.1f} | "
                     f"{d['rms_m']:.2f} / {d['max_m']:.2f} | {r['loop_closures']} | {ce} | {mm} | {gr} | {mg} | "
                     f"{r['slam_scan_ms']['p50']:.0f} / {r['slam_scan_ms']['p99']:.0f} | {r['load_average'][0]:.1f} |")
    w, g = res["worst"], res["goal"]
    mp = "-" if w["mapper_scan_ms_p99"] is None else f"{w['mapper_scan_ms_p99']:.0f}"
    mg = "-" if w.get("mapper_with_grid_ms_p99") is None else f"{w['mapper_with_grid_ms_p99']:.0f}"
    lines += ["", f"Worst run: ATE {w['ate_rms_m']:.3f} m RMS (goal <= {g['ate_rms_m']}), {w['ate_max_m']:.3f} m max "
              f"(goal <= {g['ate_max_m']}); mapper p99 {mp} ms/scan, mapper + grid read p99 {mg} ms/scan, SLAM front "
              f"end p99 {w['slam_scan_ms_p99']:.0f} ms/scan (goal <= {g['scan_ms_p99']:.0f} ms per scan on one core).", ""]
    for r in res["runs"]:
        if r.get("summary"):
            sm, sb = r["summary"], r.get("submaps") or {}
            lines.append(f"- {r['run']}: {sm['places']} places, {sm['rooms']} rooms, {sm['placeholders']} placeholders, "
                         f"{sm['room_events']} room events; grid from {sb.get('submaps', '-')} submaps "
                         f"({sb.get('placements', '-')} placements, {sb.get('re_ray_cast', '-')} re-ray-cast after closures); "
                         f"{r['seconds']:.0f} s wall for the run.")
    lines.append("")
    return "\n".join(lines)


def _figure(row: dict, path: Path) -> None:
    from semgraph.viz.trajectory import Track, plot_trajectories

    rel, dr, est, mapper = row["_arrays"]
    a = row["ate_slam"]
    closures = [(mapper.poses[lc.key_from][:2], mapper.poses[lc.key_to][:2]) for lc in mapper.slam.loop_closures]
    path.parent.mkdir(parents=True, exist_ok=True)
    plot_trajectories([Track("dead reckoning (odometry only)", dr, "tab:red", 0.8, fit_view=False),
                       Track("true poses", rel, "tab:green", 2.0, 0.6),
                       Track("mapper (scan matching + loop closures)", est, "tab:blue", 0.8)],
                      grid=mapper.grid, loop_closures=closures, margin=3.0, xlabel="x [m] (start frame)",
                      title=f"{row['run']}: ATE {a['rms_m']:.3f} m RMS, {a['max_m']:.3f} m max; "
                            f"{row['loop_closures']} loop closures (orange)", path=path)


if __name__ == "__main__":
    raise SystemExit(main())
