"""The whole pipeline (``semgraph run --log``) on the Intel Research Lab log with its RAW odometry.

Usage::

    git clone https://github.com/xiaofeng419/ROBOTICS_2DSCAN_SLAM /tmp/xiaofeng
    git -C /tmp/xiaofeng checkout d469252f5b33e574bd239ad2625779497ac1d4cc
    nice python benchmarks/intel_raw_log.py --source /tmp/xiaofeng/DataSet/PreprocessedData
    nice python benchmarks/intel_raw_log.py --source /tmp/xiaofeng/DataSet/PreprocessedData --no-calibration

REAL DATA: the Intel Research Lab log (Dirk Haehnel) in the 910-scan subset gmapping uses, as
preprocessed to JSON by the public repository xiaofeng419/ROBOTICS_2DSCAN_SLAM (commit
``d469252f``, ``DataSet/PreprocessedData/intel_gfs`` and ``intel_corrected_log``; the files may also carry
a ``.json`` suffix).  ``intel_gfs`` holds, per raw-log time stamp, the 180 ranges and the **raw odometry
pose gmapping recorded** (from ``intel.gfs``); ``intel_corrected_log`` the same ranges with the
**corrected pose** (from ``intel.gfs.log``).  That repository states no licence, so the data is not
committed here: pass its folder with ``--source``.

The two files are converted (:func:`flaser_lines`) to a CARMEN log of ``FLASER`` records in a temporary
folder -- ``x y theta`` = the corrected pose (the reader keeps it as the reference, it never reaches the
mapper), ``odom_x odom_y odom_theta`` = the raw odometry, scans in time order -- and that log goes through
exactly what ``semgraph run --log FILE`` runs (:func:`semgraph.log_run.run_log` and
:func:`~semgraph.log_run.write_log_outputs`, real-log front end
:func:`~semgraph.slam.scan_slam.real_log_config` with its odometry-noise calibration).  Unlike the
Radish ``intel-corrected`` log of ``carmen/`` (whose ODOM records are the corrected trajectory plus noise),
the odometry here is the robot's own dead reckoning, tens of metres off after four laps.

``--no-calibration``: the same with ``real_log_config(odometry_calibration=False)``, into
``<out>/no_calibration``.  Written: the outputs of ``write_log_outputs`` and ``benchmark.json`` (headline
figures, load, command) in the variant's folder, and ``<out>/README.md`` (provenance and a row per variant
run so far).  Default ``<out>``: ``benchmarks/results/log_runs/intel_raw``.  The corrected poses are
themselves a SLAM result, not ground truth; figures are position differences to them.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results" / "log_runs" / "intel_raw"

REPO = "https://github.com/xiaofeng419/ROBOTICS_2DSCAN_SLAM"
COMMIT = "d469252f5b33e574bd239ad2625779497ac1d4cc"
#: the two inputs (each found with or without a ``.json`` suffix)
RAW, CORRECTED = "intel_gfs", "intel_corrected_log"
LOG_NAME = "intel_raw910.log"


class SourceError(ValueError):
    """Input files missing or not of the expected structure (the text names the file and what is wrong)."""


def find_input(source: Path, name: str) -> Path:
    """``source/name`` or ``source/name.json``; :class:`SourceError` naming both when neither exists."""
    for p in (source / name, source / f"{name}.json"):
        if p.is_file():
            return p
    raise SourceError(f"{source}: no {name} (or {name}.json) -- expected {REPO} at {COMMIT[:8]}, "
                      "DataSet/PreprocessedData/")


def load_scans(path: Path) -> dict[str, dict]:
    """``{time stamp string: {"x", "y", "theta", "range"}}`` of one of the JSON files, structure checked."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise SourceError(f"{path}: not readable as JSON ({exc})") from None
    scans = doc.get("map") if isinstance(doc, dict) else None
    if not isinstance(scans, dict) or not scans:
        raise SourceError(f"{path}: expected a JSON object with a non-empty object 'map' of scans by time stamp")
    for stamp, s in scans.items():
        try:
            float(stamp)
        except ValueError:
            raise SourceError(f"{path}: scan key {stamp!r} is not a time stamp") from None
        if not isinstance(s, dict):
            raise SourceError(f"{path}: scan {stamp}: expected an object, got {type(s).__name__}")
        for k in ("x", "y", "theta"):
            v = s.get(k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise SourceError(f"{path}: scan {stamp}: '{k}' must be a finite number, got {v!r}")
        r = s.get("range")
        if (not isinstance(r, list) or not r
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in r)):
            raise SourceError(f"{path}: scan {stamp}: 'range' must be a non-empty list of finite numbers")
    return scans


