"""``semgraph eval``: reproduce the paper-protocol tables (``benchmarks/results/paper_eval.{json,md}``).

Trains (or loads from the cache) the protocol's ontology and laser models on COLD Stockholm floors
4, 5 and 7, then maps every floor-6 sequence and the Saarbrücken test sequences in the *independent*
world (room looks, objects and detector rates from a world-model file, ``--world-model``; the headline)
and the floor-6 sequences again in the *matched* world (drawn from the ontology under test: an upper
bound) in parallel worker
processes (:func:`semgraph.evaluation.run_batch`; on a Ray cluster with ``--ray ADDRESS``), scores
them (:mod:`semgraph.evaluation.protocol`) and writes JSON, a markdown report and PNG figures to the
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
    p.add_argument("--no-matched-world", action="store_true",
                   help="skip the floor-6 upper-bound test set in the matched world (drawn from the ontology under test)")
    p.add_argument("--world-model", default="office_world",
                   help="world model (shipped name or YAML path) of the independent world (default: %(default)s)")
    p.add_argument("--ontology-source", choices=("learned", "office"), default="learned",
                   help="ontology tables learned on floors 4/5/7 (default) or semgraph/data/ontology/office.yaml as shipped")
    p.add_argument("--train", metavar="BUILDING", default="Stockholm",
                   help="COLD building to learn the ontology and laser models on (any building folder of the COLD "
                   "layout under the data root; default: %(default)s)")
    p.add_argument("--train-floors", nargs="+", metavar="MAP", default=None,
                   help="ground-truth maps of --train to learn on (default: floors 4 5 7 for Stockholm, all maps otherwise)")
    p.add_argument("--test", nargs="+", metavar="BUILDING", default=None,
                   help="test building(s) instead of the paper's suite (every sequence not on a training map, "
                   "--per-map per map); writes eval_<train>_to_<test>.{json,md}")
    p.add_argument("--per-map", type=int, default=2,
                   help="with --test: sequences per ground-truth map (0: all; default: %(default)s)")
    p.add_argument("--size-classes", choices=("selected", "selected-3", "paper", "learned"), default="selected",
                   help="size classes of the laser size model and the ontology: three or four classes with boundaries "
                   "chosen by leave-one-floor-out on the training floors (default), the same among three-class "
                   "candidates only (selected-3), the paper's 3 m / 5 m rule, or natural breaks of the training "
                   "rooms' areas")
    p.add_argument("--shape-classes", choices=("selected", "selected-equivalent", "paper"), default="selected",
                   help="shape classes: side-ratio boundaries chosen by leave-one-floor-out on the training floors "
                   "(default), the same choice also among boundaries on the equivalent rectangle's ratio (the "
                   "rectangle with the outline's area and perimeter: L- / U-shaped corridors stay elongated), or "
                   "the paper's 0.4 / 0.8 rule")
    p.add_argument("--count-model", choices=("selected", "poisson", "histogram"), default="selected",
                   help="object-count model of the learned ontology: Poisson rates or per-category count "
                   "histograms, chosen with its prior weight by leave-one-floor-out on the training rooms "
                   "(default), or forced (with the prior weight still chosen)")
    p.add_argument("--laser-stretch", type=float, default=1.0, metavar="FACTOR",
                   help="train the shape / size models also on copies of the training scans in the map stretched "
                   "along each room's axes by factors in [1/FACTOR, FACTOR] (labels from the stretched outline); "
                   "1 (default): real scans only")
    p.add_argument("--laser-floorplans", choices=("auto", "OFFICE", "SCHOOL", "none"), default="auto", metavar="TYPE",
                   help="train the shape / size models also on scans ray-cast in maps drawn from every floor plan of "
                   "this type under the data root (other buildings than the training one): auto (default: OFFICE "
                   "when the data root has them), OFFICE, SCHOOL, or none (COLD scans only, the rule before 2026-12-25)")
    p.add_argument("--unscored-rooms", choices=("pass-through", "drop"), default="pass-through",
                   help="how the connectivity learned on the training maps counts rooms without a category "
                   "(printer areas, elevators): passed through, so the rooms around one are adjacent (default), "
                   "or their edges dropped (the rule before 2026-12-25)")
    p.add_argument("--connectivity-alpha", choices=("other-buildings", "training-floors"), default="other-buildings",
                   help="how the connectivity pseudo-count is chosen: by the neighbours' categories in other "
                   "buildings (the OFFICE floor plans of the data root; default) or by leave-one-floor-out on the "
                   "training floors (the rule before 2026-12-25)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--history-note", default=None, metavar="TEXT",
                   help="why the figures of the results file being replaced changed (kept in its history section)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("-o", "--out", default=None,
                   help="output folder (default: a new folder semgraph-eval-YYYYmmdd-HHMMSS in the current directory)")
    p.set_defaults(func=run)


def run(args) -> int:
    from semgraph.cli import CLIError
    from semgraph.evaluation.protocol import ProtocolError, run_evaluation

    if args.workers < 1:
        raise CLIError(f"--workers must be >= 1, got {args.workers}")
    if args.max_steps is not None and args.max_steps < 1:
        raise CLIError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.saarbrucken_per_map < 0:
        raise CLIError(f"--saarbrucken-per-map must be >= 0, got {args.saarbrucken_per_map}")
    if not (args.laser_stretch >= 1.0 and args.laser_stretch < float("inf")):
        raise CLIError(f"--laser-stretch must be a number >= 1 (1: off), got {args.laser_stretch}")
    if args.per_map < 0:
        raise CLIError(f"--per-map must be >= 0, got {args.per_map}")
    from semgraph.cli import fresh_folder

    out = Path(args.out) if args.out else fresh_folder("semgraph-eval")
    print(f"output folder: {out.resolve()}")
    try:
        report, paths = run_evaluation(out, quick=args.quick, workers=args.workers, ray_address=args.ray,
                                       seed=args.seed, max_steps=args.max_steps, sequences=args.sequences,
                                       saarbrucken_per_map=args.saarbrucken_per_map,
                                       matched_world=not args.no_matched_world, world_model=args.world_model,
                                       ontology_source=args.ontology_source, figures=not args.no_figures,
                                       progress=not args.quiet, train_building=args.train,
                                       train_floors=args.train_floors, test_buildings=args.test,
                                       per_map=args.per_map or None, size_classes=args.size_classes, shape_classes=args.shape_classes,
                                       count_model=args.count_model, laser_stretch=args.laser_stretch,
                                       laser_floorplans=args.laser_floorplans,
                                       unscored_rooms=args.unscored_rooms,
                                       connectivity_alpha_by=args.connectivity_alpha, history_note=args.history_note)
    except ProtocolError as exc:
        raise CLIError(str(exc)) from None
    print(paths["md"].read_text())
    failed = report.get("failed_jobs", [])
    print("wrote " + ", ".join(str(p) for p in paths.values() if p is not None))
    if failed:
        print(f"{len(failed)} job(s) failed: " + "; ".join(f"{f['sequence']}: {f['error']}" for f in failed))
        return 1
    return 0
