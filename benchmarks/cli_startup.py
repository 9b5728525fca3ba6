#!/usr/bin/env python
"""Start-up time of the command line: ``semgraph query`` on the bundled example map (issue 13: <= 0.5 s).

Each command runs as a fresh subprocess (what a user types), interleaved round-robin over ``--repeats`` rounds
so that the machine's load hits all of them alike; median wall time and median CPU time (user + sys of the
child) are reported.  Measured side by side in this one run:

* ``python -c pass`` -- the bare interpreter (the floor no command can go below);
* ``python -c "import numpy"`` -- numpy alone (semgraph needs it);
* ``python -c "import scipy.stats"`` -- the import that used to dominate every query (~2.8 s in issue 13);
* ``semgraph query MAP "P(room3)"`` -- the command under test, on ``semgraph/data/maps/office_story.json``;
* ``semgraph --help`` -- argument parsing only.

Byte-code caching is on for the children (``PYTHONDONTWRITEBYTECODE`` removed; one warm-up run writes the
``.pyc`` files), as after a ``pip install``.  The ``python -X importtime`` profile of one query is saved too
(the 15 slowest imports, cumulative microseconds).

Writes ``benchmarks/results/cli_startup.{json,md}``.
Run: ``python benchmarks/cli_startup.py [--repeats 9]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
MAP = ROOT / "semgraph" / "data" / "maps" / "office_story.json"
TARGET_S = 0.5


def _env() -> dict:
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def commands() -> dict[str, list[str]]:
    py = sys.executable
    cli = [py, "-m", "semgraph"]
    return {
        "python -c pass": [py, "-c", "pass"],
        "import numpy": [py, "-c", "import numpy"],
        "import scipy.stats": [py, "-c", "import scipy.stats"],
        "semgraph query": [*cli, "query", str(MAP), "P(room3)"],
        "semgraph --help": [*cli, "--help"],
    }


def run_once(cmd: list[str], env: dict) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr.decode()[-500:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def import_profile(env: dict, top: int = 15) -> dict:
    cmd = [sys.executable, "-X", "importtime", "-m", "semgraph", "query", str(MAP), "P(room3)"]
    err = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stderr
    rows = []
    for line in err.splitlines():
        if not line.startswith("import time:") or "cumulative" in line:
            continue
        self_us, cum_us, name = line[len("import time:"):].split("|")
        rows.append({"module": name.strip(), "self_us": int(self_us), "cumulative_us": int(cum_us)})
    modules = {r["module"] for r in rows}
    rows.sort(key=lambda r: -r["cumulative_us"])
    return {"top": rows[:top], "imports_scipy": any(m == "scipy" or m.startswith("scipy.") for m in modules),
            "imports_numba": any(m == "numba" for m in modules), "n_modules": len(rows)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args(argv)
    env = _env()
    cmds = commands()
    for cmd in cmds.values():  # warm-up: write .pyc files, fill the OS file cache
        run_once(cmd, env)
    samples = {k: {"wall": [], "cpu": []} for k in cmds}
    for _ in range(args.repeats):
        for name, cmd in cmds.items():
            w, c = run_once(cmd, env)
            samples[name]["wall"].append(w)
            samples[name]["cpu"].append(c)
    load = os.getloadavg()
    summary = {k: {"wall_median_s": statistics.median(v["wall"]), "wall_min_s": min(v["wall"]),
                   "cpu_median_s": statistics.median(v["cpu"]), "wall_s": v["wall"], "cpu_s": v["cpu"]}
               for k, v in samples.items()}
    q, base = summary["semgraph query"], summary["python -c pass"]
    result = {
        "benchmark": "cli_startup",
        "what": "semgraph query on the bundled example map (4 rooms), fresh subprocess per run",
        "map": str(MAP.relative_to(ROOT)),
        "repeats": args.repeats,
        "target_s": TARGET_S,
        "query_wall_median_s": q["wall_median_s"],
        "query_cpu_median_s": q["cpu_median_s"],
        "query_over_bare_python_wall_s": q["wall_median_s"] - base["wall_median_s"],
        "meets_target_wall": q["wall_median_s"] <= TARGET_S,
        "commands": summary,
        "import_profile": import_profile(env),
        "machine": {"python": platform.python_version(), "platform": platform.platform(), "cpus": os.cpu_count(),
                    "load_average_1_5_15": load},
        "measured": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "cli_startup.json").write_text(json.dumps(result, indent=1) + "\n")
    lines = [
        "# CLI start-up (`benchmarks/cli_startup.py`)",
        "",
        f"Measured {result['measured']} on this machine ({os.cpu_count()} CPUs, load average "
        f"{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} during the run), {args.repeats} interleaved rounds, fresh "
        "subprocess per run, byte-code cached.",
        "",
        "| command | median wall (s) | min wall (s) | median CPU (s) |",
        "|---|---:|---:|---:|",
    ]
    for k, v in summary.items():
        lines.append(f"| `{k}` | {v['wall_median_s']:.3f} | {v['wall_min_s']:.3f} | {v['cpu_median_s']:.3f} |")
    prof = result["import_profile"]
    lines += [
        "",
        f"`semgraph query` median wall {q['wall_median_s']:.3f} s (target {TARGET_S} s: "
        f"{'met' if result['meets_target_wall'] else 'NOT met'}), {result['query_over_bare_python_wall_s']:.3f} s above the "
        f"bare interpreter. The query imports {prof['n_modules']} modules; scipy imported: "
        f"{'yes' if prof['imports_scipy'] else 'no'}; numba imported: {'yes' if prof['imports_numba'] else 'no'}.",
        "",
        "Slowest imports of one query (`python -X importtime`, cumulative):",
        "",
        "| module | cumulative (ms) | self (ms) |",
        "|---|---:|---:|",
    ]
    for r in prof["top"]:
        lines.append(f"| `{r['module']}` | {r['cumulative_us'] / 1000:.1f} | {r['self_us'] / 1000:.1f} |")
    (RESULTS / "cli_startup.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