def flaser_lines(raw: dict[str, dict], corrected: dict[str, dict], *, raw_name: str = RAW,
                 corrected_name: str = CORRECTED) -> list[str]:
    """CARMEN log lines: a ``PARAM`` header and one ``FLASER`` per scan in time order, ``x y theta`` =
    the corrected pose, ``odom_*`` = the raw odometry, time stamps = the JSON keys.  The two files must
    hold the same time stamps and, per stamp, the same ranges (:class:`SourceError` otherwise)."""
    only_raw, only_cor = sorted(set(raw) - set(corrected), key=float), sorted(set(corrected) - set(raw), key=float)
    if only_raw or only_cor:
        raise SourceError(f"{raw_name} and {corrected_name} hold different scans: {len(only_raw)} time stamps only "
                          f"in {raw_name} (first {only_raw[:1]}), {len(only_cor)} only in {corrected_name} "
                          f"(first {only_cor[:1]})")
    lines = [f"# Intel Research Lab (Dirk Haehnel), {len(raw)} scans; odom = raw odometry ({raw_name}), "
             f"pose = corrected ({corrected_name})",
             f"# converted by benchmarks/intel_raw_log.py from {REPO}@{COMMIT[:8]} DataSet/PreprocessedData/",
             "PARAM robot_frontlaser_offset 0.0 nohost 0"]
    for stamp in sorted(raw, key=float):
        r, c = raw[stamp], corrected[stamp]
        if [float(v) for v in r["range"]] != [float(v) for v in c["range"]]:
            raise SourceError(f"scan {stamp}: the range arrays of {raw_name} ({len(r['range'])} beams) and "
                              f"{corrected_name} ({len(c['range'])} beams) differ")
        nums = [*r["range"], c["x"], c["y"], c["theta"], r["x"], r["y"], r["theta"]]
        lines.append(f"FLASER {len(r['range'])} " + " ".join(repr(float(v)) for v in nums) + f" {stamp} raw {stamp}")
    return lines


def write_carmen_log(source: Path, path: Path) -> Path:
    """Convert the two input files of ``source`` into the CARMEN log ``path`` (see :func:`flaser_lines`)."""
    from semgraph.atomicio import atomic_write_text

    rp, cp = find_input(source, RAW), find_input(source, CORRECTED)
    lines = flaser_lines(load_scans(rp), load_scans(cp), raw_name=rp.name, corrected_name=cp.name)
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def position_error(traj: np.ndarray, ref: np.ndarray) -> dict:
    """RMS / max position difference (m) of ``traj`` to ``ref`` after the report's two alignments."""
    from semgraph.slam.alignment import align_2d

    out = {}
    for method in ("first", "lsq"):
        e = np.hypot(*(align_2d(traj, ref, method)[:, :2] - ref[:, :2]).T)
        out[method] = {"rms_m": float(np.sqrt(np.mean(e**2))), "max_m": float(e.max())}
    return out


def run(source: Path, out: Path, *, calibration: bool = True) -> dict:
    """The pipeline on the converted log into ``out``; returns the headline figures."""
    from semgraph.log_run import run_log, write_log_outputs
    from semgraph.robot_logs import read_log

    load0 = os.getloadavg()
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="intel_raw_") as tmp:
        log_path = write_carmen_log(Path(source), Path(tmp) / LOG_NAME)
        everything = read_log(log_path, min_distance=0.0, min_rotation=0.0)  # all scans, for dead reckoning
        log = read_log(log_path)  # what `semgraph run --log` reads
    log.source = LOG_NAME  # the temporary folder is gone; the report names the log
    config = None
    if not calibration:
        from semgraph.mapper import MapperConfig
        from semgraph.slam.scan_slam import real_log_config

        config = MapperConfig(slam=real_log_config(odometry_calibration=False))
    result = run_log(log, config=config)
    out.mkdir(parents=True, exist_ok=True)
    text = write_log_outputs(result, out, seconds=time.perf_counter() - t_start)
    report = json.loads((out / "report.json").read_text())
    slam = report["slam"]
    row = {"variant": "calibrated" if calibration else "no calibration",
           "odometry_calibration": calibration,
           "command": "nice python benchmarks/intel_raw_log.py --source DIR" + ("" if calibration else " --no-calibration"),
           "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
           "load_average_start": list(load0), "load_average_end": list(os.getloadavg()),
           "scans_read": log.n_scans_read, "scans_used": log.n_scans,
           "trajectory": report["trajectory_vs_corrected_log"],
           "loop_closures": slam["loop_closures"], "loop_attempts": slam["loop_attempts"],
           "dead_reckoning_all_scans": position_error(everything.odometry_poses, everything.reference_poses),
           "mapper_scan_cpu_ms": report["mapper_scan_cpu_ms"],
           "seconds_mapping": report["seconds_mapping"], "seconds_total": report["seconds_total"],
           "calibration_line": next((ln for ln in text.splitlines() if ln.startswith("odometry noise measured")), None)}
    if calibration:
        row["odometry_std_scale"] = [float(v) for v in np.sqrt(slam["odometry_variance_scale"])]
        row["odometry_variance_scale"] = [float(v) for v in slam["odometry_variance_scale"]]
        row["odometry_heading_bias_std"] = float(slam["odometry_heading_bias"])
    from semgraph.atomicio import atomic_write_text

    atomic_write_text(out / "benchmark.json", json.dumps(row, indent=1, default=float) + "\n")
    return row


