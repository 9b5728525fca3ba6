"""Leave-one-log-out choice of the SLAM front end's real-log settings on every CARMEN log of the data.

Usage::

    nice python benchmarks/log_floor_selection.py [--workers 2] [--logs intel csail ...]

REAL DATA: the five Radish ``-corrected`` logs of ``carmen/`` (Intel, MIT CSAIL, Freiburg 079 and 101,
MIT Infinite Corridor) through the front end alone (:func:`log_slam.run`, the poses ``semgraph run
--log`` maps on).  Each candidate setting (match-model floor, unregistered-scan rule) runs on every log;
then, for each log in turn, the setting with the lowest geometric-mean trajectory error (RMS after a
least-squares fit, against the log's corrected poses) on the *other* logs is chosen, and that log's error
under it is its held-out figure.  The errors are against a Radish SLAM result, not ground truth, and the
logs' ODOM records carry that result plus noise (see ``log_runs/intel_frontend_settings.md``), so the
ODOM column is a reference point, not a baseline to beat.  Writes ``benchmarks/results/log_floor_selection.{json,md}``.

``--intel-raw DIR`` adds a sixth log: the Intel log with its **raw** odometry (the 910-scan gmapping subset,
not redistributed; DIR as for ``benchmarks/intel_raw_log.py --source``), converted to a CARMEN log in a
temporary folder.  It is the one log whose odometry is a robot's own dead reckoning, so it is what the
front end's odometry handling is judged on; it takes part in the leave-one-log-out choice like the others
(its held-out figure uses the setting chosen on the five Radish logs).  The front end runs with
``real_log_config`` as shipped (odometry-noise calibration on), only the floor and the unregistered-scan
rule varied.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

LOGS = ("intel", "csail", "freiburg-101", "freiburg-079", "infinite-corridor")

#: (label, match floor (m, rad), unmatched_keyframe_after) -- the settings tried on Intel before, plus none
#: (fixed before the odometry calibration and the raw-Intel log; the labels name which one is shipped)
CANDIDATES = (
    ("no floor", (0.0, 0.0), 0),
    ("floor 0.02 m / 0.01 rad, unregistered out", (0.02, 0.01), 3),
    ("floor 0.03 m / 0.0065 rad, unregistered out (real_log_config 2026-12-24)", (0.03, 0.0065), 3),
    ("floor 0.05 m / 0.005 rad, unregistered out (real_log_config since 2026-12-25)", (0.05, 0.005), 3),
    ("floor 0.05 m / 0.02 rad, unregistered out (the former real_log_config)", (0.05, 0.02), 3),
)

RESULTS = Path(__file__).resolve().parent / "results"


RAW_INTEL = "intel-raw"


def _one(job):
    from log_slam import run

    log, (label, floor, unmatched), path = job
    row = run(log, floor, unmatched, path=path)
    row["candidate"] = label
    return row


def _geo_mean(xs) -> float:
    return math.exp(sum(math.log(max(x, 1e-9)) for x in xs) / len(xs))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", nargs="*", default=list(LOGS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--intel-raw", type=Path, default=None, metavar="DIR",
                    help="also the raw-odometry Intel log (folder as for benchmarks/intel_raw_log.py --source)")
    args = ap.parse_args(argv)
    import tempfile

    paths = dict.fromkeys(args.logs)
    with tempfile.TemporaryDirectory(prefix="log_floor_") as tmp:
        if args.intel_raw is not None:
            from intel_raw_log import SourceError, write_carmen_log

            try:
                paths[RAW_INTEL] = str(write_carmen_log(args.intel_raw, Path(tmp) / "intel_raw910.log"))
            except SourceError as exc:
                print(f"error: {exc}", file=sys.stderr)
                return 2
            args.logs = [*args.logs, RAW_INTEL]
        jobs = [(log, c, paths[log]) for log in args.logs for c in CANDIDATES]
        t0, load0 = time.time(), os.getloadavg()
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            rows = list(pool.map(_one, jobs))
    err = {(r["log"], r["candidate"]): r["pipeline_lsq"]["rms_m"] for r in rows}
    odom = {r["log"]: r["odometry_lsq"]["rms_m"] for r in rows}
    labels = [c[0] for c in CANDIDATES]
    held = {}
    for log in args.logs:
        others = [o for o in args.logs if o != log]
        score = {c: _geo_mean([err[(o, c)] for o in others]) for c in labels}
        pick = min(labels, key=lambda c: (score[c], labels.index(c)))
        held[log] = {"chosen_on_others": pick, "error_m": err[(log, pick)],
                     "best_on_itself": min(labels, key=lambda c: err[(log, c)]),
                     "best_error_m": min(err[(log, c)] for c in labels)}
    meta = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime(t0)), "seconds": time.time() - t0,
            "load_average_start": load0, "load_average_end": os.getloadavg(), "workers": args.workers}
    args.out.mkdir(parents=True, exist_ok=True)
    from semgraph.atomicio import atomic_write_text

    atomic_write_text(args.out / "log_floor_selection.json",
                      json.dumps({"meta": meta, "rows": rows, "held_out": held}, indent=1, default=float))
    lines = ["# SLAM front end on every CARMEN log: leave-one-log-out choice of the real-log settings",
             "", f"`nice python benchmarks/log_floor_selection.py --workers {args.workers}"
             + ("" if args.intel_raw is None else " --intel-raw DIR") + "`, "
             f"{meta['date']}, {meta['seconds'] / 60:.1f} min, load average {load0[0]:.2f} -> {meta['load_average_end'][0]:.2f}. "
             "REAL DATA; every figure measured by this run. Position RMS (m) after a least-squares rigid fit to the "
             "log's corrected poses (a Radish SLAM result, not ground truth); the ODOM records carry that result plus "
             "noise, so their column is a reference point, not drifting odometry"
             + ("" if args.intel_raw is None else f" -- except {RAW_INTEL}: the Intel log's own raw odometry "
                "(gmapping's 910-scan subset, not redistributed), against gmapping's corrected poses") + ". "
             "Front end as shipped (`real_log_config`, odometry-noise calibration on); only the two settings varied.", "",
             "| setting | " + " | ".join(args.logs) + " |", "|---|" + "---|" * len(args.logs)]
    for c in labels:
        lines.append(f"| {c} | " + " | ".join(f"{err[(log, c)]:.3f}" for log in args.logs) + " |")
    lines.append("| ODOM records alone | " + " | ".join(f"{odom[log]:.3f}" for log in args.logs) + " |")
    overall = {c: _geo_mean([err[(log, c)] for log in args.logs]) for c in labels}
    lines += ["", "Geometric mean over all logs (the rule ships the lowest): " + "; ".join(
        f"{c} {overall[c]:.3f}" for c in sorted(labels, key=lambda c: overall[c])) + "."]
    lines += ["", "| held-out log | setting chosen on the other logs (geometric mean) | its error there | best setting on the log itself | best error |",
              "|---|---|---|---|---|"]
    for log in args.logs:
        h = held[log]
        lines.append(f"| {log} | {h['chosen_on_others']} | {h['error_m']:.3f} | {h['best_on_itself']} | {h['best_error_m']:.3f} |")
    closures = {(r["log"], r["candidate"]): r["loop_closures"] for r in rows}
    lines += ["", "Loop closures found: " + "; ".join(
        f"{log} {min(closures[(log, c)] for c in labels)}-{max(closures[(log, c)] for c in labels)}" for log in args.logs)]
    atomic_write_text(args.out / "log_floor_selection.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
