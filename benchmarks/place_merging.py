"""Places merged after loop closures: the demo tour with and without merging, side by side.

Usage::

    nice python benchmarks/place_merging.py     # writes benchmarks/results/place_merging.{json,md}

SIMULATION (the demo's simulated robot on the bundled Off-2 floor plan, ``semgraph demo``'s mapper
settings).  Both runs consume the same message stream (same seed); the only difference is
``MapperConfig.merge_places``.  Measured: places, places merged, rooms, the demo's room accuracy
(:func:`semgraph.evaluation.runs.score_run`: MAP category of every mapped room with a known true
category), mapped rooms per visited true room, and the ATE of the final poses against the simulator's
true poses (start frame, no fitting; identical in both runs: merging does not touch the pose graph).
"""

from __future__ import annotations

import argparse
import json
import os
import time
import warnings
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def run(merge: bool, max_steps: int | None) -> dict:
    from semgraph.evaluation.runs import demo_robot, run_mapper, score_run
    from semgraph.mapper import MapperConfig
    from semgraph.slam.scan_slam import between

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        robot = demo_robot(max_steps=max_steps)
    truth: dict[int, np.ndarray] = {}
    t0, load0 = time.perf_counter(), os.getloadavg()[0]
    result = run_mapper(robot, MapperConfig(placeholder_every=100, room_geometry=True, merge_places=merge),
                        on_ground_truth=lambda m, msg: truth.__setitem__(msg.step, np.asarray(msg.pose)))
    m = result.mapper
    steps = sorted(truth)
    rel = np.array([between(truth[steps[0]], truth[k]) for k in steps])
    est = np.array([m.poses[k] for k in steps])
    e = np.hypot(*(est[:, :2] - rel[:, :2]).T)
    sc = score_run(result)
    return {"merge_places": merge, "steps": len(steps), "ate_rms_m": float(np.sqrt(np.mean(e**2))), "ate_max_m": float(e.max()),
            "loop_closures": len(m.slam.loop_closures), "places": m.summary()["places"], "place_merges": len(m.place_merges),
            "rooms_mapped": sc["rooms_mapped"], "rooms_scored": sc["rooms_scored"], "true_rooms_visited": sc["true_rooms_visited"],
            "accuracy": sc.get("accuracy"), "class_averaged_rate": sc.get("class_averaged_rate"), "ece": sc.get("ece"),
            "seconds": time.perf_counter() - t0, "load_average": [load0, os.getloadavg()[0]]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-steps", type=int, default=None)
    ap.add_argument("--out", default=str(RESULTS / "place_merging"))
    args = ap.parse_args(argv)
    rows = [run(False, args.max_steps), run(True, args.max_steps)]
    from semgraph.atomicio import atomic_write_text

    atomic_write_text(Path(args.out + ".json"), json.dumps(rows, indent=1))
    cmd = f" --max-steps {args.max_steps}" if args.max_steps else ""
    lines = ["# Place merging after loop closures: the demo tour without / with merging (measured)", "",
             "SIMULATION: " + __doc__.split("SIMULATION (")[1].split(")")[0] + ". Same stream in both runs; "
             f"command `nice python benchmarks/place_merging.py{cmd}`.", "",
             "| merge places | steps | closures | places | places merged | rooms mapped | true rooms visited | rooms per true room | room accuracy | class-averaged | ECE | ATE RMS / max [m] | load |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        acc = "-" if r["accuracy"] is None else f"{100 * r['accuracy']:.1f} %"
        car = "-" if r["class_averaged_rate"] is None else f"{100 * r['class_averaged_rate']:.1f} %"
        ece = "-" if r["ece"] is None else f"{r['ece']:.3f}"
        lines.append(f"| {'yes' if r['merge_places'] else 'no (before)'} | {r['steps']} | {r['loop_closures']} | {r['places']} | "
                     f"{r['place_merges']} | {r['rooms_mapped']} | {r['true_rooms_visited']} | "
                     f"{r['rooms_mapped'] / max(1, r['true_rooms_visited']):.2f} | {acc} | {car} | {ece} | "
                     f"{r['ate_rms_m']:.3f} / {r['ate_max_m']:.3f} | {r['load_average'][0]:.1f} |")
    atomic_write_text(Path(args.out + ".md"), "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
