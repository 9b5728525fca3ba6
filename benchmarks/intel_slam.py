"""Intel Research Lab: pose-graph optimisation figures and the occupancy grid as a PNG.

Usage::

    python benchmarks/intel_slam.py               # writes benchmarks/results/intel_slam.{json,md,png}
    python benchmarks/intel_slam.py --resolution 0.1 --every 2

1. Optimises the g2o Intel graph (``posegraphs/python-graphslam/input_INTEL.g2o``) with GTSAM
   dogleg, Levenberg-Marquardt and pose-by-pose iSAM2, and the TORO Intel / CSAIL graphs, reporting
   iterations, initial / final error, wall time and (Intel g2o) the RMS position difference to
   python-graphslam's optimum after aligning the first pose.
2. Builds the log-odds occupancy grid of the lab from ``carmen/intel-corrected.log.gz`` (corrected
   FLASER poses), reports the fraction of laser endpoints on occupied cells and saves a PNG of the
   grid with the trajectory.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from semgraph.config import require_data
from semgraph.slam.alignment import rms_position_difference
from semgraph.slam.carmen import read_carmen
from semgraph.slam.graph_io import read_graph
from semgraph.slam.pose_graph import PoseGraph
from semgraph.slam.scan_update import InverseSensorModel, grid_for_scans, integrate_scans, scan_endpoints

RESULTS = Path(__file__).resolve().parent / "results"


def _incremental(data):
    pg = PoseGraph()
    by_last: dict[int, list] = {}
    for e in data.edges:
        by_last.setdefault(max(e.i, e.j), []).append(e)
    t0 = time.perf_counter()
    for vid in sorted(data.vertices):
        pg.add_pose(vid, data.vertices[vid])
        if vid == min(data.vertices):
            pg.add_prior(vid, data.vertices[vid], sigmas=[1e-3] * 3)
        for e in by_last.get(vid, []):
            if e.is_odometry:
                pg.add_odometry(e.i, e.j, e.measurement, information=e.information)
            else:
                pg.add_loop_closure(e.i, e.j, e.measurement, information=e.information)
        pg.update(compute_error=False)
    final = pg.update(extra_iterations=3)  # measured convergence check (one more update must not move the error)
    return pg, final, time.perf_counter() - t0


def pose_graph_figures() -> list[dict]:
    rows = []
    g2o = read_graph(require_data("posegraphs", "python-graphslam", "input_INTEL.g2o"))
    ref = read_graph(require_data("posegraphs", "python-graphslam", "input_INTEL_optimized.g2o"))
    _, ref_poses = ref.poses_array()
    for method in ("dogleg", "lm"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            pg = PoseGraph.from_data(g2o)
            res = pg.optimize(method=method)
        _, est = pg.poses_array()
        rows.append(
            dict(graph="INTEL g2o", method=method, iterations=res.iterations, converged=res.converged,
                 initial_error=res.initial_error, final_error=res.final_error, time_s=res.time_s,
                 rms_to_reference_m=rms_position_difference(est, ref_poses))
        )
    pg, final, dt = _incremental(g2o)
    _, est = pg.poses_array()
    rows.append(
        dict(graph="INTEL g2o", method="isam2 (pose by pose)", iterations=len(g2o.vertices), converged=final.converged,
             initial_error=pg.error(pg.initial_poses()), final_error=pg.error(), time_s=dt,
             rms_to_reference_m=rms_position_difference(est, ref_poses))
    )
    for name in ("INTEL", "CSAIL"):
        data = read_graph(require_data("posegraphs", "submapping", f"{name}_P_toro.graph"))
        pg = PoseGraph.from_data(data)
        res = pg.optimize()
        rows.append(
            dict(graph=f"{name} TORO", method="dogleg", iterations=res.iterations, converged=res.converged,
                 initial_error=res.initial_error, final_error=res.final_error, time_s=res.time_s,
                 rms_to_reference_m=None)
        )
    return rows


def grid_figures(resolution: float, every: int, png: Path | None) -> dict:
    log = read_carmen(require_data("carmen", "intel-corrected.log.gz"))
    scans = log.scans[::every]
    poses = np.array([s.laser_pose for s in scans])
    ranges = [s.ranges for s in scans]
    angles = scans[0].angles
    model = InverseSensorModel(max_range=scans[0].max_range)
    grid = grid_for_scans(poses, ranges, angles, resolution, model)
    t0 = time.perf_counter()
    integrate_scans(grid, poses, ranges, angles, model, progress=True)
    dt = time.perf_counter() - t0
    occ = grid.occupied_mask()
    ends = np.concatenate([scan_endpoints(p, r, angles, model.max_range) for p, r in zip(poses, ranges)])
    rc = grid.world_to_cell(ends)
    ok = grid.in_bounds(rc)
    frac = float(occ[rc[ok, 0], rc[ok, 1]].mean())
    if png is not None:
        from semgraph.viz.trajectory import Track, plot_trajectories

        plot_trajectories([Track("corrected trajectory", poses, "tab:red", 0.6)], grid=grid, margin=None,
                          title=f"Intel Research Lab, {len(scans)} scans, {resolution} m cells", figsize=(8, 8),
                          dpi=120, path=png)
    return dict(scans=len(scans), resolution_m=resolution, shape=list(grid.shape), ray_casting_s=dt,
                scans_per_s=len(scans) / dt, endpoints_on_occupied=frac,
                occupied_cells=int(occ.sum()), free_cells=int(grid.free_mask().sum()),
                unknown_cells=int(grid.unknown_mask().sum()))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--resolution", type=float, default=0.05)
    ap.add_argument("--every", type=int, default=1, help="use every k-th scan")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)
    RESULTS.mkdir(exist_ok=True)
    rows = pose_graph_figures()
    grid = grid_figures(args.resolution, args.every, None if args.no_write else RESULTS / "intel_slam.png")
    lines = ["# Intel Research Lab: pose graphs and occupancy grid", "",
             "| graph | method | iterations | converged | initial error | final error | time [s] | RMS to reference [m] |",
             "| --- | --- | ---: | --- | ---: | ---: | ---: | ---: |"]
    for r in rows:
        rms = "" if r["rms_to_reference_m"] is None else f"{r['rms_to_reference_m']:.4f}"
        lines.append(f"| {r['graph']} | {r['method']} | {r['iterations']} | {r['converged']} | "
                     f"{r['initial_error']:.4g} | {r['final_error']:.4g} | {r['time_s']:.3f} | {rms} |")
    lines += ["", f"Occupancy grid: {grid['scans']} scans at {grid['resolution_m']} m, grid {grid['shape']}, "
              f"ray casting {grid['ray_casting_s']:.2f} s ({grid['scans_per_s']:.0f} scans/s), "
              f"{100 * grid['endpoints_on_occupied']:.1f} % of laser endpoints on occupied cells.", ""]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        (RESULTS / "intel_slam.md").write_text(text + "\n")
        (RESULTS / "intel_slam.json").write_text(json.dumps({"pose_graphs": rows, "grid": grid}, indent=2) + "\n")
        print(f"wrote {RESULTS / 'intel_slam.md'}, .json and .png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
