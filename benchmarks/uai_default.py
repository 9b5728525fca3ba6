#!/usr/bin/env python
"""``semgraph infer`` with its DEFAULT options on every UAI 2014 instance of the shared data and on
generated deterministic (pedigree-style) models: does each answer match the reference, or say
clearly that it did not converge / used exact inference -- and does none claim a false "zero
probability"?

Per instance the script runs the CLI in-process (``semgraph infer MODEL -o OUT``, evidence from
``MODEL.evid``), records exit status, the method that produced the answer and the max absolute
marginal error against the instance's ``.MAR`` reference. Verdicts:

* ``exact``      -- the answer came from exact inference (error should be ~0);
* ``ok``         -- BP converged and its error is within libDAI BP's error + 0.01, where libDAI's
                    error is the best of its SEQRND / SEQMAX / PARALL figures, a *recorded anchor*
                    from ``../shared/anchors/libdai_uai2014.md`` (not run here); instances without an
                    anchor need error <= 0.01;
* ``flagged``    -- exit 3: the CLI says the answer did not converge (or BP found no support and exact
                    was too large);
* ``FAIL``       -- converged answer outside the bound, or any error exit (``false zero`` if it
                    claims zero probability).

Pedigree models (:func:`semgraph.chaingraph.generators.pedigree_model`): reference = exact inference;
also the parallel (default) and sequential BP schedules through the API, to compare them.

Run: ``python benchmarks/uai_default.py [--families Grids DBN ...] [--pedigrees 8]``; writes
``benchmarks/results/uai_default.{json,md}``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import re
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from semgraph.atomicio import atomic_write_text
from semgraph.chaingraph import exact_infer, loopy_bp, read_uai, write_uai, write_uai_evidence
from semgraph.chaingraph.formats import read_mar
from semgraph.chaingraph.generators import pedigree_model
from semgraph.cli import main as cli_main
from semgraph.config import PROJECT_ROOT, data_root

RESULTS = Path(__file__).resolve().parent / "results"
ANCHOR = PROJECT_ROOT.parent / "shared" / "anchors" / "libdai_uai2014.md"


def parse_anchor(path: Path) -> dict[str, dict]:
    """instance -> {schedule: (time s, err, converged)} from the recorded libDAI table."""
    rows = {}
    if not path.exists():
        return rows
    for line in path.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 12 or not re.match(r"[A-Za-z]+_\d+$", cells[0]):
            continue
        rows[cells[0]] = {name: (float(cells[3 + 3 * k].split()[0]), float(cells[4 + 3 * k]), cells[5 + 3 * k] == "yes")
                          for k, name in enumerate(("SEQRND", "SEQMAX", "PARALL"))}
    return rows


def run_cli(model: Path, out: Path) -> tuple[int, str, float]:
    err = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            rc = cli_main(["infer", str(model), "-o", str(out)])
        except SystemExit as exc:  # pragma: no cover - argparse
            rc = int(exc.code or 0)
        except Exception as exc:  # noqa: BLE001 - a crash is a result here
            print(f"semgraph infer: CRASH {type(exc).__name__}: {exc}", file=err)
            rc = -1
    return rc, err.getvalue(), time.perf_counter() - t0


def summary_field(text: str, key: str) -> str | None:
    m = re.search(rf"^semgraph infer: {key} (.*)$", text, re.MULTILINE)
    return m.group(1) if m else None


def judge(rc: int, stderr: str, err: float | None, method: str, bound: float) -> str:
    if rc == 3:
        return "flagged"
    if rc != 0:
        return "FAIL (false zero)" if "zero probability" in stderr else "FAIL (error)"
    if method.startswith("exact"):
        return "exact" if err is not None and err < 1e-6 else "FAIL (exact off)"
    return "ok" if err is not None and err <= bound else "FAIL (error above bound)"


def bench_uai(families: list[str] | None, work: Path) -> list[dict]:
    root = data_root()
    folder = None if root is None else Path(root) / "uai2014"
    if folder is None or not folder.is_dir():
        print("UAI section skipped: shared data not found")
        return []
    anchor = parse_anchor(ANCHOR)
    rows = []
    for model in sorted(folder.glob("*.uai"), key=lambda p: (p.stem.split("_")[0], int(p.stem.split("_")[1]))):
        name = model.stem
        if families and name.split("_")[0] not in families:
            continue
        out = work / f"{name}.MAR"
        rc, stderr, secs = run_cli(model, out)
        err = None
        if rc in (0, 3) and out.exists():
            g = read_uai(model)
            ref = read_mar(str(model) + ".MAR", g)
            got = read_mar(out, g)
            err = max(float(np.abs(a - b).max()) for a, b in zip(got, ref))
        method = (summary_field(stderr, "method") or "?").split(" (")[0]
        lib = anchor.get(name)
        lib_best = min(v[1] for v in lib.values()) if lib else None
        bound = (lib_best + 0.01) if lib else 0.01
        row = {"instance": name, "exit": rc, "method": method, "seconds": secs, "err": err,
               "libdai_best_err_recorded": lib_best, "bound": bound,
               "converged": summary_field(stderr, "converged"),
               "tried": summary_field(stderr, "tried:"),
               "verdict": judge(rc, stderr, err, method, bound)}
        if row["verdict"].startswith("FAIL"):
            row["stderr_tail"] = stderr.strip().splitlines()[-3:]
        rows.append(row)
        print(f"{name:22s} exit {rc} {method:18s} {secs:7.2f}s err {err if err is None else round(err, 4)} "
              f"bound {bound:.4f} -> {row['verdict']}", flush=True)
        if out.exists():
            out.unlink()
    return rows


def bench_pedigrees(n: int, work: Path) -> list[dict]:
    rows = []
    for seed in range(n):
        ped = pedigree_model(3 + seed % 2, 4 + seed % 3, 2 + seed % 2, 2 + (seed // 2) % 2, seed=seed)
        g = ped.graph
        model = work / f"pedigree_{seed}.uai"
        write_uai(g, model)
        write_uai_evidence(g.evidence, str(model) + ".evid", g)
        ex = exact_infer(g)
        names = g.variable_names
        out = work / f"pedigree_{seed}.MAR"
        rc, stderr, secs = run_cli(model, out)
        err = None
        if rc in (0, 3) and out.exists():
            got = read_mar(out, read_uai(model))
            err = max(float(np.abs(a - ex.marginals[v]).max()) for a, v in zip(got, names))
        method = (summary_field(stderr, "method") or "?").split(" (")[0]
        row = {"model": f"pedigree seed {seed}", "vars": g.num_variables, "factors": g.num_factors,
               "observed": len(ped.observed), "exit": rc, "method": method, "seconds": secs, "err": err,
               "verdict": judge(rc, stderr, err, method, 0.01)}
        for sched in ("parallel", "sequential"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    r = loopy_bp(g, schedule=sched)
                    row[f"bp_{sched}"] = {"converged": bool(r.converged), "iterations": r.iterations,
                                          "err_vs_exact": r.max_abs_difference(ex), "support": r.details["support"]}
                except ValueError as exc:
                    row[f"bp_{sched}"] = {"error": f"{type(exc).__name__}: {exc}"[:200]}
        rows.append(row)
        print(json.dumps(row, default=float)[:400], flush=True)
    return rows


def markdown(uai: list[dict], peds: list[dict], meta: dict) -> str:
    out = ["# `semgraph infer` with default options (`benchmarks/uai_default.py`)", "",
           f"Date {meta['date']}, commit {meta['commit']}. Every figure below was measured by this script, "
           "except the libDAI errors, which are **recorded anchors** copied from "
           "`../shared/anchors/libdai_uai2014.md` (libDAI 0.3 BP, best of SEQRND/SEQMAX/PARALL; not run here). "
           "Bound = recorded libDAI error + 0.01 (0.01 where the anchor table has no row).", ""]
    if uai:
        counts: dict[str, int] = {}
        for r in uai:
            counts[r["verdict"]] = counts.get(r["verdict"], 0) + 1
        out += [f"## UAI 2014 ({len(uai)} instances): " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())), "",
                "| instance | exit | method | time | max err | libDAI err (recorded) | bound | verdict |",
                "|---|---|---|---|---|---|---|---|"]
        for r in uai:
            e = "-" if r["err"] is None else f"{r['err']:.4f}"
            lib = "-" if r["libdai_best_err_recorded"] is None else f"{r['libdai_best_err_recorded']:.4f}"
            out.append(f"| {r['instance']} | {r['exit']} | {r['method']} | {r['seconds']:.2f} s | {e} | {lib} | "
                       f"{r['bound']:.4f} | {r['verdict']} |")
    if peds:
        out += ["", f"## Generated pedigree models ({len(peds)}; reference: exact inference)", "",
                "| model | vars | factors | observed | exit | method | max err | BP parallel err (conv) | "
                "BP sequential err (conv) | verdict |", "|---|---|---|---|---|---|---|---|---|---|"]

        def bp(d):
            return d["error"][:40] if "error" in d else f"{d['err_vs_exact']:.4f} ({'yes' if d['converged'] else 'no'})"

        for r in peds:
            e = "-" if r["err"] is None else f"{r['err']:.1e}"
            out.append(f"| {r['model']} | {r['vars']} | {r['factors']} | {r['observed']} | {r['exit']} | {r['method']} | "
                       f"{e} | {bp(r['bp_parallel'])} | {bp(r['bp_sequential'])} | {r['verdict']} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--families", nargs="*", default=None, help="UAI families to run (default all)")
    ap.add_argument("--pedigrees", type=int, default=8, help="generated pedigree models (0: none)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    import subprocess

    commit = subprocess.run(["git", "-C", str(PROJECT_ROOT), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    meta = {"date": time.strftime("%Y-%m-%d %H:%M"), "commit": commit}
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="semgraph-uai-") as tmp:
        work = Path(tmp)
        peds = bench_pedigrees(args.pedigrees, work) if args.pedigrees else []
        uai = bench_uai(args.families, work)
    atomic_write_text(args.out / "uai_default.json", json.dumps({"meta": meta, "uai": uai, "pedigrees": peds},
                                                           indent=1, default=float))
    atomic_write_text(args.out / "uai_default.md", markdown(uai, peds, meta))
    print(f"wrote {args.out / 'uai_default.json'} and {args.out / 'uai_default.md'}")
    bad = [r for r in uai + peds if r["verdict"].startswith("FAIL")]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