def _row(r: dict) -> str:
    t, d = r["trajectory"], r["dead_reckoning_all_scans"]
    cal = ("variance scale x {:.2f} / y {:.2f} / theta {:.2f}, heading bias {:+.2f} std".format(
        *r["odometry_variance_scale"], r["odometry_heading_bias_std"]) if r["odometry_calibration"] else "off")
    return (f"| {r['variant']} | {t['lsq']['rms_m']:.3f} / {t['lsq']['max_m']:.3f} | {t['first']['rms_m']:.3f} / "
            f"{t['first']['max_m']:.3f} | {r['loop_closures']} | {cal} | {t['odometry_lsq']['rms_m']:.2f} / "
            f"{t['odometry_first']['rms_m']:.2f} | {d['lsq']['rms_m']:.2f} / {d['first']['rms_m']:.2f} | "
            f"{r['mapper_scan_cpu_ms']['p50']:.1f} / {r['mapper_scan_cpu_ms']['p99']:.1f} | "
            f"{r['load_average_start'][0]:.1f} |")


def readme(rows: list[dict]) -> str:
    """``README.md`` of the results folder: provenance, commands and one row per variant run."""
    lines = [
        "# Whole pipeline on the Intel Research Lab log with its raw odometry",
        "",
        "Data: Intel Research Lab, Seattle (Dirk Hähnel), the 910-scan subset gmapping uses. Raw odometry = the",
        "odometry pose gmapping recorded per scan in `intel.gfs`; corrected pose = `intel.gfs.log` (a SLAM result,",
        "not ground truth). Both as preprocessed JSON (`DataSet/PreprocessedData/intel_gfs`, `intel_corrected_log`)",
        f"of {REPO}",
        f"at commit `{COMMIT}`. That repository states no licence: the data is **not** redistributed",
        "here; `benchmarks/intel_raw_log.py` converts it to a CARMEN `FLASER` log in a temporary folder",
        "(pose = corrected, reference only; odom = raw) and runs what `semgraph run --log` runs.",
        "",
        "```",
        f"git clone {REPO} /tmp/xiaofeng && git -C /tmp/xiaofeng checkout {COMMIT[:8]}",
        "nice python benchmarks/intel_raw_log.py --source /tmp/xiaofeng/DataSet/PreprocessedData",
        "nice python benchmarks/intel_raw_log.py --source /tmp/xiaofeng/DataSet/PreprocessedData --no-calibration",
        "```",
        "",
        "Measured (position difference to the corrected poses, metres; least-squares rigid fit / first pose aligned",
        "as `report.txt` gives them). *Odometry* = the raw odometry poses themselves (nothing composed) on the scans",
        "the pipeline keeps (the report's figure) and on all 910 scans. CPU: mapper per scan, ms. Load: 1-minute",
        "load average at the start (2 shared cores).",
        "",
        "| variant | pipeline RMS / max (lsq) | RMS / max (first pose) | closures | odometry calibration (final) "
        "| odometry RMS kept scans (lsq / first) | odometry RMS all 910 (lsq / first) | CPU p50 / p99 | load |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    lines += [_row(r) for r in rows]
    lines += [""]
    for r in rows:
        where = "this folder" if r["odometry_calibration"] else "`no_calibration/`"
        lines.append(f"- {r['variant']} ({where}): `{r['command']}`, {r['date']}, {r['scans_used']} scans used of "
                     f"{r['scans_read']}, {r['loop_attempts']} closure attempts, mapping {r['seconds_mapping']:.0f} s, "
                     "load average " + " / ".join(f"{v:.2f}" for v in r["load_average_start"]) + " at the start, "
                     + " / ".join(f"{v:.2f}" for v in r["load_average_end"]) + " at the end.")
        if r.get("calibration_line"):
            lines.append(f"  Report: \"{r['calibration_line']}\"")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", type=Path, required=True,
                    help=f"folder with {RAW} and {CORRECTED} (DataSet/PreprocessedData of {REPO})")
    ap.add_argument("-o", "--out", type=Path, default=RESULTS, help="results folder (default: %(default)s)")
    ap.add_argument("--no-calibration", action="store_true",
                    help="real_log_config(odometry_calibration=False), into <out>/no_calibration")
    args = ap.parse_args(argv)
    from semgraph.atomicio import atomic_write_text

    try:
        for name in (RAW, CORRECTED):  # fail before any work
            find_input(args.source, name)
        target = args.out / "no_calibration" if args.no_calibration else args.out
        row = run(args.source, target, calibration=not args.no_calibration)
    except SourceError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    t = row["trajectory"]
    print(f"intel raw odometry, {row['variant']}: {t['lsq']['rms_m']:.3f} m RMS / {t['lsq']['max_m']:.3f} m max "
          f"(least-squares fit), first pose aligned {t['first']['rms_m']:.3f} / {t['first']['max_m']:.3f}; "
          f"{row['loop_closures']} closures; raw odometry {t['odometry_lsq']['rms_m']:.2f} / "
          f"{t['odometry_first']['rms_m']:.2f} m RMS (lsq / first)")
    rows = []
    for folder in (args.out, args.out / "no_calibration"):
        if (folder / "benchmark.json").is_file():
            rows.append(json.loads((folder / "benchmark.json").read_text()))
    atomic_write_text(args.out / "README.md", readme(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
