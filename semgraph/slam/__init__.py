"""SLAM layer: GTSAM Pose2 pose graph, g2o/TORO files, log-odds occupancy grid, ROS maps, CARMEN logs.

Modules (one concept each):

* :mod:`~semgraph.slam.occupancy_grid` -- :class:`OccupancyGrid` state and ROS value conversions;
* :mod:`~semgraph.slam.scan_update` -- vectorised ray casting of laser scans into a grid;
* :mod:`~semgraph.slam.submaps` -- :class:`SubmapGrid`, a grid composed from keyframe submaps that
  follows the optimised poses without re-ray-casting every scan;
* :mod:`~semgraph.slam.map_io` -- ROS ``map_server`` YAML + PGM/PNG read and write;
* :mod:`~semgraph.slam.pose_graph` -- :class:`PoseGraph` on GTSAM (LM batch, iSAM2, marginals);
* :mod:`~semgraph.slam.graph_io` -- g2o (``VERTEX_SE2``/``EDGE_SE2``) and TORO (``VERTEX2``/``EDGE2``);
* :mod:`~semgraph.slam.alignment` -- rigid 2-D alignment of trajectories and RMS comparison;
* :mod:`~semgraph.slam.carmen` -- CARMEN log reader (``FLASER``, ``ROBOTLASER1``, ``ODOM``, ``PARAM``).

Names are imported lazily (``from semgraph.slam import PoseGraph`` imports gtsam only then).
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "OccupancyGrid": "occupancy_grid",
    "log_odds_to_prob": "occupancy_grid",
    "prob_to_log_odds": "occupancy_grid",
    "InverseSensorModel": "scan_update",
    "integrate_scan": "scan_update",
    "integrate_scans": "scan_update",
    "scan_endpoints": "scan_update",
    "grid_for_scans": "scan_update",
    "SubmapGrid": "submaps",
    "MapFormatError": "map_io",
    "read_map": "map_io",
    "write_map": "map_io",
    "PoseGraph": "pose_graph",
    "OptimizationResult": "pose_graph",
    "information_to_covariance": "pose_graph",
    "GraphFormatError": "graph_io",
    "PoseGraphData": "graph_io",
    "Edge2D": "graph_io",
    "read_g2o": "graph_io",
    "write_g2o": "graph_io",
    "read_toro": "graph_io",
    "write_toro": "graph_io",
    "read_graph": "graph_io",
    "write_graph": "graph_io",
    "align_2d": "alignment",
    "rms_position_difference": "alignment",
    "CarmenFormatError": "carmen",
    "CarmenLog": "carmen",
    "LaserScan": "carmen",
    "Odometry": "carmen",
    "read_carmen": "carmen",
}


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'semgraph.slam' has no attribute {name!r}")
    return getattr(importlib.import_module(f"semgraph.slam.{module}"), name)


__all__ = sorted(_EXPORTS)
