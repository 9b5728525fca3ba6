"""The whole pipeline on a real robot log (``semgraph run --log FILE``): no simulation.

The SLAM front end runs with :func:`~semgraph.slam.scan_slam.real_log_config` unless the mapper
configuration names one (a model-error floor on the scan-match covariances of real scans).

:func:`run_log` feeds a :class:`~semgraph.robot_logs.RobotLog` (laser + odometry from a CARMEN log or a
ROS bag) through :class:`~semgraph.mapper.SemanticMapper` -- pose graph with its own scan matching and
loop closures, occupancy grid, places, doorways, rooms, placeholders, room shape / size from the mapped
free space, conceptual inference with the shipped ``office`` ontology (laser scans only: no appearance,
objects or assertions, so the room categories rest on shape, size and the topology).  When the log
carries corrected poses (Radish ``-corrected`` CARMEN logs) the trajectory is compared with them: RMS /
max position difference after aligning the first pose, and after a least-squares rigid fit.

:func:`write_log_outputs` writes ``semantic_map.json``, ``semantic_map.png`` (map with the rooms'
category pies), ``trajectory.png`` (occupancy grid, trajectory, loop closures, reference),
``places.json`` (places, rooms, placeholders with positions) and ``report.txt`` / ``report.json``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from semgraph.robot_logs import RobotLog


@dataclass
class LogRun:
    """Outcome of :func:`run_log`: the mapper, the log, timings (s) and per-scan CPU times (ms)."""

    mapper: object
    log: RobotLog
    seconds: float
    scan_cpu_ms: np.ndarray
    trajectory_error: dict = field(default_factory=dict)


def run_log(log: RobotLog, *, config=None, progress: bool = False) -> LogRun:
    """Map ``log`` (see the module docstring); ``config``: a :class:`~semgraph.mapper.MapperConfig`."""
    from semgraph.mapper import MapperConfig, SemanticMapper

    cfg = config or MapperConfig()
    if cfg.slam is None:
        from semgraph.slam.scan_slam import real_log_config

        cfg.slam = real_log_config()
    if cfg.grid_bounds is None:
        xmin, ymin, xmax, ymax = log.extent(margin=12.0)
        r = max(abs(xmin), abs(xmax), abs(ymin), abs(ymax))  # the trajectory may rotate against odometry
        cfg.grid_bounds = (-r, -r, r, r)
    mapper = SemanticMapper(cfg)
    it = log.messages
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="mapping", unit="msg")
    cpu = []
    t0 = time.perf_counter()
    for msg in it:
        c = time.thread_time()
        mapper.process(msg)
        if msg.kind == "laser_scan":
            cpu.append(1e3 * (time.thread_time() - c))
    mapper.finish()
    run = LogRun(mapper, log, time.perf_counter() - t0, np.array(cpu))
    if log.reference_poses is not None:
        run.trajectory_error = trajectory_error(run)
    return run


def estimated_poses(run: LogRun) -> np.ndarray:
    """``(n, 3)`` final pose estimate of every kept scan (pose key ``k`` = scan ``k``)."""
    return np.array([run.mapper.poses[k] for k in range(run.log.n_scans)])


def trajectory_error(run: LogRun) -> dict:
    """Position difference (m) of the estimate to the log's corrected poses (first-pose / least-squares alignment)."""
    from semgraph.slam.alignment import align_2d

    est, ref = estimated_poses(run), run.log.reference_poses
    out = {}
    for method in ("first", "lsq"):
        e = np.hypot(*(align_2d(est, ref, method)[:, :2] - ref[:, :2]).T)
        out[method] = {"rms_m": float(np.sqrt(np.mean(e**2))), "max_m": float(e.max())}
    from semgraph.slam.scan_slam import between

    odo = np.array([between(run.log.odometry_poses[0], p) for p in run.log.odometry_poses])
    for method in ("first", "lsq"):
        e = np.hypot(*(align_2d(odo, ref, method)[:, :2] - ref[:, :2]).T)
        out[f"odometry_{method}"] = {"rms_m": float(np.sqrt(np.mean(e**2))), "max_m": float(e.max())}
    return out


