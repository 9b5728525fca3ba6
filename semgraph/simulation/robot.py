"""SIMULATION: a robot driving through a :class:`~semgraph.simulation.world.World` and emitting the
message stream of :mod:`semgraph.messages`.

At every step ``k`` (time ``trajectory.times[k]``) the robot emits, in this order:

1. :class:`Odometry` (``k >= 1``): the true SE(2) increment from step ``k-1`` plus
   :class:`~semgraph.simulation.sensors.OdometryNoise`;
2. :class:`LaserScan`: a 360 degree scan of ``n_beams`` beams ray-cast in the world's occupancy image
   (:class:`~semgraph.slam.scan_simulation.ScanSimulator`), Gaussian range noise;
3. :class:`AppearanceObservation` (every ``appearance_every`` steps, in rooms with an appearance): a
   draw of :class:`~semgraph.properties.appearance_simulation.SimulatedAppearanceSensor` for the
   room's appearance value (classes = the ontology's appearance values; confusion matrix from the
   world's world model when it has one, else uniform errors at ``appearance_rate``);
4. :class:`ObjectDetections` (every ``detections_every`` steps): see
   :class:`~semgraph.simulation.sensors.DetectionModel`;
5. :class:`HumanAssertion` (on the first entry into a categorised room, see
   :class:`~semgraph.simulation.sensors.AssertionModel`);
6. :class:`GroundTruth` (when ``emit_ground_truth``).

``pose_hint`` fields carry the dead-reckoned odometry pose, started at the true initial pose (so the
odometry frame coincides with the map frame at ``t = 0``).  Every sensor draws from its own random
stream spawned from ``seed``: the same seed gives the same stream, and switching one sensor's options
does not change the others' draws.  :meth:`SimulatedRobot.run` can be called repeatedly and replays
the same stream.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from semgraph.datasets import cold
from semgraph.messages import (
    AppearanceObservation,
    GroundTruth,
    HumanAssertion,
    LaserScan,
    Message,
    ObjectDetections,
    Odometry,
)
from semgraph.ontology.learning import shape_of, size_of
from semgraph.properties.appearance_simulation import SimulatedAppearanceSensor
from semgraph.simulation.builders import world_from_cold, world_from_floorplan
from semgraph.simulation.geometry import between, compose
from semgraph.simulation.sensors import AssertionModel, DetectionModel, OdometryNoise
from semgraph.simulation.tours import Trajectory, cold_trajectory, floorplan_tour
from semgraph.simulation.world import SimulationError, World
from semgraph.slam.scan_simulation import ScanSimulator, beam_angles

__all__ = ["RobotConfig", "SimulatedRobot"]


@dataclass(frozen=True)
class RobotConfig:
    """Options of the simulated robot (lengths in metres, angles in radians, times in seconds).

    ``step`` / ``speed``: trajectory sampling (used by the ``from_*`` constructors); ``n_beams``,
    ``max_range``, ``range_noise`` (std, m), ``scan_dropout``: laser; ``appearance_rate``: recognition
    rate of the simulated appearance classifier (diagonal of its confusion matrix); ``appearance_every``
    / ``detections_every``: emit every n-th step (0 disables); ``odometry``, ``detection``,
    ``assertions``: noise models; ``emit_ground_truth``: add :class:`GroundTruth` messages.
    """

    step: float = 0.25
    speed: float = 0.5
    n_beams: int = 180
    max_range: float = 10.0
    range_noise: float = 0.01
    scan_dropout: float = 0.0
    appearance_rate: float = 0.849
    appearance_every: int = 1
    detections_every: int = 1
    odometry: OdometryNoise = field(default_factory=OdometryNoise)
    detection: DetectionModel = field(default_factory=DetectionModel)
    assertions: AssertionModel = field(default_factory=AssertionModel)
    emit_ground_truth: bool = True

    def __post_init__(self) -> None:
        if int(self.n_beams) < 3:
            raise SimulationError(f"RobotConfig.n_beams must be >= 3, got {self.n_beams!r}")
        for name in ("appearance_every", "detections_every"):
            if int(getattr(self, name)) < 0:
                raise SimulationError(f"RobotConfig.{name} must be >= 0 (0 disables), got {getattr(self, name)!r}")
        if not 0 < self.appearance_rate <= 1:
            raise SimulationError(f"RobotConfig.appearance_rate must lie in (0, 1], got {self.appearance_rate!r}")


_STREAMS = ("odometry", "laser", "appearance", "detections", "assertions")


class SimulatedRobot:
    """Drives ``trajectory`` through ``world``; see the module docstring.

    Args:
        world: the :class:`World`.
        trajectory: a :class:`~semgraph.simulation.tours.Trajectory` (poses in the world's map frame).
        config: :class:`RobotConfig`.
        seed: seed of all random streams.
        max_steps: simulate at most this many steps.
    """

    def __init__(self, world: World, trajectory: Trajectory, config: RobotConfig | None = None, *, seed: int | None = 0,
                 max_steps: int | None = None):
        if not isinstance(world, World):
            raise SimulationError(f"world must be a World, got {type(world).__name__}")
        if not isinstance(trajectory, Trajectory):
            raise SimulationError(f"trajectory must be a Trajectory, got {type(trajectory).__name__}")
        if max_steps is not None and int(max_steps) < 1:
            raise SimulationError(f"max_steps must be >= 1, got {max_steps!r}")
        self.world = world
        self.config = config or RobotConfig()
        self.seed = seed
        self.trajectory = trajectory if max_steps is None else trajectory.truncated(int(max_steps))

        self._sim = ScanSimulator(world.occupancy, max_range=self.config.max_range, noise_std=self.config.range_noise,
                                  dropout=self.config.scan_dropout)
        self.angles = beam_angles(self.config.n_beams)
        onto = world.ontology
        self._appearance_classes = (
            tuple(onto.property_values("appearance")) if onto is not None and "appearance" in onto.property_names else ()
        )
        poses = self.trajectory.poses
        self.room_ids = world.room_at(poses[:, :2])

    # ---- constructors ----------------------------------------------------------------------
    @classmethod
    def from_cold(cls, building: str, sequence: str, *, ontology="office", config: RobotConfig | None = None,
                  seed: int | None = 0, max_steps: int | None = None, world: World | None = None) -> SimulatedRobot:
        """Robot following the recorded route of a COLD sequence on its ground-truth floor."""

        known = cold.list_sequences(building)
        if sequence not in known:
            raise SimulationError(f"unknown COLD sequence {sequence!r} of {building}; known: {', '.join(known)}")
        config = config or RobotConfig()
        world = world or world_from_cold(building, sequence, ontology, seed=seed)
        traj = cold_trajectory(world, building, sequence, step=config.step, speed=config.speed)
        return cls(world, traj, config, seed=seed, max_steps=max_steps)

    @classmethod
    def from_floorplan(cls, plan, *, ontology="office", config: RobotConfig | None = None, seed: int | None = 0,
                       max_steps: int | None = None, start: str | None = None, max_rooms: int | None = None,
                       world: World | None = None) -> SimulatedRobot:
        """Robot touring the rooms of an annotated floor plan (a FloorPlan or its XML path)."""

        config = config or RobotConfig()
        world = world or world_from_floorplan(plan, ontology, seed=seed)
        traj = floorplan_tour(world, start=start, step=config.step, speed=config.speed, max_rooms=max_rooms)
        return cls(world, traj, config, seed=seed, max_steps=max_steps)

    # ---- API --------------------------------------------------------------------------------
    @property
    def steps(self) -> int:
        """Number of simulated steps."""
        return len(self.trajectory)

    @property
    def true_poses(self) -> np.ndarray:
        """``(steps, 3)`` ground-truth poses (map frame)."""
        return self.trajectory.poses

    def _rngs(self) -> dict[str, np.random.Generator]:
        seqs = np.random.SeedSequence(self.seed).spawn(len(_STREAMS))
        return {name: np.random.default_rng(s) for name, s in zip(_STREAMS, seqs)}

    def _detector_rate(self, object_class: str) -> float:
        p = self.config.detection.detection_probability
        if p is not None:
            return float(p)
        rates = self.world.detection_rates
        if rates is not None and object_class in rates:
            return float(rates[object_class])
        onto = self.world.ontology
        if onto is not None:
            try:
                return float(onto.detector(object_class).true_positive)
            except KeyError:
                pass
        return 0.8

    def _cast(self, pose: np.ndarray, world_angles: np.ndarray) -> np.ndarray:
        p = np.array([[pose[0], pose[1], 0.0]])
        return self._sim.cast(p, np.asarray(world_angles, dtype=float))[0][0]

    def run(self, chunk: int = 64) -> Iterator[Message]:
        """Yield the message stream (ordered by time, then by the order of the module docstring).

        ``chunk``: number of poses ray-cast together (speed only; the stream does not depend on it
        unless ``scan_dropout > 0``)."""

        if int(chunk) < 1:
            raise SimulationError(f"chunk must be >= 1 poses, got {chunk!r}")
        chunk = int(chunk)

        cfg = self.config
        rng = self._rngs()
        poses = self.trajectory.poses
        times = self.trajectory.times
        world = self.world
        onto = world.ontology
        sensor = None
        if self._appearance_classes and cfg.appearance_every:
            wm = getattr(world, "world_model", None)
            confusion = wm.confusion_for(self._appearance_classes) if wm is not None else None
            sensor = SimulatedAppearanceSensor(classes=self._appearance_classes, rate=cfg.appearance_rate,
                                               confusion=confusion, seed=int(rng["appearance"].integers(2**31)))
        fa_classes = list(onto.object_names) if onto is not None else sorted({o.object_class for o in world.objects})
        intr, extr = cfg.detection.intrinsics, cfg.detection.extrinsics
        dr = poses[0].copy()
        visited: set[str] = set()
        scans = None
        for k in range(self.steps):
            if k % chunk == 0:
                scans = self._sim.scan(poses[k : k + chunk], self.angles, rng=rng["laser"])
            t = float(times[k])
            if k > 0:
                delta = between(poses[k - 1], poses[k])
                noisy, cov = cfg.odometry.sample(delta, rng["odometry"])
                dr = compose(dr, noisy)
                yield Odometry(t, float(noisy[0]), float(noisy[1]), float(noisy[2]), cov)
            yield LaserScan(t, scans.ranges[k % chunk], self.angles, cfg.max_range, self._sim.min_range, pose_hint=dr)
            rid = self.room_ids[k]
            room = world.rooms[rid] if rid is not None else None
            if sensor is not None and k % cfg.appearance_every == 0 and room is not None and room.appearance is not None:
                P, _ = sensor.sample([room.appearance])
                P = P[0] / P[0].sum()
                yield AppearanceObservation(t, P, self._appearance_classes)
            det_ids: tuple = ()
            if cfg.detections_every and k % cfg.detections_every == 0:
                pan = cfg.detection.pan(k)
                dets, depths, ids = cfg.detection.observe(poses[k], world.objects, self._cast, rng["detections"], k, t,
                                                          self._detector_rate, fa_classes, pan=pan)
                det_ids = tuple(ids)
                yield ObjectDetections(t, tuple(dets), depths, intr, cfg.detection.extrinsics_for(pan) if pan else extr,
                                       frame=k, pose_hint=dr, camera_pan=pan)
            if room is not None and rid not in visited:
                visited.add(rid)
                if cfg.assertions.active and room.category is not None and onto is not None:
                    yield from self._assertions(t, room, dr, rng["assertions"])
            if cfg.emit_ground_truth:
                yield GroundTruth(t, poses[k], rid, room.code if room else None, room.category if room else None,
                                  room.appearance if room else None, k, det_ids)

    def _assertions(self, t: float, room, dr: np.ndarray, rng: np.random.Generator) -> Iterator[HumanAssertion]:
        model = self.config.assertions
        onto = self.world.ontology
        pos = dr[:2].copy()
        # fixed number of draws per room, so the stream does not depend on which assertions fire
        u = rng.random(4)
        wrong = int(rng.integers(max(onto.n_categories - 1, 1)))
        obj_pick = int(rng.integers(max(len(onto.object_names), 1)))
        prop_pick = int(rng.integers(2))
        if u[0] < model.category_probability:
            cat = room.category
            if u[1] < model.error_rate and onto.n_categories > 1:
                others = [c for c in onto.category_names if c != cat]
                cat = others[wrong % len(others)]
            label = onto.categories[cat].label or cat.replace("_", " ")
            article = "an" if label[:1].lower() in "aeiou" else "a"
            yield HumanAssertion(t, "category", value=cat, text=f"this is {article} {label}", position=pos)
        if u[2] < model.object_probability and onto.object_names:
            cls = onto.object_names[obj_pick]
            n = self.world.object_counts(room.id).get(cls, 0)
            spec_label = cls.replace("_", " ")
            text = (f"there is no {spec_label} here" if n == 0 else f"there is 1 {spec_label} here" if n == 1
                    else f"there are {n} {spec_label}s here")
            yield HumanAssertion(t, "object", object_class=cls, count=n, text=text, position=pos)
        props = [p for p in ("shape", "size") if p in onto.property_names]
        if u[3] < model.property_probability and props:

            prop = props[prop_pick % len(props)]
            try:
                value = (shape_of if prop == "shape" else size_of)(room.polygon)
            except ValueError:
                return
            if value in onto.property_values(prop):
                yield HumanAssertion(t, "property", value=value, property=prop, text=f"this room is {value}", position=pos)
