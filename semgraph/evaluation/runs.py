"""The one run-and-score loop: a simulated robot through the mapper, scored against the ground truth.

Used by ``semgraph demo``, ``semgraph run`` and ``semgraph eval`` (through
:mod:`semgraph.evaluation.protocol`) and by the benchmarks:

* :func:`run_mapper` drives a :class:`~semgraph.simulation.robot.SimulatedRobot` (COLD route or
  floor-plan tour) through the :class:`~semgraph.mapper.SemanticMapper` and returns a
  :class:`MappingRun` (the mapper, the world, the ground truth per step, the wall time of every
  inference event);
* :func:`room_ground_truth` gives each mapped room the true room most of its places lie in (through
  the pose keys the places are anchored to and the simulator's ground-truth messages, which the
  mapper never reads);
* :func:`score_run` scores the final room categories with :mod:`semgraph.evaluation.metrics`;
* :func:`write_figures` draws Fig. 6 / Fig. 7 of the paper for a run.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from semgraph.config import PACKAGE_DIR
from semgraph.evaluation import metrics
from semgraph.mapper import MapperConfig, SemanticMapper
from semgraph.viz.mapper_figures import write_mapper_figures

#: The office floor plan ``semgraph demo`` tours (MIT licence, see the README next to it).
DEMO_FLOORPLAN = PACKAGE_DIR / "data" / "floorplans" / "Off-2.xml"


@dataclass
class MappingRun:
    """Outcome of one run: the ``mapper`` (its conceptual map is :attr:`cmap`), the simulated ``world``
    (None for a real log), ``truth_by_step`` ``{step: (true room id, true category)}`` from the
    simulator's ground-truth side channel, ``seconds`` (``"mapping"``: wall time of the whole run),
    ``messages`` (count) and ``infer_seconds`` (wall time of every recorded inference event)."""

    mapper: SemanticMapper
    world: object
    truth_by_step: dict[int, tuple[str | None, str | None]]
    seconds: dict[str, float] = field(default_factory=dict)
    messages: int = 0
    infer_seconds: list[float] = field(default_factory=list)

    @property
    def cmap(self):
        return self.mapper.cmap


def world_bounds(world, margin: float = 2.0) -> tuple[float, float, float, float]:
    """``(xmin, ymin, xmax, ymax)`` in metres of every room polygon of ``world``, grown by ``margin``."""
    pts = np.concatenate([np.asarray(r.polygon, dtype=float) for r in world.rooms.values()])
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def grid_bounds_for(robot, margin: float = 2.0) -> tuple[float, float, float, float]:
    """Occupancy-grid bounds in the mapper's frame (which starts at the robot's first true pose): a
    square centred there, large enough for the whole world whatever the start heading (metres)."""
    x0, y0, _ = robot.true_poses[0]
    xmin, ymin, xmax, ymax = world_bounds(robot.world)
    r = max(abs(xmin - x0), abs(xmax - x0), abs(ymin - y0), abs(ymax - y0)) + margin
    return (-r, -r, r, r)


@contextlib.contextmanager
def _timed_inference(cmap, sink: list[float]) -> Iterator[None]:
    """Within the block, the wall time of every :meth:`ConceptualMap.infer` call that records a
    history event is appended to ``sink`` (seconds).  The map's class method is restored after."""
    inner = cmap.infer

    def timed_infer(*args, **kwargs):
        n = len(cmap.history)
        t = time.perf_counter()
        res = inner(*args, **kwargs)
        if len(cmap.history) > n:
            sink.append(time.perf_counter() - t)
        return res

    cmap.infer = timed_infer  # an instance attribute: the mapper's calls go through the timer
    try:
        yield
    finally:
        del cmap.infer


