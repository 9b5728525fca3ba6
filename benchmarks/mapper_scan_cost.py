"""Where the mapper's per-scan time goes: CPU time of each stage of ``SemanticMapper`` per laser scan.

Usage::

    nice python benchmarks/mapper_scan_cost.py                       # floor6_base_cloudy_a1, 250 steps
    nice python benchmarks/mapper_scan_cost.py --sequence floor6_cloudy_a1 --max-steps 400

SIMULATION (a simulated robot on a recorded COLD Stockholm route, default mapper settings).  Each stage
(SLAM front end ``ScanSLAM.add_scan``, submap ray casting, doorway score, place tracker, room update,
placeholder refresh every ``placeholder_every`` scans, conceptual inference) is wrapped with a
``time.thread_time`` timer (CPU time of the mapper's thread: the cost on one core, robust to other jobs
on a shared machine; BLAS limited to one thread); the whole ``process`` call per scan is timed the same
way.  Prints p50 / p99 / max per stage and the stages of the slowest scans.  The first inference
includes numba's one-off compilation (its scan is reported; it is a start-up cost).
"""

from __future__ import annotations

import argparse
import collections
import os
import time
import warnings


def main(argv=None) -> int:
    for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(v, "1")  # before numpy: one core
    import numpy as np

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequence", default="floor6_base_cloudy_a1")
    ap.add_argument("--max-steps", type=int, default=250)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", UserWarning)
    from semgraph.evaluation.runs import grid_bounds_for
    from semgraph.mapper import MapperConfig, SemanticMapper
    from semgraph.simulation import SimulatedRobot

    robot = SimulatedRobot.from_cold("Stockholm", args.sequence, max_steps=args.max_steps)
    cfg = MapperConfig(grid_bounds=grid_bounds_for(robot))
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
                             (m, "_doorway_score", "doorway score"), (m.tracker, "observe", "place tracker"),
                             (m, "_update_rooms", "rooms"), (m, "_refresh_placeholders", "placeholder refresh"),
                             (m.cmap, "infer", "inference")):
        wrap(obj, name, label)
    per = []
    load0 = os.getloadavg()[0]
    for msg in robot.run():
        c = time.thread_time()
        m.process(msg)
        if msg.kind == "laser_scan":
            per.append((m.scans, 1e3 * (time.thread_time() - c)))
    per = np.array(per)
    print(f"{args.sequence}, {len(per)} scans, load {load0:.1f}-{os.getloadavg()[0]:.1f}: whole mapper per scan "
          f"p50 {np.percentile(per[:, 1], 50):.1f} ms, p99 {np.percentile(per[:, 1], 99):.1f} ms, max {per[:, 1].max():.1f} ms")
    for label, v in stages.items():
        a = np.array(v)[:, 1]
        print(f"  {label:20s} calls {len(a):4d}  p50 {np.percentile(a, 50):7.1f}  p99 {np.percentile(a, 99):7.1f}  "
              f"max {a.max():7.1f}  total {a.sum():8.0f} ms")
    for s, t in per[np.argsort(-per[:, 1])[:6]]:
        parts = {k: round(sum(x for si, x in v if si in (s - 1, s)), 1) for k, v in stages.items()}
        print(f"  scan {int(s)}: {t:.0f} ms", {k: x for k, x in parts.items() if x})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
