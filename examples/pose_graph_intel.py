"""Pose-graph optimisation of the Intel Research Lab graph with semgraph's GTSAM wrapper.

Reads the g2o Intel graph of python-graphslam from the data folder (``SEMGRAPH_DATA``, default
``../shared/data``; ``semgraph data fetch --only posegraphs`` downloads it), optimises it with Powell's
dogleg and compares the result with python-graphslam's optimum (RMS position difference after
aligning the first pose).  Usage::

    python examples/pose_graph_intel.py
"""

from __future__ import annotations

import sys

from semgraph.config import DataNotFoundError, require_data
from semgraph.slam.alignment import rms_position_difference
from semgraph.slam.graph_io import read_graph
from semgraph.slam.pose_graph import PoseGraph


def main() -> int:
    try:
        graph_file = require_data("posegraphs", "python-graphslam", "input_INTEL.g2o")
        reference_file = require_data("posegraphs", "python-graphslam", "input_INTEL_optimized.g2o")
    except DataNotFoundError as exc:
        print(f"no data: {exc}", file=sys.stderr)
        return 2
    data = read_graph(graph_file)
    print(f"{graph_file.name}: {len(data.vertices)} poses, {len(data.edges)} edges "
          f"({sum(not e.is_odometry for e in data.edges)} loop closures)")
    graph = PoseGraph.from_data(data)                     # the graph: factors and initial values
    result = graph.optimize(method="dogleg")              # the optimiser
    _, poses = graph.poses_array()                        # the values: (n, 3) x, y, theta in key order
    print(f"error {result.initial_error:.4g} -> {result.final_error:.4g} in {result.iterations} iterations, "
          f"{result.time_s:.2f} s; converged: {'yes' if result.converged else 'NO'}")
    _, reference = read_graph(reference_file).poses_array()
    rms = rms_position_difference(poses, reference)
    print(f"RMS position difference to python-graphslam's optimum: {rms:.4f} m")
    return 0 if result.converged else 1


if __name__ == "__main__":
    sys.exit(main())
