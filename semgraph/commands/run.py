"""``semgraph run``: the whole pipeline on a chosen data set and floor, with the paper's knowledge.

SIMULATION: a simulated robot follows a recorded COLD route in the real ground-truth map
(``--world cold``) or tours an annotated floor plan (``--world floorplan --floorplan XML``); its
odometry, laser scans, appearance classifier, object detections and optional human assertions go
through :class:`semgraph.mapper.SemanticMapper` with the protocol's ontology and laser shape/size
models (learned on COLD Stockholm floors 4, 5, 7; see :mod:`semgraph.evaluation.protocol`; they are
cached after the first run).  The output folder receives:

* ``semantic_map.json`` -- the semantic map with its history, and ``ontology.yaml`` -- the ontology it
  refers to;
* ``semantic_map.png`` / ``belief_evolution.png`` -- Fig. 6 and Fig. 7 of the paper;
* ``report.txt`` / ``report.json`` -- rooms, accuracy against the ground truth, ablations, object
  presence, placeholder prediction and timings of this run.
"""

from __future__ import annotations

import json
import time
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="run the pipeline on a COLD sequence or a floor plan and write map, figures and a report",
        description="Simulate a robot on a real floor (a recorded COLD route in its ground-truth map, or a tour "
        "of an annotated floor plan), run the semantic-mapping pipeline with the ontology and laser models of the "
        "paper's protocol (COLD Stockholm floors 4/5/7), and write the map JSON, figures and a scored report.",
    )
    p.add_argument("--world", choices=("cold", "floorplan"), default="cold", help="data set (default: %(default)s)")
    p.add_argument("--building", "--test", dest="building", default="Stockholm",
                   help="COLD building to run in: any building folder of the COLD layout under the data root "
                   "(default: %(default)s)")
    p.add_argument("--sequence", default="floor6_cloudy_a1", help="COLD sequence (default: %(default)s)")
    p.add_argument("--floorplan", help="annotated floor-plan XML (with --world floorplan; default: the bundled Off-2)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the simulation")
    p.add_argument("--max-steps", type=int, default=None, help="stop after this many steps")
    p.add_argument("--assertions", type=float, default=0.0, metavar="P",
                   help="probability of a human category assertion on entering a room (default: 0)")
    p.add_argument("--simulated-world", choices=("independent", "matched"), default="independent",
                   help="COLD worlds: room looks, objects and detector rates from the world model (independent, "
                   "default) or drawn from the ontology under test (matched: an upper bound)")
    p.add_argument("--world-model", default="office_world",
                   help="world model of the independent world (shipped name or YAML path; default: %(default)s)")
    p.add_argument("--appearance", choices=("typical", "sampled"), default="typical",
                   help="matched world / floor plans: rooms show their category's most probable appearance (default) "
                   "or one sampled from the ontology")
    p.add_argument("--train", metavar="BUILDING", default="Stockholm",
                   help="COLD building the ontology and laser models are learned on (default: %(default)s)")
    p.add_argument("--train-floors", nargs="+", metavar="MAP", default=None,
                   help="ground-truth maps of --train (default: floors 4 5 7 for Stockholm, all maps otherwise)")
    p.add_argument("--ontology-source", choices=("learned", "office"), default="learned",
                   help="learned tables from COLD floors 4/5/7 on top of 'office', or 'office' as shipped")
    p.add_argument("--train-places", type=int, default=40,
                   help="training places per COLD sequence for the laser models (0: all; default: %(default)s)")
    p.add_argument("--laser-floorplans", choices=("auto", "OFFICE", "SCHOOL", "none"), default="auto", metavar="TYPE",
                   help="train the shape / size models also on scans ray-cast in maps drawn from every floor plan of "
                   "this type under the data root (other buildings than the training one): auto (default: OFFICE "
                   "when the data root has them), OFFICE, SCHOOL, or none (COLD scans only, the rule before 2026-12-25)")
    p.add_argument("--log", metavar="FILE",
                   help="REAL DATA instead of a simulation: a CARMEN log (.log/.clf[.gz]) or a ROS 1 / ROS 2 bag "
                   "(LaserScan + Odometry); the pipeline runs on its laser and odometry (see --scan-topic)")
    p.add_argument("--scan-topic", default=None, help="LaserScan topic of a bag (default: the only one)")
    p.add_argument("--odom-topic", default=None, help="Odometry topic of a bag (default: the only one)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("-o", "--out", default="semgraph-run-output", help="output folder (default: %(default)s)")
    p.set_defaults(func=run)


def _check(args) -> None:
    from semgraph.cli import CLIError

    if args.max_steps is not None and args.max_steps < 1:
        raise CLIError(f"--max-steps must be >= 1, got {args.max_steps}")
    if not 0.0 <= args.assertions <= 1.0:
        raise CLIError(f"--assertions must be a probability in [0, 1], got {args.assertions}")
    if args.world == "floorplan" and args.floorplan and not Path(args.floorplan).is_file():
        raise CLIError(f"--floorplan {args.floorplan}: no such file")
    if args.world == "cold":
        from semgraph.datasets import cold

        try:
            known = cold.list_sequences(args.building)
            cold.list_sequences(args.train)
        except (OSError, ValueError, KeyError) as exc:  # missing data or unknown building
            raise CLIError(f"--building/--train: {exc}") from None
        if args.sequence not in known:
            raise CLIError(f"--sequence {args.sequence!r} is not a COLD {args.building} sequence; known: "
                           f"{', '.join(known)}")


def _floorplan_robot(args, models):
    import warnings

    from semgraph.evaluation.runs import DEMO_FLOORPLAN
    from semgraph.ontology.learning import FLOORPLAN_TO_OFFICE
    from semgraph.simulation import (
        AssertionModel,
        RobotConfig,
        SimulatedRobot,
        world_from_floorplan,
    )

    plan = args.floorplan or DEMO_FLOORPLAN
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # portals that do not touch
        world = world_from_floorplan(str(plan), models.ontology, category_map=FLOORPLAN_TO_OFFICE, seed=args.seed)
    if args.appearance == "typical":
        from semgraph.evaluation.protocol import typical_appearances

        world = typical_appearances(world, models.ontology)
    config = RobotConfig(step=0.4, n_beams=int(models.info["n_beams"]), max_range=float(models.info["max_range_m"]),
                         assertions=AssertionModel(category_probability=args.assertions))
    return SimulatedRobot.from_floorplan(str(plan), config=config, seed=args.seed, max_steps=args.max_steps, world=world)


def _run_log(args) -> int:
    """``--log FILE``: the pipeline on a real log (no simulation, nothing scored against ground truth
    except the trajectory when the log carries corrected poses)."""
    from semgraph.cli import CLIError
    from semgraph.log_run import run_log, write_log_outputs
    from semgraph.robot_logs import LogFormatError, read_log

    t_start = time.perf_counter()
    try:
        log = read_log(args.log, scan_topic=args.scan_topic, odom_topic=args.odom_topic)
    except (LogFormatError, OSError, ValueError) as exc:
        raise CLIError(f"--log {args.log}: {exc}") from None
    result = run_log(log, progress=not args.quiet)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    text = write_log_outputs(result, out, figures=not args.no_figures, seconds=time.perf_counter() - t_start)
    print(text)
    return 0


def run(args) -> int:
    if getattr(args, "log", None):
        return _run_log(args)
    from semgraph.evaluation import protocol as ep
    from semgraph.ontology import save_ontology

    _check(args)
    t_start = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from semgraph.datasets import cold
    from semgraph.simulation import SimulationError

    train = cold._building(args.train)
    floors = tuple(args.train_floors) if args.train_floors else tuple(ep.default_train_floors(train))
    try:
        models = ep.load_or_train_models(building=train, floors=floors, ontology_source=args.ontology_source,
                                         max_places_per_sequence=args.train_places or None, world="independent",
                                         world_model=args.world_model, progress=not args.quiet,
                                         **({"laser_floorplans": args.laser_floorplans}
                                            if args.laser_floorplans != "auto" else {}))
        if args.world == "cold":
            srun = ep.run_sequence(args.building, args.sequence, models, seed=args.seed, max_steps=args.max_steps,
                                   assertion_probability=args.assertions, world_appearance=args.appearance,
                                   world=args.simulated_world, world_model=args.world_model, progress=not args.quiet)
            source = f"COLD {args.building} {args.sequence} ({args.simulated_world} world)"
    except (ep.ProtocolError, SimulationError, ValueError) as exc:
        from semgraph.cli import CLIError

        raise CLIError(str(exc)) from None
    if args.world != "cold":
        robot = _floorplan_robot(args, models)
        srun = ep.run_robot(robot, models, progress=not args.quiet, label=("floorplan", Path(robot.world.source).stem))
        source = f"floor plan {robot.world.source}"
    scores = ep.score_sequence(srun)
    cmap = srun.run.cmap
    onto_path = save_ontology(models.ontology, out / "ontology.yaml")
    cmap.ontology_ref = onto_path.name  # the map file names the ontology next to it
    cmap.save(out / "semantic_map.json")
    figures = [] if args.no_figures else ep.write_run_figures(srun, out)
    agg = ep.aggregate([scores], prior=models.ontology.category_prior()) if scores["rooms"] else None
    seconds = time.perf_counter() - t_start
    report = {"source": source, "seed": args.seed, "models": models.info,
              "inputs": ep.input_provenance(args.world_model) if args.world == "cold" else
              {"world": "floor plan rooms and outlines REAL (annotated plan); looks and objects SIMULATED from the "
                        "ontology (matched world)"}, "summary": scores["map_summary"],
              "sequence": scores, "aggregate": agg, "seconds_total": seconds, "figures": [str(f) for f in figures]}
    (out / "report.json").write_text(json.dumps(report, indent=1, default=float))
    lines = [f"semgraph run -- {source} (seed {args.seed}; SIMULATION: real map and route, simulated sensors; "
             f"models learned on COLD {train} {', '.join(floors)})",
             f"summary: {json.dumps(scores['map_summary'])}"]
    if agg is not None:
        full = agg["variants"]["full"]
        lines.append(f"room-category accuracy {full['accuracy']:.3f} over {agg['rooms_scored']} mapped rooms "
                     f"(class-averaged {full['class_averaged_rate']:.3f}, ECE {full['ece']:.3f}, Brier {full['brier']:.3f}); "
                     f"true rooms correct {agg['per_sequence'][0]['true_rooms_correct']} / {agg['per_sequence'][0]['true_rooms']}")
        lines.append("ablations: " + ", ".join(f"{v} {s['accuracy']:.3f}" for v, s in agg["variants"].items()))
        o = agg["object_presence"]
        if o.get("n"):
            lines.append(f"object presence (held out): AUROC {o['auroc_map']} vs prior {o['auroc_prior']}")
        ph = agg["placeholders"]
        if ph.get("with_placeholder"):
            lines.append(f"placeholders: {ph['with_placeholder']} probes, top-1 {ph['accuracy_map']:.3f} vs prior "
                         f"{ph['accuracy_prior']:.3f}")
        sp = scores["speed"]
        lines.append(f"speed: {sp['inference_events']} inference events, mean {sp['inference_ms_mean']:.2f} ms; "
                     f"run {sp['run_s']:.1f} s; peak RSS {sp['peak_rss_mb']:.0f} MB; total {seconds:.1f} s")
    else:
        lines.append("no mapped room has a ground-truth category: nothing scored")
    lines += ["", f"{'room':8s} {'places':>6s}  {'true category':18s} {'MAP category':18s} {'P(true)':>7s}"]
    cats = scores["classes"]
    for row in scores["rooms"]:
        p = row["proba"]["full"]
        best = cats[max(range(len(p)), key=p.__getitem__)]
        mark = "" if best == row["true_category"] else "  <-- wrong"
        lines.append(f"{row['room']:8s} {row['places']:6d}  {row['true_category']:18s} {best:18s} "
                     f"{p[cats.index(row['true_category'])]:7.3f}{mark}")
    lines += ["", "files: " + ", ".join(sorted(p.name for p in out.iterdir()))]
    text = "\n".join(lines)
    (out / "report.txt").write_text(text + "\n")
    print(text)
    return 0
