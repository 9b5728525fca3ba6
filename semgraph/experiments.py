"""Running the pipeline on a simulated robot and scoring it against the ground truth.

:func:`map_world` drives a :class:`~semgraph.simulation.robot.SimulatedRobot` through the
:class:`~semgraph.mapper.SemanticMapper` and returns a :class:`MappingRun`; :func:`room_ground_truth`
gives each mapped room the category of the true room most of its places lie in (through the pose
keys the places are anchored to and the :class:`GroundTruth` side channel, which the mapper never
reads); :func:`score_run` computes room-category accuracy, per-class rates, calibration and the
accuracy after every inference event.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from semgraph.mapper import MapperConfig, SemanticMapper

DEMO_FLOORPLAN = Path(__file__).resolve().parent / "data" / "floorplans" / "Off-2.xml"


@dataclass
class MappingRun:
    """Outcome of one simulated run."""

    mapper: SemanticMapper
    world: object
    truth_by_step: dict[int, tuple[str | None, str | None]]  # step -> (true room id, true category)
    seconds: dict[str, float] = field(default_factory=dict)
    messages: int = 0

    @property
    def cmap(self):
        return self.mapper.cmap


def world_bounds(world, margin: float = 2.0) -> tuple[float, float, float, float]:
    pts = np.concatenate([np.asarray(r.polygon, dtype=float) for r in world.rooms.values()])
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def map_world(robot, config: MapperConfig | None = None, *, progress: bool = False) -> MappingRun:
    """Run the mapper over the robot's whole message stream."""
    cfg = config or MapperConfig()
    if cfg.grid_bounds is None:
        # the mapper's frame starts at the robot's first pose: shift the world's bounds into it
        x0, y0, th0 = robot.true_poses[0]
        xmin, ymin, xmax, ymax = world_bounds(robot.world)
        r = max(abs(xmin - x0), abs(xmax - x0), abs(ymin - y0), abs(ymax - y0)) + 2.0
        cfg.grid_bounds = (-r, -r, r, r)
    t0 = time.perf_counter()
    mapper = SemanticMapper(cfg)
    truth: dict[int, tuple[str | None, str | None]] = {}
    n = 0
    bar = None
    if progress:
        from tqdm import tqdm

        # exact total: the robot emits one laser scan per step (the message count varies with detections)
        bar = tqdm(total=robot.steps, desc="mapping", unit="step")
    for msg in robot.run():
        if msg.kind == "ground_truth":
            truth[msg.step] = (msg.room_id, msg.room_category)
        elif bar is not None and msg.kind == "laser_scan":
            bar.update(1)
        mapper.process(msg)
        n += 1
    if bar is not None:
        bar.close()
    mapper.finish()
    return MappingRun(mapper, robot.world, truth, {"mapping": time.perf_counter() - t0}, n)


def room_ground_truth(run: MappingRun) -> dict[str, tuple[str | None, str | None]]:
    """Mapped room -> (true room id, true category) by majority over its places' pose keys."""
    m = run.mapper
    out = {}
    key_of = {m.place_name(p.id): p.pose_key for p in m.tracker.tmap.places()}
    for room, r in m.cmap.rooms.items():
        votes = Counter(run.truth_by_step.get(key_of.get(p, -1), (None, None)) for p in r.places)
        votes.pop((None, None), None)
        out[room] = votes.most_common(1)[0][0] if votes else (None, None)
    return out


def score_run(run: MappingRun) -> dict:
    """Accuracy of the final MAP labels over mapped rooms with a known true category, per-class
    recall, expected calibration error and Brier score of the category posteriors, and the accuracy
    after every inference event of the belief history."""
    cmap = run.cmap
    gt = room_ground_truth(run)
    rows = []
    probs, labels = [], []
    for room, (true_room, cat) in gt.items():
        if cat is None or cat not in cmap.categories:
            continue
        d = cmap.category(room)
        rows.append({"room": room, "true_room": true_room, "true_category": cat, "map": d.map(),
                     "p_map": float(d.probabilities.max()), "p_true": d[cat],
                     "places": len(cmap.rooms[room].places)})
        probs.append(d.probabilities)
        labels.append(cmap.categories.index(cat))
    out: dict = {"rooms_mapped": len(cmap.rooms), "rooms_scored": len(rows),
                 "true_rooms": len({r.id for r in run.world.rooms.values() if r.category is not None}),
                 "true_rooms_visited": len({v[0] for v in run.truth_by_step.values() if v[0] is not None}),
                 "rows": rows}
    if rows:
        from semgraph.evaluation import metrics

        classes = cmap.categories
        P = np.array(probs)
        y_true = [classes[i] for i in labels]
        y_pred = metrics.predictions(P, classes)
        out["accuracy"] = metrics.accuracy(y_true, y_pred, classes)
        rates = metrics.per_class_rates(y_true, y_pred, classes)
        out["per_class_recall"] = {c: r for c, r in rates.items() if c in set(y_true)}
        out["class_averaged_rate"] = metrics.class_averaged_rate(y_true, y_pred, classes)
        out["brier"] = metrics.brier_score(P, y_true, classes)
        out["ece"] = metrics.expected_calibration_error(P, y_true, classes)
    # accuracy over inference events (rooms that exist at that event and are scored at the end)
    truth = {r["room"]: r["true_category"] for r in rows}
    curve = []
    for ev in cmap.history:
        scored = [(room, b) for room, b in ev.rooms.items() if room in truth]
        if scored:
            acc = np.mean([max(b["category"], key=b["category"].get) == truth[room] for room, b in scored])
            curve.append({"event": ev.index, "rooms": len(scored), "accuracy": float(acc)})
    out["accuracy_over_events"] = curve
    return out


def demo_robot(floorplan: str | Path | None = None, *, seed: int = 0, max_steps: int | None = None, step: float = 0.5):
    """The simulated robot of ``semgraph demo``: a tour of the bundled office floor plan."""
    from semgraph.simulation.robot import RobotConfig, SimulatedRobot

    config = RobotConfig(step=step)
    return SimulatedRobot.from_floorplan(str(floorplan or DEMO_FLOORPLAN), config=config, seed=seed,
                                         max_steps=max_steps)


def write_figures(result: MappingRun, truth: dict, out: Path) -> list[Path]:
    """Fig. 6 (map with category pies) and Fig. 7 (belief evolution) of a mapping run."""
    from semgraph.visualization import plot_belief_evolution, plot_semantic_map

    mapper = result.mapper
    cmap = result.cmap
    places_xy = mapper.place_positions()
    place_room = {p: pl.room for p, pl in cmap.places.items() if pl.room is not None and p in places_xy}
    room_xy = mapper.room_positions()
    rooms = [r for r in cmap.rooms if r in room_xy]
    map_png, evolution_png = out / "semantic_map.png", out / "belief_evolution.png"
    plot_semantic_map(cmap, {r: room_xy[r] for r in rooms}, places_xy=places_xy, place_room=place_room,
                      background=mapper.grid, ground_truth={r: c for r, c in truth.items() if r in rooms},
                      path=map_png)
    by_size = sorted(rooms, key=lambda r: -len(cmap.rooms[r].places))[:6]
    plot_belief_evolution(cmap.history, ground_truth={r: truth[r] for r in by_size if r in truth},
                          rooms=by_size, path=evolution_png)
    return [map_png, evolution_png]
