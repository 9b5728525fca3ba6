"""``semgraph eval``: reproduce the paper-protocol tables (``benchmarks/results/paper_eval.{json,md}``).

Trains (or loads from the cache) the protocol's ontology and laser models on COLD Stockholm floors
4, 5 and 7, then maps every floor-6 sequence (rooms with their category's typical appearance, and again
with appearances sampled from the ontology) and the Saarbrücken test sequences in parallel worker
processes (:func:`semgraph.evaluation.run_batch`; on a Ray cluster with ``--ray ADDRESS``), scores
them (:mod:`semgraph.evaluation_protocol`) and writes JSON, a markdown report and PNG figures to the
output folder.  ``--quick``: one short floor-6 sequence, a small training set, no Saarbrücken (a smoke
test; its numbers are not the committed ones).
"""

from __future__ import annotations

from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "eval",
        help="reproduce the paper-protocol evaluation tables (COLD Stockholm floor 6, Saarbrücken)",
        description="Run the evaluation protocol of Pronobis & Jensfelt (ICRA 2012) on COLD: knowledge and laser "
        "models from Stockholm floors 4/5/7, test on every floor-6 sequence and on Saarbrücken; accuracy, "
        "per-class rates, ECE, Brier, object presence AUROC, placeholder prediction, ablations and speed. "
        "Writes paper_eval.json, paper_eval.md and PNG figures.",
    )
    p.add_argument("--quick", action="store_true",
                   help="one short floor-6 sequence and a small training set (smoke test, < 1 min)")
    p.add_argument("--workers", type=int, default=2, help="local worker processes (default: %(default)s)")
    p.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="run the sequences on a Ray cluster ('auto', 'ray://host:10001', or 'local')")
    p.add_argument("--seed", type=int, default=0, help="simulation seed of every sequence (default: %(default)s)")
    p.add_argument("--max-steps", type=int, default=None, help="truncate every sequence to this many steps")
    p.add_argument("--sequences", nargs="+", default=None, metavar="SEQ",
                   help="Stockholm floor-6 sequences to test (default: all of them)")
    p.add_argument("--saarbrucken-per-map", type=int, default=2,
                   help="Saarbrücken sequences per ground-truth map (0: skip; default: %(default)s)")
    p.add_argument("--no-sampled-appearance", action="store_true",
                   help="skip the floor-6 test set whose rooms show appearances sampled from the ontology")
    p.add_argument("--ontology-source", choices=("learned", "office"), default="learned",
                   help="ontology tables learned on floors 4/5/7 (default) or ontology/office.yaml as shipped")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--history-note", default=None, metavar="TEXT",
                   help="why the figures of the results file being replaced changed (kept in its history section)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("-o", "--out", default="benchmarks/results", help="output folder (default: %(default)s)")
    p.set_defaults(func=run)


def run(args) -> int:
    from semgraph.cli import CLIError
    from semgraph.evaluation_protocol import ProtocolError, run_evaluation

    if args.workers < 1:
        raise CLIError(f"--workers must be >= 1, got {args.workers}")
    if args.max_steps is not None and args.max_steps < 1:
        raise CLIError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.saarbrucken_per_map < 0:
        raise CLIError(f"--saarbrucken-per-map must be >= 0, got {args.saarbrucken_per_map}")
    try:
        report, paths = run_evaluation(Path(args.out), quick=args.quick, workers=args.workers, ray_address=args.ray,
                                       seed=args.seed, max_steps=args.max_steps, sequences=args.sequences,
                                       saarbrucken_per_map=args.saarbrucken_per_map,
                                       sampled_appearance=not args.no_sampled_appearance,
                                       ontology_source=args.ontology_source, figures=not args.no_figures,
                                       progress=not args.quiet, history_note=args.history_note)
    except ProtocolError as exc:
        raise CLIError(str(exc)) from None
    print(paths["md"].read_text())
    failed = report.get("failed_jobs", [])
    print("wrote " + ", ".join(str(p) for p in paths.values() if p is not None))
    if failed:
        print(f"{len(failed)} job(s) failed: " + "; ".join(f"{f['sequence']}: {f['error']}" for f in failed))
        return 1
    return 0
