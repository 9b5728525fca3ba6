"""The SLAM front end alone on a CARMEN log, against the log's corrected poses, for chosen settings.

Usage::

    nice python benchmarks/log_slam.py intel                                  # real_log_config
    nice python benchmarks/log_slam.py intel --floor 0 0 --unmatched-keyframe-after 0   # no floor
    nice python benchmarks/log_slam.py freiburg-101 --out /tmp/f101.json

REAL DATA: the laser and odometry of ``carmen/<name>-corrected.log.gz`` (``semgraph.robot_logs``)
go through :class:`semgraph.slam.scan_slam.ScanSLAM` only (the mapper's poses are exactly this front
end's, so the trajectory error equals ``semgraph run --log``'s at a fraction of the cost).  Reported:
position difference to the log's corrected poses (RMS / max, metres) after aligning the first pose and
after a least-squares rigid fit, the same for the composed ODOM records, loop closures accepted, and
the RMS error of the sequential increments against the corrected ones (per axis in metres, heading in
radians) -- the figure :data:`~semgraph.slam.scan_slam.REAL_LOG_MATCH_FLOOR` was chosen from.  The
corrected poses are themselves a SLAM result (Radish), not ground truth.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np


def run(name: str, floor: tuple[float, float] | None, unmatched: int | None, path: str | None = None,
        overrides: dict | None = None) -> dict:
    """The front end on ``carmen/<name>-corrected.log.gz`` of the data (or on the CARMEN log ``path``,
    reported as ``name``) with the given match floor / unregistered-scan rule (None: real_log_config's)
    and any other ``ScanSLAMConfig`` fields in ``overrides``."""
    from semgraph.config import require_data
    from semgraph.robot_logs import read_log
    from semgraph.slam.alignment import align_2d
    from semgraph.slam.scan_slam import ScanSLAM, between, real_log_config

    log = read_log(path if path is not None else require_data("carmen", f"{name}-corrected.log.gz"))
    over = dict(overrides or {})
    if floor is not None:
        over["match_floor"] = tuple(floor)
    if unmatched is not None:
        over["unmatched_keyframe_after"] = unmatched
    cfg = real_log_config(**over)
    slam = ScanSLAM(cfg)
    t0, load0 = time.perf_counter(), os.getloadavg()[0]
    for m in log.messages:
        if m.kind == "odometry":
            slam.add_odometry(np.array([m.dx, m.dy, m.dtheta]), m.covariance)
        elif m.kind == "laser_scan":
            slam.add_scan(m.ranges, m.angles, m.max_range, m.min_range)
    slam.pose_graph.update(compute_error=False)
    slam.refresh()
    est = np.array([slam.poses[k] for k in range(log.n_scans)])
    ref = log.reference_poses
    odo = np.array([between(log.odometry_poses[0], p) for p in log.odometry_poses])
    out = {"log": name, "match_floor": list(cfg.match_floor), "unmatched_keyframe_after": cfg.unmatched_keyframe_after,
           "odometry_calibration": cfg.odometry_calibration,
           "scans": log.n_scans, "loop_closures": len(slam.loop_closures), "seconds": time.perf_counter() - t0,
           "load_average": [load0, os.getloadavg()[0]], "summary": slam.summary()}
    for label, traj in (("pipeline", est), ("odometry", odo)):
        for method in ("first", "lsq"):
            e = np.hypot(*(align_2d(traj, ref, method)[:, :2] - ref[:, :2]).T)
            out[f"{label}_{method}"] = {"rms_m": float(np.sqrt(np.mean(e**2))), "max_m": float(e.max())}
    de = np.array([between(est[i], est[i + 1]) - between(ref[i], ref[i + 1]) for i in range(len(est) - 1)])
    de[:, 2] = (de[:, 2] + np.pi) % (2 * np.pi) - np.pi
    out["increment_rms"] = {"per_axis_m": float(np.sqrt(np.mean(de[:, :2] ** 2))), "heading_rad": float(np.sqrt(np.mean(de[:, 2] ** 2)))}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", help="intel, freiburg-079, freiburg-101, csail, infinite-corridor")
    ap.add_argument("--floor", type=float, nargs=2, default=None, metavar=("METRES", "RADIANS"))
    ap.add_argument("--unmatched-keyframe-after", type=int, default=None)
    ap.add_argument("--loop-search", choices=("starts", "correlative"), default=None,
                    help="ICP starts of the closure search (default: real_log_config's)")
    ap.add_argument("--out", default=None, help="JSON file (default: print only)")
    args = ap.parse_args(argv)
    row = run(args.log, args.floor, args.unmatched_keyframe_after,
              overrides={} if args.loop_search is None else {"loop_search": args.loop_search})
    p, o = row["pipeline_lsq"], row["odometry_lsq"]
    print(f"{args.log}: floor {row['match_floor']}, unmatched_keyframe_after {row['unmatched_keyframe_after']}: "
          f"{p['rms_m']:.3f} m RMS / {p['max_m']:.3f} m max (least-squares fit), first pose aligned "
          f"{row['pipeline_first']['rms_m']:.3f} / {row['pipeline_first']['max_m']:.3f}; ODOM records {o['rms_m']:.3f} / "
          f"{o['max_m']:.3f}; {row['loop_closures']} closures; increments {row['increment_rms']['per_axis_m']:.4f} m / "
          f"{row['increment_rms']['heading_rad']:.4f} rad RMS")
    if args.out:
        from semgraph.atomicio import atomic_write_text

        atomic_write_text(Path(args.out), json.dumps(row, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
