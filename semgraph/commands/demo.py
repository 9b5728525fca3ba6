"""``semgraph demo``: the whole pipeline on the bundled office floor plan.

A simulated robot tours the floor plan shipped with the package (``semgraph/data/floorplans/Off-2.xml``,
MIT licence, see its README): noisy odometry, 360° laser scans ray-cast in the plan, a simulated
appearance classifier, object detections of objects placed in the rooms and a few human assertions.
Everything goes through :class:`semgraph.mapper.SemanticMapper` (pose graph, occupancy grid, places,
doorways, rooms, properties, conceptual map). The output folder receives:

* ``semantic_map.json``: the semantic map (format: ``docs/semantic_map_format.md``), with history;
* ``scene_graph.json``: the same as a Spark-DSG style scene graph;
* ``semantic_map.png``: the map with a pie chart of each room's category distribution (paper Fig. 6);
* ``belief_evolution.png``: categories, properties and object presence over inference events with the
  ground truth marked (paper Fig. 7);
* ``report.txt`` / ``report.json``: rooms found, accuracy against the ground truth, timings.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

#: Steps of the short tour of ``semgraph demo --quick``.
QUICK_STEPS = 120


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="run the full pipeline on the bundled floor plan and write map, figures and a report",
        description="Simulate a robot touring the bundled office floor plan, run the whole semantic-mapping "
        "pipeline and write the semantic map (JSON), figures (Fig. 6 / Fig. 7 of Pronobis & Jensfelt 2012) "
        "and an accuracy report to the output folder.",
    )
    p.add_argument("-o", "--out", default="semgraph-demo-output", help="output folder (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the simulation")
    p.add_argument("--floorplan", help="another annotated floor-plan XML instead of the bundled one")
    p.add_argument("--max-steps", type=int, default=None, help="stop the tour after this many steps")
    p.add_argument("--quick", action="store_true",
                   help=f"a short tour ({QUICK_STEPS} steps, a few rooms; about a minute) to check an installation")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    import warnings

    from semgraph.conceptual import to_spark_dsg
    from semgraph.evaluation.runs import (
        demo_robot,
        room_ground_truth,
        run_mapper,
        score_run,
        write_figures,
    )

    t_start = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"semgraph demo: writing to {out.resolve()}", flush=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # e.g. portals of the plan that do not touch
        max_steps = args.max_steps if args.max_steps is not None else (QUICK_STEPS if args.quick else None)
        robot = demo_robot(args.floorplan, seed=args.seed, max_steps=max_steps)
    from semgraph.mapper import MapperConfig

    result = run_mapper(robot, MapperConfig(placeholder_every=100, room_geometry=True), progress=not args.quiet)
    cmap = result.cmap
    scores = score_run(result)
    cmap.save(out / "semantic_map.json")
    written = [out / "semantic_map.json"]
    (out / "scene_graph.json").write_text(json.dumps(to_spark_dsg(cmap), indent=1))
    written.append(out / "scene_graph.json")
    truth = {room: cat for room, (_, cat) in room_ground_truth(result).items() if cat is not None}
    figures = []
    if not args.no_figures:
        figures = write_figures(result, truth, out)
    seconds = time.perf_counter() - t_start
    report = {
        "world": str(robot.world.source or robot.world.name),
        "steps": robot.steps,
        "summary": result.mapper.summary(),
        "accuracy": scores.get("accuracy"),
        "class_averaged_rate": scores.get("class_averaged_rate"),
        "ece": scores.get("ece"),
        "brier": scores.get("brier"),
        "rooms": scores["rows"],
        "seconds_total": seconds,
        "seconds_mapping": result.seconds["mapping"],
        "figures": [str(f) for f in figures],
    }
    (out / "report.json").write_text(json.dumps(report, indent=1))
    written += [*figures, out / "report.json", out / "report.txt"]
    lines = [
        "semgraph demo -- simulated robot on the bundled office floor plan",
        f"world: {report['world']}",
        f"steps {robot.steps}, messages {result.messages}, poses {report['summary']['poses']}, "
        f"places {report['summary']['places']}, rooms {report['summary']['rooms']} "
        f"(true rooms visited {scores['true_rooms_visited']}), connections {report['summary']['connections']}, "
        f"placeholders {report['summary']['placeholders']}, inference events {report['summary']['inference_events']}",
        f"room-category accuracy {scores.get('accuracy', float('nan')):.3f} over {scores['rooms_scored']} mapped rooms "
        f"(class-averaged {scores.get('class_averaged_rate', float('nan')):.3f}, ECE {scores.get('ece', float('nan')):.3f}, "
        f"Brier {scores.get('brier', float('nan')):.3f})",
        f"time: {seconds:.1f} s total, {result.seconds['mapping']:.1f} s simulation + mapping",
        "",
        f"{'room':8s} {'places':>6s}  {'true category':18s} {'MAP category':18s} {'P(MAP)':>7s} {'P(true)':>7s}",
    ]
    for row in scores["rows"]:
        mark = "" if row["map"] == row["true_category"] else "  <-- wrong"
        lines.append(f"{row['room']:8s} {row['places']:6d}  {row['true_category']:18s} {row['map']:18s} "
                     f"{row['p_map']:7.3f} {row['p_true']:7.3f}{mark}")
    # exactly the files this run wrote (older files in the folder are not listed)
    lines += ["", f"output folder: {out.resolve()}", "files: " + ", ".join(sorted(Path(p).name for p in written))]
    text = "\n".join(lines)
    (out / "report.txt").write_text(text + "\n")
    print(text)
    return 0
