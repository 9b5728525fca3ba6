#!/usr/bin/env python
"""End to end on the Intel Research Lab CARMEN log: pose graph -> occupancy grid -> places ->
doorways -> rooms -> placeholders, with a PNG of the map with places coloured by room.

Steps
-----
1. Read ``carmen/intel-corrected.log.gz`` (910 FLASER scans with corrected poses; 14 541 ODOM
   messages with the raw odometry, taken at the scan times).
2. **Pose graph** (GTSAM): one key per scan, odometry ``BetweenFactorPose2`` from the raw odometry
   (sigmas 0.05 m, 0.05 m, 0.02 rad), a prior on the first pose, and loop closures between scans
   that are more than 30 scans apart in time but within 1 m of each other -- their relative pose
   taken from the corrected log, standing in for a scan matcher -- with a Cauchy kernel. The
   initial guess is the odometry (drifted); the graph is optimised in batch and the result is
   compared with the corrected poses (RMS position difference after aligning the first pose).
3. **Occupancy grid** (0.05 m) from all scans at the optimised poses.
4. **Places** every 1 m along the optimised trajectory (anchored to pose keys), with the laser
   doorway detector's score per scan; **paths** between close, mutually visible places.
5. **Rooms**: places connected without passing a doorway place; **placeholders** on the frontier.
6. PNG + JSON + markdown into ``benchmarks/results/intel_topology.*``.

Run: ``python benchmarks/intel_topology.py`` (needs the shared data, ``SEMGRAPH_DATA``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from semgraph.config import PROJECT_ROOT, require_data
from semgraph.slam.alignment import rms_position_difference
from semgraph.slam.carmen import read_carmen
from semgraph.slam.pose_graph import PoseGraph
from semgraph.slam.scan_update import InverseSensorModel, grid_for_scans, integrate_scans
from semgraph.topology import (
    GridView,
    PlaceTracker,
    add_visibility_paths,
    detect_doorway,
    form_rooms,
    refresh_placeholders,
)

RESULTS = PROJECT_ROOT / "benchmarks" / "results"


def relative_pose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose of b in the frame of a (x, y, theta)."""
    c, s = np.cos(a[2]), np.sin(a[2])
    d = b[:2] - a[:2]
    dth = (b[2] - a[2] + np.pi) % (2 * np.pi) - np.pi
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], dth])


def raw_odometry_at_scans(log) -> np.ndarray:
    """Raw odometry pose at each scan: the ODOM message nearest in time (the FLASER odometry
    fields of the Radish *corrected* logs hold the corrected pose, the ODOM messages do not)."""
    t = np.array([o.timestamp for o in log.odometry])
    p = np.array([o.pose for o in log.odometry], dtype=float)
    order = np.argsort(t, kind="stable")
    t, p = t[order], p[order]
    ts = np.array([s.timestamp for s in log.scans])
    j = np.searchsorted(t, ts).clip(1, len(t) - 1)
    j = np.where(np.abs(t[j - 1] - ts) < np.abs(t[j] - ts), j - 1, j)
    return p[j]


