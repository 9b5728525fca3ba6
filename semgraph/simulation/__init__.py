"""SIMULATION: a simulated robot on real floors (COLD ground-truth maps, annotated floor plans).

Modules (one concept each; imported on first use so ``import semgraph`` stays fast):

The robot emits the pipeline's input messages, :mod:`semgraph.messages` (the contract that the real-log
readers of :mod:`semgraph.robot_logs` produce too), plus the evaluation side channel ``GroundTruth``.

* :mod:`~semgraph.simulation.world` -- :class:`World` (occupancy image, rooms with categories and
  appearances, objects) from COLD (:func:`world_from_cold`) or a floor plan (:func:`world_from_floorplan`);
* :mod:`~semgraph.simulation.rasterize` -- floor plan -> occupancy image with walls and doors;
* :mod:`~semgraph.simulation.placement` -- seeded object placement from the ontology's rates;
* :mod:`~semgraph.simulation.planning` -- collision-free paths (:class:`GridPlanner`);
* :mod:`~semgraph.simulation.tours` -- :class:`Trajectory`, the COLD route, floor-plan tours;
* :mod:`~semgraph.simulation.sensors` -- odometry / detector / human-assertion models;
* :mod:`~semgraph.simulation.robot` -- :class:`SimulatedRobot` and :class:`RobotConfig`.

Example::

    from semgraph.simulation import SimulatedRobot
    robot = SimulatedRobot.from_cold("Stockholm", "floor6_cloudy_a1", seed=0)
    for msg in robot.run():
        ...  # mapper.process(msg)
"""

from __future__ import annotations

import importlib

_LAZY = {
    "SimulationError": "world",
    "World": "world",
    "WorldRoom": "world",
    "WorldObject": "world",
    "Door": "world",
    "world_from_cold": "builders",
    "world_from_floorplan": "builders",
    "rasterize_floorplan": "rasterize",
    "place_objects": "placement",
    "GridPlanner": "planning",
    "NoPathError": "planning",
    "Trajectory": "tours",
    "cold_trajectory": "tours",
    "floorplan_tour": "tours",
    "trajectory_from_waypoints": "tours",
    "OdometryNoise": "sensors",
    "DetectionModel": "sensors",
    "AssertionModel": "sensors",
    "RobotConfig": "robot",
    "SimulatedRobot": "robot",
}

__all__ = [
    "AssertionModel",
    "DetectionModel",
    "Door",
    "GridPlanner",
    "NoPathError",
    "OdometryNoise",
    "RobotConfig",
    "SimulatedRobot",
    "SimulationError",
    "Trajectory",
    "World",
    "WorldObject",
    "WorldRoom",
    "cold_trajectory",
    "floorplan_tour",
    "place_objects",
    "rasterize_floorplan",
    "trajectory_from_waypoints",
    "world_from_cold",
    "world_from_floorplan",
]


def __getattr__(name: str):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'semgraph.simulation' has no attribute {name!r}")
    return getattr(importlib.import_module(f"semgraph.simulation.{mod}"), name)