def write_log_outputs(run: LogRun, out: Path, *, figures: bool = True, seconds: float | None = None) -> str:
    """Write the files of the module docstring into ``out``; returns the report text."""
    from semgraph.viz.mapper_figures import write_mapper_figures

    m = run.mapper
    cmap = m.cmap
    cmap.save(out / "semantic_map.json")
    slam = m.slam.summary()
    places = {name: [float(v) for v in xy] for name, xy in m.place_positions().items()}
    rooms = {r: {"places": sorted(room.places), "category": cmap.category(r).map(),
                 "p": float(cmap.category(r).probabilities.max())} for r, room in cmap.rooms.items()}
    tmap = m.tracker.tmap
    phs = {f"ph{ph.id}": [float(v) for v in tmap.position(ph.id, m.poses)] for ph in tmap.placeholders()}
    (out / "places.json").write_text(json.dumps({"places": places, "rooms": rooms, "placeholders": phs}, indent=1))
    files = []
    if figures:
        files = write_mapper_figures(m, {}, out)
        files.append(_trajectory_figure(run, out / "trajectory.png"))
    cpu = run.scan_cpu_ms if len(run.scan_cpu_ms) else np.zeros(1)
    report = {"log": run.log.source, "kind": run.log.kind, "scans_read": run.log.n_scans_read,
              "odometry_association": run.log.odometry_association,
              "scans_used": run.log.n_scans, "summary": m.summary(), "slam": slam,
              "loop_closures": [{"from": lc.key_from, "to": lc.key_to, "inliers": lc.inlier_fraction, "rms_m": lc.rms,
                                 "correction_m": lc.correction} for lc in m.slam.loop_closures],
              "trajectory_vs_corrected_log": run.trajectory_error or None,
              "mapper_scan_cpu_ms": {"p50": float(np.percentile(cpu, 50)), "p99": float(np.percentile(cpu, 99))},
              "slam_match_floor": list(m.slam.config.match_floor),
              "place_merges": len(m.place_merges),
              "seconds_mapping": run.seconds, "seconds_total": seconds, "figures": [str(f) for f in files]}
    (out / "report.json").write_text(json.dumps(report, indent=1, default=float))
    s = report["summary"]
    lines = [f"semgraph run --log {run.log.source} -- REAL laser + odometry ({run.log.kind}), no simulation",
             f"odometry per scan: {run.log.odometry_association}",
             f"scans {run.log.n_scans} used of {run.log.n_scans_read} (motion filter), poses {s['poses']}, "
             f"scan-matching factors {slam['scan_factors']}, loop closures found {slam['loop_closures']} "
             f"(attempts {slam['loop_attempts']})",
             f"places {s['places']}, rooms {s['rooms']}, connections {s['connections']}, placeholders {s['placeholders']}, "
             f"places merged after loop closures {len(m.place_merges)}",
             "scan-match model floor {:.3g} m / {:.3g} rad (semgraph.slam.scan_slam.REAL_LOG_MATCH_FLOOR: chosen "
             "on the CARMEN logs of the data and raw-odometry Intel, benchmarks/log_floor_selection.py)".format(*m.slam.config.match_floor)]
    if m.slam.config.odometry_calibration:
        k = np.sqrt(slam["odometry_variance_scale"])
        lines.append(f"odometry noise measured from the log (semgraph.slam.odometry_noise): final std scale "
                     f"x {k[0]:.2f} / y {k[1]:.2f} / theta {k[2]:.2f} of the log's motion model, heading bias "
                     f"{slam['odometry_heading_bias']:+.2f} of its std ({m.slam.odometry_noise.n_samples} matched increments)")
    te = run.trajectory_error
    if te:
        lines.append(f"trajectory vs the log's corrected poses: {te['first']['rms_m']:.3f} m RMS / {te['first']['max_m']:.3f} m max "
                     f"(first pose aligned), {te['lsq']['rms_m']:.3f} / {te['lsq']['max_m']:.3f} (least-squares fit); "
                     f"odometry alone {te['odometry_first']['rms_m']:.3f} / {te['odometry_lsq']['rms_m']:.3f} m RMS")
    lines.append(f"mapper CPU per scan: p50 {report['mapper_scan_cpu_ms']['p50']:.1f} ms, p99 "
                 f"{report['mapper_scan_cpu_ms']['p99']:.1f} ms; mapping {run.seconds:.1f} s")
    lines += ["", f"{'room':8s} {'places':>6s}  {'MAP category':18s} {'P(MAP)':>7s}"]
    for r, d in rooms.items():
        lines.append(f"{r:8s} {len(d['places']):6d}  {d['category']:18s} {d['p']:7.3f}")
    lines += ["", "files: " + ", ".join(sorted(p.name for p in out.iterdir()) + ["report.txt"])]
    text = "\n".join(lines)
    (out / "report.txt").write_text(text + "\n")
    return text


def _trajectory_figure(run: LogRun, path: Path) -> Path:
    """``trajectory.png``: the pipeline's trajectory (and the log's corrected one, least-squares aligned to
    it) over the grid, with the loop closures found."""
    from semgraph.slam.alignment import align_2d
    from semgraph.viz.trajectory import Track, plot_trajectories

    m = run.mapper
    est = estimated_poses(run)
    tracks = []
    if run.log.reference_poses is not None:
        ref = align_2d(run.log.reference_poses, est, "lsq")
        tracks.append(Track("corrected log (least-squares aligned)", ref, "tab:green", 2.0, 0.5, fit_view=False))
    tracks.append(Track("pipeline (scan matching + loop closures)", est, "tab:blue", 0.8))
    closures = [(m.poses[lc.key_from][:2], m.poses[lc.key_to][:2]) for lc in m.slam.loop_closures]
    plot_trajectories(tracks, grid=m.grid, loop_closures=closures, margin=5.0, xlabel="x [m] (start frame)",
                      title=f"{Path(run.log.source).name}: {len(m.slam.loop_closures)} loop closures found (orange)",
                      path=path)
    return path