def build_pose_graph(odom: np.ndarray, corrected: np.ndarray, min_gap: int = 30, radius: float = 1.0,
                     stride: int = 5) -> tuple[PoseGraph, int]:
    pg = PoseGraph(robust="cauchy")
    pg.add_pose(0, odom[0])
    pg.add_prior(0, corrected[0], sigmas=(1e-3, 1e-3, 1e-3))
    for i in range(1, len(odom)):
        pg.add_odometry(i - 1, i, relative_pose(odom[i - 1], odom[i]), sigmas=(0.05, 0.05, 0.02))
    n_loops = 0
    idx = np.arange(0, len(corrected), stride)
    xy = corrected[idx, :2]
    d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
    for a, b in zip(*np.nonzero(np.triu(d < radius, k=1))):
        i, j = int(idx[a]), int(idx[b])
        if j - i >= min_gap:
            pg.add_loop_closure(i, j, relative_pose(corrected[i], corrected[j]), sigmas=(0.05, 0.05, 0.02))
            n_loops += 1
    return pg, n_loops


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--resolution", type=float, default=0.05)
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    timings = {}
    t0 = time.perf_counter()
    log = read_carmen(require_data("carmen", "intel-corrected.log.gz"))
    scans = log.scans
    corrected = np.array([s.pose for s in scans], dtype=float)
    odom = raw_odometry_at_scans(log)
    timings["read_log"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    pg, n_loops = build_pose_graph(odom, corrected)
    initial = np.array([pg.initial_poses()[k] for k in range(len(scans))])
    res = pg.optimize()
    poses = pg.optimized_poses()
    optimised = np.array([poses[k] for k in range(len(scans))])
    timings["pose_graph"] = time.perf_counter() - t0
    rms_initial = rms_position_difference(initial, corrected)
    rms_final = rms_position_difference(optimised, corrected)
    print(f"pose graph: {len(scans)} poses, {n_loops} loop closures, error {res.initial_error:.3g} -> "
          f"{res.final_error:.3g}; RMS to corrected log {rms_initial:.2f} m (odometry) -> {rms_final:.3f} m")

    t0 = time.perf_counter()
    angles = scans[0].angles
    model = InverseSensorModel(max_range=scans[0].max_range)
    ranges = np.array([s.ranges for s in scans])
    grid = grid_for_scans(optimised, ranges, angles, args.resolution, model)
    integrate_scans(grid, optimised, ranges, angles, model)
    view = GridView.from_occupancy_grid(grid)
    timings["occupancy_grid"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    scores = {i: detect_doorway(s.ranges, s.angles, max_range=min(s.max_range, 30.0)).probability
              for i, s in enumerate(scans)}
    tracker = PlaceTracker(spacing=1.0)
    tracker.observe_trajectory(range(len(scans)), poses, scores)
    add_visibility_paths(tracker.tmap, poses, view, 2.0)
    place_ids = [p.id for p in tracker.tmap.places()]
    rooms = form_rooms(tracker.tmap.place_graph(), tracker.tmap.doorway_probabilities(),
                       positions=tracker.tmap.positions(poses, place_ids))
    added, _ = refresh_placeholders(tracker.tmap, poses, view)
    timings["topology"] = time.perf_counter() - t0
    room_sizes = sorted((len(r.places) for r in rooms.rooms.values()), reverse=True)
    print(f"places {len(place_ids)}, doorway places {len(rooms.doorway_places)}, rooms {len(rooms.rooms)} "
          f"(sizes {room_sizes[:10]}...), placeholders {len(added)}")

    # figure
    from semgraph.viz.topology import plot_topology

    ids, xy = tracker.tmap.place_positions(poses)
    assignment = rooms.assignment()
    args.out.mkdir(parents=True, exist_ok=True)
    plot_topology({int(i): p for i, p in zip(ids, xy)}, edges=list(tracker.tmap.place_graph().edges),
                  place_room={int(i): assignment.get(int(i)) for i in ids},
                  placeholders_xy={p.id: tracker.tmap.position(p.id, poses) for p in tracker.tmap.placeholders()},
                  grid=grid, trajectory=optimised,
                  title=f"Intel Research Lab: {len(place_ids)} places, {len(rooms.rooms)} rooms, {len(added)} placeholders",
                  path=args.out / "intel_topology.png")

    summary = {
        "scans": len(scans), "loop_closures": n_loops,
        "pose_graph": {"initial_error": res.initial_error, "final_error": res.final_error,
                       "iterations": res.iterations, "converged": res.converged,
                       "rms_to_corrected_odometry_m": rms_initial, "rms_to_corrected_optimised_m": rms_final},
        "grid": {"resolution": args.resolution, "shape": list(grid.log_odds.shape)},
        "places": len(place_ids), "doorway_places": len(rooms.doorway_places), "rooms": len(rooms.rooms),
        "room_sizes": room_sizes, "placeholders": len(added), "timings_s": timings,
    }
    (args.out / "intel_topology.json").write_text(json.dumps(summary, indent=1))
    md = ["# Intel Research Lab end to end (`benchmarks/intel_topology.py`)", "",
          "| step | result | time |", "|---|---|---|",
          f"| pose graph | {len(scans)} poses, {n_loops} loop closures; error {res.initial_error:.3g} -> "
          f"{res.final_error:.3g}; RMS vs corrected log {rms_initial:.2f} m -> {rms_final:.3f} m | "
          f"{timings['pose_graph']:.2f} s |",
          f"| occupancy grid | {grid.log_odds.shape[1]} x {grid.log_odds.shape[0]} cells at {args.resolution} m | "
          f"{timings['occupancy_grid']:.2f} s |",
          f"| places / doorways / rooms / placeholders | {len(place_ids)} / {len(rooms.doorway_places)} / "
          f"{len(rooms.rooms)} / {len(added)} | {timings['topology']:.2f} s |", "",
          "Loop closures take their relative pose from the corrected log (a stand-in for scan matching); "
          "the odometry initial guess is the raw, drifted odometry.", "",
          "![Intel topology](intel_topology.png)", ""]
    (args.out / "intel_topology.md").write_text("\n".join(md))
    print(f"wrote {args.out / 'intel_topology.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
