"""Object goals: approach endpoints per class, occupancy checks, unseen classes and object search."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semgraph.conceptual import ConceptualMap, QueryError
from semgraph.navigation import (
    DEFAULT_APPROACH,
    ApproachRule,
    KnownObject,
    NavigationError,
    approach_pose,
    object_goal,
    object_search,
)
from semgraph.navigation.object_goals import (
    NoEndpointError,
    approach_directions,
    parse_object_target,
    placeholder_object_probability,
)
from semgraph.topology.grid import GridView


def _facing(pose, obj) -> float:
    """Angle between the pose heading and the direction from the pose to the object (radians)."""
    to_obj = math.atan2(obj.position[1] - pose.y, obj.position[0] - pose.x)
    return abs((pose.theta - to_obj + math.pi) % (2 * math.pi) - math.pi)


def _free_grid(size_m=6.0, res=0.05):
    n = round(size_m / res)
    free = np.ones((n, n), bool)
    return free, np.zeros_like(free), res


@pytest.mark.parametrize("theta", [0.0, math.pi / 3, -2.0])
def test_chair_and_sofa_from_the_front(theta):
    for cls in ("chair", "sofa"):
        obj = KnownObject(cls, 0, (1.0, 2.0), orientation=theta)
        pose = approach_pose(obj)
        d = np.array([pose.x - 1.0, pose.y - 2.0])
        assert np.linalg.norm(d) == pytest.approx(0.5)
        # in front: along the object's facing direction
        assert d @ np.array([math.cos(theta), math.sin(theta)]) == pytest.approx(0.5)
        assert _facing(pose, obj) == pytest.approx(0.0, abs=1e-9)
        assert pose.side == "front" and not pose.adjusted


def test_bed_from_the_side_as_in_the_paper():
    theta = 0.4
    bed = KnownObject("bed", 0, (0.0, 0.0), orientation=theta)
    pose = approach_pose(bed)
    d = np.array([pose.x, pose.y])
    u = np.array([math.cos(theta), math.sin(theta)])
    assert abs(d @ u) < 1e-9 and np.linalg.norm(d) == pytest.approx(0.5)
    # Alg. 1: goal heading = object heading rotated by 90 deg, location = loc - 0.5 * goal direction
    goal_dir = theta + math.pi / 2
    assert pose.theta == pytest.approx(goal_dir)
    assert d == pytest.approx(-0.5 * np.array([math.cos(goal_dir), math.sin(goal_dir)]))
    assert _facing(pose, bed) == pytest.approx(0.0, abs=1e-9)


def test_table_is_configurable_and_defaults_documented():
    assert DEFAULT_APPROACH["chair"] == ApproachRule("front", 0.5, DEFAULT_APPROACH["chair"].source)
    assert DEFAULT_APPROACH["bed"].side == "side"
    table = {"chair": ApproachRule("back", 0.8)}
    obj = KnownObject("chair", 0, (0.0, 0.0), orientation=0.0)
    goal = object_goal("chair", [obj], approach=table)
    assert goal.pose.x == pytest.approx(-0.8) and goal.pose.y == pytest.approx(0.0)
    assert goal.pose.side == "back"
    with pytest.raises(ValueError, match="side"):
        ApproachRule("above", 0.5)
    with pytest.raises(ValueError, match="distance"):
        ApproachRule("front", -1.0)


def test_unknown_orientation_approaches_from_the_robot_side():
    obj = KnownObject("chair", 0, (2.0, 2.0))
    pose = approach_pose(obj, toward=(2.0, 5.0))
    assert pose.side == "any"
    assert (pose.x, pose.y) == pytest.approx((2.0, 2.5))
    assert _facing(pose, obj) == pytest.approx(0.0, abs=1e-9)
    dirs = approach_directions(ApproachRule("any", 0.5), None, 0.0)
    assert len(dirs) == 16 and len({round(d, 6) for d in dirs}) == 16


def _wall_grid(x_wall: float) -> GridView:
    """6 m x 6 m free grid with everything at x >= x_wall occupied."""
    free, occ, res = _free_grid()
    occ[:, round(x_wall / res):] = True
    return GridView(free & ~occ, occ, res, (0.0, 0.0))


def _assert_valid(grid: GridView, pose, clearance: float) -> None:
    cell = grid.world_to_cell([[pose.x, pose.y]])[0]
    assert grid.free[cell[0], cell[1]]
    occ_xy = grid.cell_to_world(np.argwhere(grid.occupied))
    assert np.min(np.linalg.norm(occ_xy - [pose.x, pose.y], axis=1)) > clearance


def test_grid_blocked_front_moves_to_nearby_free_space():
    grid = _wall_grid(2.6)  # the ideal front endpoint (2.5, 3.0) is 0.1 m from the wall
    chair = KnownObject("chair", 0, (2.0, 3.0), orientation=0.0)
    pose = approach_pose(chair, grid=grid, clearance=0.2, search_radius=0.5)
    _assert_valid(grid, pose, 0.2)
    assert pose.adjusted and pose.side == "front"
    assert 0.5 - 1e-9 <= pose.distance <= 1.0  # never closer than the safe distance
    assert pose.x > 2.0  # still on the front side
    assert _facing(pose, chair) == pytest.approx(0.0, abs=1e-9)
    assert pose.displacement == pytest.approx(np.hypot(pose.x - 2.5, pose.y - 3.0))


def test_grid_wall_right_in_front_falls_back_to_any_side():
    grid = _wall_grid(2.3)  # no valid cell within 0.5 m of the front endpoint
    chair = KnownObject("chair", 0, (2.0, 3.0), orientation=0.0)
    pose = approach_pose(chair, grid=grid, clearance=0.2, search_radius=0.5)
    _assert_valid(grid, pose, 0.2)
    assert pose.side == "any" and pose.distance == pytest.approx(0.5)
    assert _facing(pose, chair) == pytest.approx(0.0, abs=1e-9)
    # without the grid the ideal front endpoint is used
    assert approach_pose(chair).x == pytest.approx(2.5)


def test_grid_blocked_right_side_uses_left_side():
    free, occ, res = _free_grid()
    occ[: int(2.7 / res), :] = True  # everything below y = 2.7 m occupied
    free &= ~occ
    grid = GridView(free, occ, res, (0.0, 0.0))
    bed = KnownObject("bed", 0, (3.0, 3.0), orientation=0.0)  # right side is -y, left +y
    pose = approach_pose(bed, grid=grid, clearance=0.1)
    assert (pose.x, pose.y) == pytest.approx((3.0, 3.5))
    assert pose.side == "side" and not pose.adjusted


def test_grid_without_free_space_raises():
    free, occ, res = _free_grid(2.0)
    grid = GridView(np.zeros_like(free), ~occ, res, (0.0, 0.0))
    with pytest.raises(NoEndpointError, match="chair#0"):
        approach_pose(KnownObject("chair", 0, (1.0, 1.0), orientation=0.0), grid=grid)


def test_occupancy_grid_object_is_accepted():
    from semgraph.slam.occupancy_grid import OccupancyGrid

    grid = OccupancyGrid(np.full((80, 80), -5.0), 0.05)  # all free
    pose = approach_pose(KnownObject("chair", 0, (2.0, 2.0), orientation=math.pi), grid=grid)
    assert (pose.x, pose.y) == pytest.approx((1.5, 2.0))


def test_parse_targets():
    assert parse_object_target("chair 1") == ("chair", 1)
    assert parse_object_target("chair#12") == ("chair", 12)
    assert parse_object_target("cereal box") == ("cereal box", None)
    assert parse_object_target(("bed", 0)) == ("bed", 0)


def test_instance_selection():
    chairs = [KnownObject("chair", 0, (0.0, 0.0), 0.0), KnownObject("chair", 1, (5.0, 0.0), 0.0)]
    assert object_goal("chair 1", chairs).instance_id == 1
    assert object_goal("chair#0", chairs).pose.x == pytest.approx(0.5)
    first = object_goal("chair", chairs)
    assert first.instance_id == 0 and [c.id for c in first.alternatives] == ["chair#1"]
    with pytest.raises(NavigationError, match="known ids: 0, 1"):
        object_goal("chair 7", chairs)
    with pytest.raises(NavigationError, match="object class"):
        object_goal("sofa", chairs)


def _map_with_kitchen():
    cmap = ConceptualMap("office")
    cmap.add_room("hall", places=["h1", "h2"])
    cmap.add_room("kit", places=["k1"])
    cmap.add_room("off", places=["o1"])
    cmap.set_place_property("k1", "appearance", "kitchen")
    cmap.set_place_property("o1", "appearance", "office")
    cmap.set_place_property("h1", "appearance", "hallway")
    cmap.connect_rooms("hall", "kit")
    cmap.connect_rooms("hall", "off")
    return cmap


def test_nearest_instance_to_start_and_goal_place():
    cmap = _map_with_kitchen()
    pos = {"h1": (0.0, 0.0), "h2": (2.0, 0.0), "k1": (2.0, 3.0), "o1": (-3.0, 0.0)}
    chairs = [KnownObject("chair", 0, (-3.0, 0.5), 0.0, room="off"), KnownObject("chair", 1, (2.0, 3.5), 0.0)]
    g = object_goal("chair", chairs, cmap=cmap, start="k1", positions=pos)
    assert g.instance_id == 1 and "nearest" in g.reason
    assert g.goal_place == "k1" and g.path == ["k1"]
    g0 = object_goal("chair 0", chairs, cmap=cmap, start="k1", positions=pos)
    assert g0.goal_place == "o1" and g0.path[0] == "k1" and g0.path[-1] == "o1"
    assert g0.length_unit == "m" and g0.path_length > 0


def test_unseen_class_goes_to_the_most_likely_room():
    cmap = _map_with_kitchen()
    g = object_goal("cereal box", [], cmap=cmap, start="h1")
    presence = {r: cmap.object_presence(r, "cereal_box") for r in cmap.rooms}
    assert g.kind == "room" and g.room == max(presence, key=presence.get) == "kit"
    assert g.probability == pytest.approx(presence["kit"])
    assert g.goal_place == "k1" and g.path[0] == "h1" and g.path[-1] == "k1"
    # a search that found none in the kitchen lowers its presence; the goal follows the new argmax
    cmap.observe_objects("kit", "cereal_box", 0)
    after = {r: cmap.object_presence(r, "cereal_box") for r in cmap.rooms}
    assert after["kit"] < presence["kit"]
    assert object_goal("cereal box", cmap=cmap).room == max(after, key=after.get)
    with pytest.raises(QueryError, match="cereal_box"):
        object_goal("cereal boks", cmap=cmap)


def test_object_search_ranking(monkeypatch):
    cmap = _map_with_kitchen()
    cmap.set_placeholder("ph1", "hall", doorway=0.9, associated_space=10.0)
    ranked = object_search(cmap, "cereal_box", start="h1")
    assert {s.id for s in ranked} == {"hall", "kit", "off", "ph1"}
    scores = [s.score for s in ranked]
    assert scores == sorted(scores, reverse=True)
    for s in ranked:
        assert s.score == pytest.approx(s.probability / max(s.path_length, 1.0))
    ph = next(s for s in ranked if s.id == "ph1")
    assert 0.0 < ph.probability <= cmap.placeholder_room_probability("ph1") + 1e-12
    # an object present in every category for sure is found behind the placeholder with probability p(r)
    monkeypatch.setattr(cmap.ontology, "object_probability", lambda name: np.ones(len(cmap.categories)))
    assert placeholder_object_probability(cmap, "ph1", "book") == pytest.approx(cmap.placeholder_room_probability("ph1"))
    # ... and never behind a placeholder that leads nowhere
    cmap.set_placeholder("ph0", "hall", doorway=0.0, associated_space=0.0)
    assert placeholder_object_probability(cmap, "ph0", "book") == pytest.approx(cmap.placeholder_room_probability("ph0"))


def test_known_object_from_associated_instance():
    from semgraph.properties.object_association import SpatialAssociator

    assoc = SpatialAssociator()
    assoc.associate("chair", np.array([[1.0, 1.0], [4.0, 1.0]]))
    assoc.associate("chair", np.array([[1.1, 1.0]]))
    known = [KnownObject.from_instance(i, orientation=math.pi / 2) for i in assoc.all_instances()]
    assert [k.label for k in known] == ["chair#0", "chair#1"]
    goal = object_goal("chair 0", known)
    assert goal.pose.y == pytest.approx(known[0].position[1] + 0.5)
    assert goal.pose.x == pytest.approx(known[0].position[0])
    with pytest.raises(ValueError, match="position"):
        KnownObject("chair", 0, (np.nan, 0.0))


def test_object_goal_on_a_bare_place_graph():
    import networkx as nx

    graph = nx.Graph([(0, 1), (1, 2)])
    for n, xy in enumerate([(0.0, 0.0), (2.0, 0.0), (2.0, 2.0)]):
        graph.nodes[n]["pos"] = xy
    sofa = KnownObject("sofa", 0, (2.5, 2.6), orientation=math.pi)  # facing -x: endpoint (2.0, 2.6)
    goal = object_goal("sofa", [sofa], place_graph=graph, start=0)
    assert (goal.pose.x, goal.pose.y) == pytest.approx((2.0, 2.6))
    assert goal.goal_place == 2 and goal.path == [0, 1, 2]
    assert goal.path_length == pytest.approx(4.0) and goal.length_unit == "m"
    graph.remove_edge(1, 2)
    with pytest.raises(NavigationError, match="not connected"):
        object_goal("sofa", [sofa], place_graph=graph, start=0)
