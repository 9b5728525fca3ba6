"""Simulated robot on a small synthetic floor plan (no shared data needed)."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from semgraph.datasets.floorplans import FloorPlan, Portal, Space
from semgraph.messages import (
    AppearanceObservation,
    GroundTruth,
    HumanAssertion,
    LaserScan,
    MessageError,
    ObjectDetections,
    Odometry,
    check_stream_order,
)
from semgraph.ontology import load_ontology
from semgraph.properties.object_detections import Detection, locate_with_depth
from semgraph.simulation import (
    AssertionModel,
    DetectionModel,
    GridPlanner,
    OdometryNoise,
    RobotConfig,
    SimulatedRobot,
    SimulationError,
    World,
    WorldObject,
    floorplan_tour,
    rasterize_floorplan,
    trajectory_from_waypoints,
    world_from_floorplan,
)
from semgraph.simulation.geometry import between, compose, integrate


def _space(sid, kind, label, x0, y0, x1, y1):
    poly = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)
    return Space(sid, kind, label, poly.mean(axis=0), poly, (x0, y0, x1, y1))


def _plan() -> FloorPlan:
    """Corridor 10 x 2 m (plan y in [0, 2]) with an office and a kitchen (5 x 4 m each) above it."""
    spaces = {
        "C": _space("C", "C", "CORRIDOR", 0, 0, 10, 2),
        "O": _space("O", "R", "OFFICE", 0, 2, 5, 6),
        "K": _space("K", "R", "KITCHEN", 5, 2, 10, 6),
    }
    def pt(x, y):
        return np.array([[x, y], [x, y]], dtype=float)

    portals = [Portal("C", "O", pt(2.5, 2.0)), Portal("C", "K", pt(7.5, 2.0))]
    return FloorPlan(Path("synthetic.xml"), "syn", "synthetic", "OFFICE", 0.01, spaces, portals)


@pytest.fixture(scope="module")
def onto():
    return load_ontology("office")


@pytest.fixture(scope="module")
def world(onto):
    return world_from_floorplan(_plan(), onto, seed=3)


def _robot(world, config=None, seed=0, **kw):
    return SimulatedRobot(world, floorplan_tour(world, start="C"), config, seed=seed, **kw)


# ------------------------------------------------------------------------------------------ world
def test_rasterised_world_has_walls_doors_and_rooms(world):
    assert set(world.rooms) == {"C", "O", "K"}
    assert world.rooms["O"].category == "single_office" and world.rooms["K"].category == "kitchen"
    assert world.rooms["C"].category == "hallway"
    # y is flipped: the office occupies y in [-6, -2]
    assert world.room_at([[2.5, -4.0], [7.5, -4.0], [5.0, -1.0], [20.0, 0.0]]) == ["O", "K", "C", None]
    # wall between office and kitchen, walls away from the doors, doors open
    assert not world.is_free([[5.0, -4.0]])[0]
    assert not world.is_free([[1.0, -2.0]])[0]
    assert world.is_free([[2.5, -2.0], [7.5, -2.0]]).all()
    assert len(world.doors) == 2
    # the planner gets from the office to the kitchen through the corridor
    path = GridPlanner(world).plan([2.5, -4.5], [7.5, -4.5])
    assert path[:, 1].max() > -2.2  # went through the corridor
    assert all(GridPlanner(world).segment_free(a, b) for a, b in itertools.pairwise(path))


def test_rasterize_rejects_bad_parameters():
    with pytest.raises(SimulationError, match="resolution"):
        rasterize_floorplan(_plan(), resolution=0)
    with pytest.raises(SimulationError, match="door_width"):
        rasterize_floorplan(_plan(), door_width=0.05)


def test_appearance_and_objects_follow_the_ontology(world, onto):
    values = onto.property_values("appearance")
    for r in world.rooms.values():
        assert r.appearance in values
    for o in world.objects:
        assert world.rooms[o.room_id].contains(o.position[None])[0]
        assert world.clearance_at(o.position[None])[0] >= 0.2
        assert o.object_class in onto.object_names
    # same seed -> same world, other seed -> (almost surely) different placement
    w2 = world_from_floorplan(_plan(), onto, seed=3)
    assert [(o.object_class, tuple(o.position)) for o in w2.objects] == [(o.object_class, tuple(o.position)) for o in world.objects]
    many = [len(world_from_floorplan(_plan(), onto, seed=s).objects) for s in range(8)]
    assert len(set(many)) > 1


def test_object_counts_match_ontology_rates(onto):
    # robot labs expect 2 robots (Poisson lambda = 2): average over many seeds
    from semgraph.simulation.placement import object_rate_table, sample_object_counts

    rng = np.random.default_rng(0)
    rates = object_rate_table(onto)
    n = [sample_object_counts(onto, "robot_lab", rng, None, rates)["robot"] for _ in range(3000)]
    assert abs(np.mean(n) - 2.0) < 0.1
    k = [sample_object_counts(onto, "kitchen", rng, None, rates)["cereal_box"] > 0 for _ in range(3000)]
    assert abs(np.mean(k) - onto.object_probability("cereal_box")[onto.category_index("kitchen")]) < 0.03


def test_world_rejects_bad_input(world, onto):
    with pytest.raises(SimulationError, match="no rooms"):
        World("empty", world.occupancy, {})
    with pytest.raises(SimulationError, match="unknown room"):
        world.with_objects([WorldObject(0, "book", np.zeros(2), "nowhere")])
    with pytest.raises(SimulationError, match="not a category"):
        world_from_floorplan(_plan(), onto, category_map={"OFFICE": "spaceship"})


# ------------------------------------------------------------------------------------------ messages
def test_messages_validate_their_fields():
    with pytest.raises(MessageError, match="LaserScan.angles"):
        LaserScan(0.0, np.ones(5), np.zeros(4), 10.0)
    with pytest.raises(MessageError, match="LaserScan.ranges"):
        LaserScan(0.0, -np.ones(5), np.zeros(5), 10.0)
    with pytest.raises(MessageError, match="Odometry.covariance"):
        Odometry(0.0, 0.1, 0.0, 0.0, -np.eye(3))
    with pytest.raises(MessageError, match="Odometry.t"):
        Odometry(float("nan"))
    with pytest.raises(MessageError, match="probabilities"):
        AppearanceObservation(0.0, np.array([0.5, 0.6]), ("a", "b"))
    with pytest.raises(MessageError, match="classes"):
        AppearanceObservation(0.0, np.array([0.5, 0.5]), ("a",))
    with pytest.raises(MessageError, match="depths"):
        ObjectDetections(0.0, (Detection("book", (1, 1, 5, 5), 0.9, 0),), np.zeros(0))
    with pytest.raises(MessageError, match="value"):
        HumanAssertion(0.0, "category")
    with pytest.raises(MessageError, match="count"):
        HumanAssertion(0.0, "object", object_class="book", count=-1)
    with pytest.raises(MessageError, match="pose"):
        GroundTruth(0.0, pose=np.zeros(2))
    a = HumanAssertion(1.0, "property", value="large", property="size", text="this room is large")
    assert a.structured == ("size", "large")
    s = LaserScan(0.5, np.array([1.0, 10.0, 2.0]), np.array([0.0, 1.0, 2.0]), 10.0, pose_hint=[0, 0, 4.0])
    assert s.no_return.tolist() == [False, True, False] and s.points().shape == (2, 2)
    assert -np.pi <= s.pose_hint[2] < np.pi
    with pytest.raises(ValueError):
        s.ranges[0] = 3.0  # frozen arrays


# ------------------------------------------------------------------------------------------ robot
@pytest.fixture(scope="module")
def stream(world):
    robot = _robot(world, RobotConfig(assertions=AssertionModel(1.0, 0.0, 1.0, 1.0)), seed=1)
    return robot, list(robot.run())


def test_stream_is_ordered_and_well_formed(stream, onto):
    robot, msgs = stream
    check_stream_order(msgs)
    scans = [m for m in msgs if isinstance(m, LaserScan)]
    gts = [m for m in msgs if isinstance(m, GroundTruth)]
    odo = [m for m in msgs if isinstance(m, Odometry)]
    assert len(scans) == len(gts) == robot.steps and len(odo) == robot.steps - 1
    for s in scans:
        assert s.ranges.shape == s.angles.shape == (180,)
        assert np.all((s.ranges >= 0) & (s.ranges <= s.max_range))
        assert np.all((s.angles >= -np.pi) & (s.angles < np.pi))
    app = [m for m in msgs if isinstance(m, AppearanceObservation)]
    assert app and all(m.classes == tuple(onto.property_values("appearance")) for m in app)
    dts = np.diff([m.t for m in gts])
    assert np.allclose(dts, robot.config.step / robot.config.speed, atol=1e-6 + robot.config.step / robot.config.speed)


def test_trajectory_stays_in_free_space_and_ground_truth_rooms_match(stream):
    robot, msgs = stream
    world = robot.world
    gts = [m for m in msgs if isinstance(m, GroundTruth)]
    poses = np.array([m.pose for m in gts])
    assert world.is_free(poses[:, :2]).all()
    steps = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
    assert steps.max() <= robot.config.step + 1e-6
    for m in gts:
        if m.room_id is None:
            assert not any(r.contains(m.pose[None, :2])[0] for r in world.rooms.values())
        else:
            assert world.rooms[m.room_id].contains(m.pose[None, :2])[0]
            assert m.room_category == world.rooms[m.room_id].category
            assert m.room_appearance == world.rooms[m.room_id].appearance
    assert {m.room_id for m in gts} >= {"C", "O", "K"}


def test_odometry_integrates_back_to_the_trajectory(world):
    noiseless = RobotConfig(odometry=OdometryNoise(0, 0, 0, 0, 0))
    robot = _robot(world, noiseless)
    msgs = list(robot.run())
    deltas = np.array([m.delta for m in msgs if isinstance(m, Odometry)])
    est = integrate(robot.true_poses[0], deltas)
    assert np.allclose(est[:, :2], robot.true_poses[:, :2], atol=1e-9)
    hints = np.array([m.pose_hint for m in msgs if isinstance(m, LaserScan)])
    assert np.allclose(hints, est, atol=1e-9)
    # with noise: each increment is within 5 sigma of the truth, the drift stays within a few sigma
    robot = _robot(world, RobotConfig(), seed=4)
    msgs = list(robot.run())
    odo = [m for m in msgs if isinstance(m, Odometry)]
    true = between(robot.true_poses[:-1], robot.true_poses[1:])
    err = np.array([m.delta for m in odo]) - true
    err[:, 2] = (err[:, 2] + np.pi) % (2 * np.pi) - np.pi
    sig = np.sqrt(np.array([np.diag(m.covariance) for m in odo]))
    assert np.all(np.abs(err) <= 5 * sig)
    assert 0.5 < np.std(err / sig) < 1.5  # the stated covariance is the actual one
    est = integrate(robot.true_poses[0], np.array([m.delta for m in odo]))
    hints = np.array([m.pose_hint for m in msgs if isinstance(m, LaserScan)])
    assert np.allclose(hints, est, atol=1e-9)  # pose hints are the robot's dead reckoning
    drift = np.linalg.norm(est[-1, :2] - robot.true_poses[-1, :2])
    trajectory_len = np.linalg.norm(np.diff(robot.true_poses[:, :2], axis=0), axis=1).sum()
    assert 0 < drift < 0.2 * trajectory_len


def test_scans_hit_walls(world):
    cfg = RobotConfig(range_noise=0.0)
    robot = _robot(world, cfg, max_steps=60)
    msgs = list(robot.run())
    scans = [m for m in msgs if isinstance(m, LaserScan)]
    for k, s in enumerate(scans):
        pose = robot.true_poses[k]
        ok = ~s.no_return
        assert ok.mean() > 0.9  # the rooms are closed (10 m range, <= 10.2 m rooms)
        th = pose[2] + s.angles[ok]
        ends = pose[:2] + s.ranges[ok, None] * np.stack([np.cos(th), np.sin(th)], axis=1)
        # the end point lies at an obstacle: within about a pixel of it
        assert np.all(world.clearance_at(ends) <= 2.5 * world.resolution)
        # and the beam's first half is in free space
        mid = pose[:2] + 0.5 * s.ranges[ok, None] * np.stack([np.cos(th), np.sin(th)], axis=1)
        assert world.is_free(mid).all()


def test_objects_are_detected_only_near_them(world, onto):
    objs = [WorldObject(0, "computer", np.array([2.5, -4.5]), "O"), WorldObject(1, "cereal_box", np.array([7.5, -4.5]), "K")]
    w = world.with_objects(objs)
    cfg = RobotConfig(detection=DetectionModel(detection_probability=1.0, false_alarm_rate=0.0))
    robot = _robot(w, cfg)
    msgs = list(robot.run())
    dets = [m for m in msgs if isinstance(m, ObjectDetections)]
    gts = {m.t: m for m in msgs if isinstance(m, GroundTruth)}
    seen = set()
    for m in dets:
        g = gts[m.t]
        assert len(g.detected_object_ids) == len(m)
        for d, depth, oid in zip(m.detections, m.depths, g.detected_object_ids):
            obj = objs[oid]
            assert d.object_class == obj.object_class and d.frame == m.frame
            loc = locate_with_depth(d, float(depth), g.pose, m.intrinsics, m.extrinsics)
            assert np.linalg.norm(loc.position - obj.position) < 0.5
            # seen from its own room or through the door, never through a wall
            assert np.linalg.norm(g.pose[:2] - obj.position) <= cfg.detection.max_range + 1e-9
            assert g.room_id == obj.room_id or abs(g.pose[1] - (-2.0)) < 2.0
            seen.add(oid)
    assert seen == {0, 1}
    # a robot in the office facing the kitchen wall sees nothing of the kitchen
    pose = np.array([3.5, -4.5, 0.0])
    dm = DetectionModel(detection_probability=1.0, false_alarm_rate=0.0)
    ids = dm.observe(pose, objs, robot._cast, np.random.default_rng(0), 0, 0.0, lambda c: 1.0, [])[2]
    assert ids == []
    ids = dm.observe(np.array([6.0, -4.5, 0.0]), objs, robot._cast, np.random.default_rng(0), 0, 0.0, lambda c: 1.0, [])[2]
    assert ids == [1]


def test_panning_camera_detections_locate_correctly(world):
    objs = [WorldObject(0, "computer", np.array([2.5, -4.5]), "O"), WorldObject(1, "cereal_box", np.array([7.5, -4.5]), "K")]
    cfg = RobotConfig(detection=DetectionModel(detection_probability=1.0, false_alarm_rate=0.0, pan_amplitude=0.6,
                                               pan_period=12))
    msgs = list(_robot(world.with_objects(objs), cfg).run())
    gts = {m.t: m for m in msgs if isinstance(m, GroundTruth)}
    dets = [m for m in msgs if isinstance(m, ObjectDetections)]
    assert len({m.extrinsics.rotation.tobytes() for m in dets}) > 3  # the pan changes the extrinsics
    n = 0
    for m in dets:
        g = gts[m.t]
        assert m.camera_pan == pytest.approx(cfg.detection.pan(m.frame))
        for d, depth, oid in zip(m.detections, m.depths, g.detected_object_ids):
            loc = locate_with_depth(d, float(depth), g.pose, m.intrinsics, m.extrinsics)
            assert np.linalg.norm(loc.position - objs[oid].position) < 0.5
            n += 1
    assert n > 10


def test_false_alarms_and_misses(world):
    objs = [WorldObject(0, "book", np.array([2.5, -4.5]), "O")]
    w = world.with_objects(objs)
    cfg = RobotConfig(detection=DetectionModel(detection_probability=0.5, false_alarm_rate=0.5))
    msgs = list(_robot(w, cfg, seed=2).run())
    ids = [i for m in msgs if isinstance(m, GroundTruth) for i in m.detected_object_ids]
    n_false = sum(i is None for i in ids)
    n_frames = sum(isinstance(m, ObjectDetections) for m in msgs)
    assert 0.2 * n_frames < n_false < 0.8 * n_frames
    cfg1 = RobotConfig(detection=DetectionModel(detection_probability=1.0, false_alarm_rate=0.0))
    hits_all = sum(i == 0 for m in _robot(w, cfg1, seed=2).run() if isinstance(m, GroundTruth) for i in m.detected_object_ids)
    hits_half = sum(i == 0 for i in ids)
    assert 0.25 * hits_all < hits_half < 0.75 * hits_all


def test_human_assertions(stream, world, onto):
    msgs = stream[1]
    cats = [m for m in msgs if isinstance(m, HumanAssertion) and m.assertion_kind == "category"]
    assert {m.value for m in cats} == {"hallway", "single_office", "kitchen"}
    gt_at = {m.t: m for m in msgs if isinstance(m, GroundTruth)}
    for m in cats:
        assert m.value == gt_at[m.t].room_category
        assert m.text.startswith("this is a")
    objs = [m for m in msgs if isinstance(m, HumanAssertion) and m.assertion_kind == "object"]
    for m in objs:
        assert m.count == world.object_counts(gt_at[m.t].room_id).get(m.object_class, 0)
    props = [m for m in msgs if isinstance(m, HumanAssertion) and m.assertion_kind == "property"]
    assert props and all(m.value in onto.property_values(m.property) for m in props)
    wrong = RobotConfig(assertions=AssertionModel(category_probability=1.0, error_rate=1.0))
    msgs = list(_robot(world, wrong).run())
    gt_at = {m.t: m for m in msgs if isinstance(m, GroundTruth)}
    cats = [m for m in msgs if isinstance(m, HumanAssertion)]
    assert len(cats) == 3 and all(m.value != gt_at[m.t].room_category for m in cats)


def test_reproducible_with_the_seed(world):
    def digest(robot):
        out = []
        for m in robot.run():
            if isinstance(m, LaserScan):
                out.append(m.ranges.sum())
            elif isinstance(m, Odometry):
                out.append(m.dx + m.dtheta)
            elif isinstance(m, AppearanceObservation):
                out.append(m.probabilities[0])
            elif isinstance(m, ObjectDetections):
                out.append(sum(d.bbox[0] for d in m.detections) + len(m))
        return np.array(out)

    cfg = RobotConfig(detection=DetectionModel(false_alarm_rate=1.0))
    a = _robot(world, cfg, seed=7, max_steps=50)
    assert np.array_equal(digest(a), digest(a))  # run() replays
    assert np.array_equal(digest(a), digest(_robot(world, cfg, seed=7, max_steps=50)))
    assert not np.array_equal(digest(a), digest(_robot(world, cfg, seed=8, max_steps=50)))
    # the ray-casting batch size does not change the stream
    d7 = digest(a)
    a.run = lambda: SimulatedRobot.run(a, chunk=7)
    assert np.array_equal(digest(a), d7)


def test_max_steps_and_bad_input(world):
    robot = _robot(world, max_steps=10)
    assert robot.steps == 10
    assert sum(isinstance(m, GroundTruth) for m in robot.run()) == 10
    with pytest.raises(SimulationError, match="max_steps"):
        _robot(world, max_steps=0)
    with pytest.raises(SimulationError, match="empty trajectory"):
        trajectory_from_waypoints(world, np.zeros((0, 2)))
    with pytest.raises(SimulationError, match="start room"):
        floorplan_tour(world, start="X")
    with pytest.raises(SimulationError, match="from free space"):
        trajectory_from_waypoints(world, [[2.5, -4.0], [50.0, 50.0]])
    with pytest.raises(SimulationError, match="n_beams"):
        RobotConfig(n_beams=1)
    with pytest.raises(SimulationError, match="trajectory must be"):
        SimulatedRobot(world, np.zeros((3, 3)))


def test_single_pose_trajectory(world):
    traj = trajectory_from_waypoints(world, [[2.5, -4.0]])
    msgs = list(SimulatedRobot(world, traj).run())
    assert len(traj) == 1
    assert [type(m).__name__ for m in msgs if not isinstance(m, AppearanceObservation)] == [
        "LaserScan", "ObjectDetections", "GroundTruth"]


def test_geometry_roundtrip():
    rng = np.random.default_rng(0)
    a = np.column_stack([rng.normal(size=(20, 2)), rng.uniform(-np.pi, np.pi, 20)])
    b = np.column_stack([rng.normal(size=(20, 2)), rng.uniform(-np.pi, np.pi, 20)])
    assert np.allclose(compose(a, between(a, b)), b)
