"""``semgraph infer MODEL.uai|MODEL.fg -o OUT.MAR``: marginals of a model file, UAI-solver style.

Reads a UAI (``.uai``) or libDAI (``.fg``) model, applies the evidence of ``--evid FILE`` (default
``MODEL.evid``, e.g. ``model.uai.evid``, when that file exists; UAI 2010 or 2014 form, variable
indices in the model's variable order), runs :func:`semgraph.chaingraph.inference.infer` and
writes the marginals in the UAI ``MAR`` form (variables in the model's order; with
``--mode max`` the normalised max-marginals). A summary goes to stderr::

    semgraph infer: model grid.uai: 100 variables, 300 factors, 0 observed
    semgraph infer: method bp (schedule parallel, mode sum, damping 0, tol 1e-09, max-iter 10000)
    semgraph infer: time 0.052 s (read 0.011 s, inference 0.041 s)
    semgraph infer: iterations 37
    semgraph infer: final residual 6.1e-10
    semgraph infer: converged yes
    semgraph infer: wrote grid.MAR

With ``--method auto`` (the default) exact inference runs when its junction tree is small; otherwise
BP, and if BP does not converge (or finds no support for a variable) a sequential-schedule retry, a
damped retry, then exact
inference if it fits a budget (:func:`semgraph.chaingraph.inference.infer`); on a loopy model a
converged BP answer -- a fixed point of an approximation -- is replaced by exact inference when that
fits the same budgets (``--exact-budget``: table entries held in memory at once, 10 to 15 bytes each at
the peak; sum-product beyond it is streamed, holding the separators only; ``--exact-work``: clique-table
entries of one pass, i.e. the time, about a minute at the default 2e9), otherwise followed by a few
restarts and the fixed point with the lowest Bethe free energy is kept.  The ``method`` line says which method produced the answer, ``tried:`` what ran.

Exit status: 0 on success (a model with zero entries whose possibility BP could not show gets a
``warning:`` line); 3 when BP did not converge, which the summary states on a ``NOT CONVERGED``
line (the marginals are still written; ``--allow-nonconvergence`` makes this exit 0), or when BP
found no support for a variable and exact inference was too large (nothing written); 2 on bad input (unreadable or malformed files, bad options, evidence that exact
inference or a loop-free graph proves to have zero probability), reported as one ``error:`` line.
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

PROG = "semgraph infer"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "infer",
        help="marginals of a .uai / .fg model (writes the UAI MAR format)",
        description="Run loopy belief propagation or exact inference on a UAI or libDAI model file and "
        "write the variable marginals in the UAI MAR format. Summary (time, iterations, final residual, "
        "convergence) on stderr.",
    )
    p.add_argument("model", help="model file: UAI (.uai, MARKOV or BAYES) or libDAI (.fg)")
    p.add_argument("-o", "--output", default=None,
                   help="output MAR file ('-' for stdout; default: MODEL_semgraph.MAR next to the model)")
    p.add_argument("--evid", default=None,
                   help="evidence file (UAI .evid, 2010 or 2014 form; default MODEL.evid if it exists)")
    p.add_argument("--no-evid", action="store_true", help="ignore evidence, even MODEL.evid")
    p.add_argument("--method", choices=["auto", "bp", "exact"], default="auto",
                   help="auto: exact when cheap, loopy BP otherwise (restarts on loopy models, the lowest "
                   "Bethe free energy kept; retries and exact when BP fails) (default auto)")
    p.add_argument("--schedule", choices=["parallel", "sequential", "residual"], default="parallel",
                   help="BP message schedule (default parallel)")
    p.add_argument("--mode", choices=["sum", "max"], default="sum",
                   help="sum-product marginals or max-product max-marginals (default sum)")
    p.add_argument("--damping", type=float, default=0.0, help="BP damping in [0, 1) (default 0)")
    p.add_argument("--tol", type=float, default=1e-9,
                   help="BP tolerance on the max change of any belief (default 1e-9)")
    p.add_argument("--max-iter", type=int, default=10000, help="BP iteration limit (default 10000)")
    p.add_argument("--time-limit", type=float, default=None, help="BP time limit in seconds (default none)")
    p.add_argument("--exact-budget", type=float, default=None, metavar="ENTRIES",
                   help="--method auto: table entries exact inference may hold in memory (3.5e8 may need "
                   "~5 GB; larger sum-product junction trees are streamed, holding their separators only) to "
                   "replace a failed BP run or an approximate one on a loopy model (default 3.5e8; 0: keep "
                   "BP's answer)")
    p.add_argument("--exact-work", type=float, default=None, metavar="ENTRIES",
                   help="--method auto: clique-table entries (all cliques, one pass) exact inference may "
                   "take to replace BP's answer; bounds its time, about a minute at the default 2e9")
    p.add_argument("--allow-nonconvergence", action="store_true",
                   help="exit 0 even when the answer written did not converge (default: exit 3)")
    p.set_defaults(func=handler)


def _say(msg: str) -> None:
    print(f"{PROG}: {msg}", file=sys.stderr)


def _check_options(args) -> None:
    from semgraph.cli import CLIError

    if not (math.isfinite(args.damping) and 0.0 <= args.damping < 1.0):
        raise CLIError(f"--damping must be in [0, 1), got {args.damping}")
    if not (math.isfinite(args.tol) and args.tol > 0):
        raise CLIError(f"--tol must be a positive number, got {args.tol}")
    if args.max_iter < 1:
        raise CLIError(f"--max-iter must be >= 1, got {args.max_iter}")
    if args.time_limit is not None and not (args.time_limit > 0):
        raise CLIError(f"--time-limit must be a positive number of seconds, got {args.time_limit}")
    if args.exact_budget is not None and not (math.isfinite(args.exact_budget) and 0 <= args.exact_budget <= 1e15):
        raise CLIError(f"--exact-budget must be a number of table entries in [0, 1e15], got {args.exact_budget}")
    if args.exact_work is not None and not (math.isfinite(args.exact_work) and 0 <= args.exact_work <= 1e15):
        raise CLIError(f"--exact-work must be a number of table entries in [0, 1e15], got {args.exact_work}")
    if args.evid is not None and args.no_evid:
        raise CLIError("give either --evid or --no-evid, not both")


def _evidence_path(args) -> Path | None:
    from semgraph.cli import CLIError

    if args.no_evid:
        return None
    if args.evid is not None:
        path = Path(args.evid)
        if not path.is_file():
            raise CLIError(f"evidence file not found: {path}")
        return path
    default = Path(os.fspath(args.model) + ".evid")
    return default if default.is_file() else None


def handler(args) -> int:
    import warnings

    from semgraph.atomicio import atomic_write_text
    from semgraph.chaingraph.formats import load_model, mar_text, read_uai_evidence_samples
    from semgraph.chaingraph.result import (
        InconsistentEvidenceError,
        NonConvergenceWarning,
        NoSupportError,
        SupportWarning,
    )
    from semgraph.cli import CLIError

    _check_options(args)
    if args.output is None:
        from semgraph.cli import output_next_to

        args.output = str(output_next_to(args.model, "semgraph", ".MAR"))
    model = Path(args.model)
    if not model.is_file():
        raise CLIError(f"model file not found: {model}")
    t0 = time.perf_counter()
    graph = load_model(model)
    evid = _evidence_path(args)
    if evid is not None:
        samples = read_uai_evidence_samples(evid, graph)
        if len(samples) > 1:
            _say(f"warning: {evid} holds {len(samples)} evidence samples; using the first")
        graph.update_evidence(samples[0])
    t_read = time.perf_counter() - t0
    _say(
        f"model {model.name}: {graph.num_variables} variables, {graph.num_factors} factors, "
        f"{len(graph.evidence)} observed" + (f" (evidence {evid})" if evid is not None else "")
    )
    try:
        from semgraph.chaingraph.inference import infer
    except ImportError as exc:
        raise CLIError(f"the inference engine is not available ({exc})") from exc

    t1 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", NonConvergenceWarning)
        warnings.simplefilter("always", SupportWarning)
        try:
            result = infer(
                graph,
                args.method,
                mode=args.mode,
                schedule=args.schedule,
                damping=args.damping,
                tol=args.tol,
                max_iter=args.max_iter,
                time_limit=args.time_limit,
                **({} if args.exact_budget is None else {"exact_budget": int(args.exact_budget)}),
                **({} if args.exact_work is None else {"exact_work": int(args.exact_work)}),
            )
        except InconsistentEvidenceError as exc:
            raise CLIError(f"the evidence has zero probability under the model: {exc}") from exc
        except NoSupportError as exc:
            _say(f"error: {exc}")
            _say("no marginals written (exit 3)")
            return 3
    t_inf = time.perf_counter() - t1
    for w in caught:  # re-emit unrelated warnings; non-convergence is reported below
        if not issubclass(w.category, (NonConvergenceWarning, SupportWarning)):
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)

    try:  # BP materialises the marginals lazily: zero-probability evidence may surface here
        text = mar_text(result.marginals, graph)
    except InconsistentEvidenceError as exc:
        raise CLIError(f"the evidence has zero probability under the model: {exc}") from exc
    if args.output == "-":
        sys.stdout.write(text)
    else:
        atomic_write_text(args.output, text)

    method = result.method or args.method
    chosen = ", chosen by --method auto" if args.method == "auto" else ""
    if method.startswith("bp"):
        _say(
            f"method {method} (schedule {result.details.get('schedule', args.schedule)}, mode {args.mode}, "
            f"damping {result.details.get('damping', args.damping):g}, "
            f"tol {args.tol:g}, max-iter {args.max_iter}"
            + (f", time-limit {args.time_limit:g} s" if args.time_limit is not None else "")
            + f"{chosen})"
        )
    else:
        _say(f"method {method} (mode {args.mode}{chosen})")
    attempts = result.details.get("attempts") or []
    if method.startswith("exact") and result.details.get("fallback_reason"):
        _say(f"exact instead of BP: {result.details['fallback_reason']}")
    if method.startswith("exact") and result.details.get("streamed"):
        _say(f"exact inference streamed: {result.details.get('num_cliques', 0)} cliques rebuilt slab by slab, "
             f"{result.details.get('max_clique_states', 0):,} entries in the largest, never allocated whole")
    if len(attempts) > 1:
        _say("tried: " + "; ".join(_describe_attempt(a) for a in attempts))
    _say(f"time {t_read + t_inf:.3f} s (read {t_read:.3f} s, inference {t_inf:.3f} s)")
    _say(f"iterations {result.iterations}")
    _say(f"final residual {result.residual:.3g}")
    support = result.details.get("support")
    trusted = result.converged
    _say(f"converged {'yes' if result.converged else 'no'}")
    if support is not None:
        _say(f"support {support}")
    if not result.converged:
        _say(
            f"NOT CONVERGED: BP stopped after {result.iterations} iterations with message change "
            f"{result.residual:.3g} >= tol {args.tol:g}; the marginals written are the last iterate"
        )
    if result.converged and method.startswith("bp") and args.mode == "sum" and result.details.get("loopy"):
        why = "exact inference needs more than the exact budgets" if args.method == "auto" else "--method bp"
        _say(f"approximate: loopy BP fixed point on a model with cycles ({why}); its marginals carry no "
             "error bound")
    if support == "unverified":
        _say("warning: the model has zero entries and BP's decoding has zero probability: BP could not "
             "show that the model with its evidence is possible (--method exact decides)")
    if args.output != "-":
        _say(f"wrote {args.output}")
    if not trusted and not args.allow_nonconvergence:
        _say("exit 3: the answer is not trustworthy (pass --allow-nonconvergence to exit 0)")
        return 3
    return 0


def _describe_attempt(a: dict) -> str:
    if a.get("skipped"):
        return f"{a['method']} skipped ({a['reason']})"
    if a.get("error"):
        return f"{a['method']}: no support ({a['seconds']:.2f} s)"
    extra = f", {a['iterations']} iterations" if a["method"].startswith("bp") else ""
    return f"{a['method']}: {'converged' if a['converged'] else 'not converged'}{extra} ({a['seconds']:.2f} s)"