def run_mapper(robot, config: MapperConfig | None = None, *, progress: bool = False, label: str = "mapping",
               on_ground_truth: Callable[[SemanticMapper, object], None] | None = None) -> MappingRun:
    """Run the mapper over the robot's whole message stream.

    ``config``: the mapper's configuration (default :class:`MapperConfig`); without ``grid_bounds`` the
    grid covers the world (:func:`grid_bounds_for`).  ``progress``: a progress bar over the robot's
    steps (one laser scan per step).  ``on_ground_truth(mapper, msg)`` is called after every
    ground-truth message has gone through the mapper (the protocol's placeholder probes)."""
    cfg = config or MapperConfig()
    if cfg.grid_bounds is None:
        cfg = dataclasses.replace(cfg, grid_bounds=grid_bounds_for(robot))
    t0 = time.perf_counter()
    mapper = SemanticMapper(cfg)
    run = MappingRun(mapper, robot.world, {})
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=robot.steps, desc=label, unit="step", leave=False)
    n = 0
    with _timed_inference(mapper.cmap, run.infer_seconds):
        for msg in robot.run():
            mapper.process(msg)
            n += 1
            if msg.kind == "ground_truth":
                run.truth_by_step[msg.step] = (msg.room_id, msg.room_category)
                if on_ground_truth is not None:
                    on_ground_truth(mapper, msg)
            elif bar is not None and msg.kind == "laser_scan":
                bar.update(1)
        mapper.finish()
    if bar is not None:
        bar.close()
    run.messages = n
    run.seconds["mapping"] = time.perf_counter() - t0
    return run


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
    recall, class-averaged rate, expected calibration error and Brier score of the category
    posteriors, and the accuracy after every inference event of the belief history
    (:func:`~semgraph.evaluation.metrics.accuracy_over_time`)."""
    cmap = run.cmap
    classes = list(cmap.categories)
    rows = []
    for room, (true_room, cat) in room_ground_truth(run).items():
        if cat is None or cat not in classes:
            continue
        d = cmap.category(room)
        rows.append({"room": room, "true_room": true_room, "true_category": cat, "map": d.map(),
                     "p_map": float(d.probabilities.max()), "p_true": d[cat],
                     "places": len(cmap.rooms[room].places), "proba": d.probabilities})
    out: dict = {"rooms_mapped": len(cmap.rooms), "rooms_scored": len(rows),
                 "true_rooms": len({r.id for r in run.world.rooms.values() if r.category is not None}),
                 "true_rooms_visited": len({v[0] for v in run.truth_by_step.values() if v[0] is not None}),
                 "accuracy_over_events": []}
    if rows:
        P = np.array([row.pop("proba") for row in rows])
        y_true = [row["true_category"] for row in rows]
        y_pred = metrics.predictions(P, classes)
        out["accuracy"] = metrics.accuracy(y_true, y_pred, classes)
        rates = metrics.per_class_rates(y_true, y_pred, classes)
        out["per_class_recall"] = {c: r for c, r in rates.items() if c in set(y_true)}
        out["class_averaged_rate"] = metrics.class_averaged_rate(y_true, y_pred, classes)
        out["brier"] = metrics.brier_score(P, y_true, classes)
        out["ece"] = metrics.expected_calibration_error(P, y_true, classes)
        if cmap.history:
            truth = {row["room"]: row["true_category"] for row in rows}
            curve = metrics.accuracy_over_time(cmap.history, truth, classes, atol=1e-3)
            out["accuracy_over_events"] = [
                {"event": int(i), "rooms": int(k), "accuracy": float(a)}
                for i, (a, k) in enumerate(zip(curve.accuracy, curve.n_rooms)) if k > 0]
    out["rows"] = rows
    return out


def demo_robot(floorplan: str | Path | None = None, *, seed: int = 0, max_steps: int | None = None, step: float = 0.5):
    """The simulated robot of ``semgraph demo``: a tour of the bundled office floor plan (``step`` in metres)."""
    from semgraph.simulation.robot import RobotConfig, SimulatedRobot

    return SimulatedRobot.from_floorplan(str(floorplan or DEMO_FLOORPLAN), config=RobotConfig(step=step), seed=seed,
                                         max_steps=max_steps)


def write_figures(result: MappingRun, truth: dict[str, str], out: Path) -> list[Path]:
    """Fig. 6 (map with category pies) and Fig. 7 (belief evolution) of a run, as PNGs in ``out``;
    ``truth``: ``{mapped room: true category}`` (may be empty).  See :func:`~semgraph.viz.write_mapper_figures`."""
    return write_mapper_figures(result.mapper, truth, out)
