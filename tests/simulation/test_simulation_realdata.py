"""Simulated robot on the real COLD Stockholm floor 6 and on a real annotated office floor plan."""

from __future__ import annotations

import time

import numpy as np
import pytest

from semgraph.messages import GroundTruth, LaserScan, ObjectDetections, Odometry, check_stream_order
from semgraph.properties.object_detections import locate_with_depth
from semgraph.simulation import GridPlanner, RobotConfig, SimulatedRobot, SimulationError, world_from_cold

pytestmark = pytest.mark.realdata

SEQ = "floor6_cloudy_a1"


@pytest.fixture(scope="module")
def cold_run(data_path):
    data_path("cold", "cold-topomaps", "Stockholm", SEQ)
    data_path("cold", "cold-groundtruth", "Stockholm", "groundtruth", "floor6")
    t0 = time.perf_counter()
    robot = SimulatedRobot.from_cold("Stockholm", SEQ, seed=0, max_steps=100)
    msgs = list(robot.run())
    return robot, msgs, time.perf_counter() - t0


def test_cold_floor6_stream(cold_run):
    from semgraph.datasets import cold

    robot, msgs, seconds = cold_run
    assert robot.steps == 100
    check_stream_order(msgs)
    gts = [m for m in msgs if isinstance(m, GroundTruth)]
    poses = np.array([m.pose for m in gts])
    world = robot.world
    # the route stays in the free space of the real map
    assert world.is_free(poses[:, :2]).all()
    gt = cold.load_groundtruth("Stockholm", 6, load_image=False)
    # ground-truth rooms agree with the labels.json polygons (independent implementation)
    assert [m.room_id for m in gts] == gt.room_at(poses[:, :2])
    assert sum(m.room_id is not None for m in gts) >= 95
    for m in gts:
        if m.room_id is not None:
            assert m.room_code == cold.ColdTopoMap.room_category(m.room_id)
    # the route starts at the first recorded place node
    topo = cold.load_topomap("Stockholm", SEQ)
    first = min(topo.node_ids(False), key=lambda i: (topo.nodes[i].timestamp, i))
    assert np.allclose(poses[0, :2], topo.nodes[first].xy)
    # odometry: consistent with the trajectory within its stated noise
    from semgraph.simulation.geometry import between, wrap_angle

    odo = [m for m in msgs if isinstance(m, Odometry)]
    assert len(odo) == 99
    err = np.array([m.delta for m in odo]) - between(poses[:-1], poses[1:])
    err[:, 2] = wrap_angle(err[:, 2])
    sig = np.sqrt(np.array([np.diag(m.covariance) for m in odo]))
    assert np.all(np.abs(err) <= 5 * sig)


def test_cold_floor6_scans_hit_walls(cold_run):
    robot, msgs, _ = cold_run
    world = robot.world
    scans = [m for m in msgs if isinstance(m, LaserScan)]
    frac_close = []
    for k, s in enumerate(scans[::5]):
        pose = robot.true_poses[5 * k]
        ok = ~s.no_return
        th = pose[2] + s.angles[ok]
        ends = pose[:2] + s.ranges[ok, None] * np.stack([np.cos(th), np.sin(th)], axis=1)
        frac_close.append(np.mean(world.clearance_at(ends) <= 0.1))
        assert s.ranges.shape == (180,)
    assert np.mean(frac_close) > 0.95


def test_cold_floor6_detections_have_line_of_sight(cold_run):
    robot, msgs, _ = cold_run
    world = robot.world
    planner = GridPlanner(world)
    objs = {o.id: o for o in world.objects}
    gts = {m.t: m for m in msgs if isinstance(m, GroundTruth)}
    n_true = 0
    for m in msgs:
        if not isinstance(m, ObjectDetections):
            continue
        g = gts[m.t]
        for d, depth, oid in zip(m.detections, m.depths, g.detected_object_ids):
            if oid is None:
                continue
            n_true += 1
            o = objs[oid]
            assert d.object_class == o.object_class
            assert np.linalg.norm(g.pose[:2] - o.position) <= robot.config.detection.max_range
            assert planner.segment_free(g.pose[:2], o.position)  # never through a wall
            loc = locate_with_depth(d, float(depth), g.pose, m.intrinsics, m.extrinsics)
            assert np.linalg.norm(loc.position - o.position) < 0.5
    assert n_true > 0


def test_cold_bad_sequence_raises(shared_data):
    with pytest.raises(SimulationError, match="unknown COLD sequence 'floor9_x'"):
        SimulatedRobot.from_cold("Stockholm", "floor9_x")
    with pytest.raises(ValueError, match="unknown COLD building"):
        world_from_cold("Atlantis", 6)


def test_floorplan_tour_visits_rooms(data_path):
    from semgraph.datasets.floorplans import load_floorplan

    plan = load_floorplan(data_path("floorplans", "OFFICE", "Milano-1.xml"))
    robot = SimulatedRobot.from_floorplan(plan, seed=1, config=RobotConfig(n_beams=90))
    msgs = list(robot.run())
    world = robot.world
    assert len(world.doors) == len(plan.portals)
    gts = [m for m in msgs if isinstance(m, GroundTruth)]
    poses = np.array([m.pose for m in gts])
    assert world.is_free(poses[:, :2]).all()
    visited = {m.room_id for m in gts} - {None}
    assert visited == set(world.rooms)  # one connected component: every room is toured
    assert any(len(m) for m in msgs if isinstance(m, ObjectDetections))
