"""Speed and output statistics of the simulated robot (:mod:`semgraph.simulation`) on real floors.

SIMULATION: the maps, room polygons and COLD routes are real; odometry noise, laser noise, the
appearance classifier, the objects and their detections are simulated (defaults of
:class:`semgraph.simulation.RobotConfig`: 0.25 m steps, 180 beams, 10 m range, 90 deg camera, 5 m
detection range, 0.05 false alarms per frame).  COLD worlds are the *independent* world: room looks,
objects, the appearance classifier's confusion and the detector rates come from the world model
``office_world`` (:mod:`semgraph.simulation.world_model`); floor plans use the office ontology's tables.

For every COLD Stockholm floor-6 sequence (one world per floor, seed 0) and every annotated OFFICE
floor plan (a depth-first tour of its rooms), it reports: steps, path length, setup time (world +
trajectory) and simulation time (all messages), rooms visited, simulated true / false detections,
distinct objects seen out of the objects in the visited rooms, odometry drift at the end (dead
reckoning vs truth), and the share of laser beams without a return.  The appearance top-1 agreement
is kept in the JSON only as a check that the simulated classifier runs at its configured rate (a
PARAMETER, 0.849 from the paper's Table II); it is not a measurement and not reported as one.

Run::

    python benchmarks/simulated_run.py           # writes results/simulated_run.{json,md}
    python benchmarks/simulated_run.py --quick   # 2 COLD sequences, 2 plans, nothing written
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

from semgraph.messages import AppearanceObservation, GroundTruth, LaserScan, ObjectDetections
from semgraph.simulation import RobotConfig, SimulatedRobot, world_from_cold, world_from_floorplan

RESULTS = Path(__file__).resolve().parent / "results"


def stats(robot: SimulatedRobot, setup: float) -> dict:
    t0 = time.perf_counter()
    msgs = list(robot.run())
    sim = time.perf_counter() - t0
    gts = {m.t: m for m in msgs if isinstance(m, GroundTruth)}
    ids = [i for g in gts.values() for i in g.detected_object_ids]
    visited = {g.room_id for g in gts.values()} - {None}
    objs_visited = [o for o in robot.world.objects if o.room_id in visited]
    seen = {i for i in ids if i is not None}
    app = [m for m in msgs if isinstance(m, AppearanceObservation)]
    app_ok = [m.predicted == robot.world.rooms[gts[m.t].room_id].appearance for m in app]
    scans = [m for m in msgs if isinstance(m, LaserScan)]
    drift = float(np.linalg.norm(scans[-1].pose_hint[:2] - robot.true_poses[-1, :2]))
    return {
        "steps": robot.steps,
        "path_m": round(robot.trajectory.length, 1),
        "setup_s": round(setup, 3),
        "simulate_s": round(sim, 3),
        "ms_per_step": round(1000 * sim / robot.steps, 2),
        "messages": len(msgs),
        "rooms_visited": len(visited),
        "true_detections": sum(i is not None for i in ids),
        "false_detections": sum(i is None for i in ids),
        "detection_frames": sum(isinstance(m, ObjectDetections) for m in msgs),
        "objects_seen": len(seen),
        "objects_in_visited_rooms": len(objs_visited),
        "appearance_top1_check_of_parameter": round(float(np.mean(app_ok)), 3) if app_ok else None,
        "odometry_drift_m": round(drift, 3),
        "no_return_fraction": round(float(np.mean([s.no_return.mean() for s in scans])), 4),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="2 COLD sequences and 2 plans; write nothing")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--render-only", action="store_true",
                    help="rewrite results/simulated_run.md from the saved JSON (no simulation)")
    args = ap.parse_args(argv)
    if args.render_only:
        path = RESULTS / "simulated_run.json"
        out = json.loads(path.read_text())
        for r in out["rows"]:  # the appearance agreement checks a parameter: keep it under that name only
            if "appearance_top1" in r:
                r["appearance_top1_check_of_parameter"] = r.pop("appearance_top1")
        path.write_text(json.dumps(out, indent=1))
        (RESULTS / "simulated_run.md").write_text(render(out))
        return 0
    from semgraph.datasets import cold, floorplans

    cfg = RobotConfig()
    rows = []
    t0 = time.perf_counter()
    world = world_from_cold("Stockholm", 6, seed=args.seed, world_model="office_world")
    world_s = time.perf_counter() - t0
    seqs = [s for s in cold.list_sequences("Stockholm") if s.startswith("floor6")]
    if args.quick:
        seqs = seqs[:2]
    for seq in seqs:
        t0 = time.perf_counter()
        robot = SimulatedRobot.from_cold("Stockholm", seq, world=world, config=cfg, seed=args.seed)
        rows.append({"source": f"COLD Stockholm {seq}", **stats(robot, time.perf_counter() - t0)})
        print(rows[-1], flush=True)
    plans = floorplans.list_floorplans("OFFICE")
    if args.quick:
        plans = plans[:2]
    for p in plans:
        t0 = time.perf_counter()
        w = world_from_floorplan(p, seed=args.seed)
        robot = SimulatedRobot.from_floorplan(p, world=w, config=cfg, seed=args.seed)
        rows.append({"source": f"floor plan {p.stem}", **stats(robot, time.perf_counter() - t0)})
        print(rows[-1], flush=True)
    out = {
        "benchmark": "simulated_run",
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "cold_world_build_s": round(world_s, 3),
        "config": {"step": cfg.step, "speed": cfg.speed, "n_beams": cfg.n_beams, "max_range": cfg.max_range},
        "parameters_not_results": {"appearance_rate": 0.849, "appearance_rate_source": "paper Table II (parameter)",
                                   "cold_world_model": "office_world", "floorplan_world": "office ontology tables"},
        "rows": rows,
    }
    if args.quick:
        return 0
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "simulated_run.json").write_text(json.dumps(out, indent=1))
    (RESULTS / "simulated_run.md").write_text(render(out))
    return 0


def render(out: dict) -> str:
    """Markdown of a results dict (also of files written before the independent world existed)."""
    cold_world = out.get("parameters_not_results", {}).get(
        "cold_world_model", None)
    cols = ["source", "steps", "path_m", "setup_s", "simulate_s", "ms_per_step", "rooms_visited", "true_detections",
            "false_detections", "objects_seen", "objects_in_visited_rooms", "odometry_drift_m"]
    if cold_world:
        world = (f"on COLD the room looks, objects, appearance-classifier confusion and detector rates of the world "
                 f"model `{cold_world}` (hand-set, not the ontology); on floor plans the office ontology's tables")
    else:
        world = ("looks and objects drawn from the office ontology's tables (these rows were generated before the "
                 "independent world model existed; `python benchmarks/simulated_run.py` regenerates them with it)")
    lines = [
        "# Simulated robot runs (SIMULATION: real maps and routes, simulated sensors)",
        "",
        f"COLD floor-6 world built once in {out['cold_world_build_s']:.2f} s. Command: `python benchmarks/simulated_run.py`.",
        "",
        "What is real: the maps, room outlines and the recorded COLD routes (floor plans: the annotated plans). "
        f"What is simulated: odometry and laser noise; {world}. The detections below are counts of simulated "
        "events. The appearance classifier runs at the paper's 84.9 % -- a simulation PARAMETER, so its agreement "
        "is not reported here as a result (the JSON keeps it only as a check of the parameter).",
        "",
        "| " + " | ".join(cols) + " |",
        "|" + "---|" * len(cols),
    ]
    for r in out["rows"]:
        lines.append("| " + " | ".join(str(r[c]) for c in cols) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
