"""``semgraph slam GRAPH.g2o|GRAPH.graph -o OPTIMISED.g2o``: optimise a 2-D pose graph with GTSAM."""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "slam",
        help="optimise a g2o / TORO 2-D pose graph (GTSAM)",
        description=(
            "Read a g2o (VERTEX_SE2/EDGE_SE2) or TORO (VERTEX2/EDGE2) pose graph, optimise it with GTSAM "
            "(batch dogleg / Levenberg-Marquardt, or incremental iSAM2) and write the optimised graph. "
            "Sequential edges i -> i+1 are odometry, all others loop closures; the first vertex (or the "
            "FIX-ed ones) is anchored. Prints the initial and final graph error (0.5 * chi^2) and the time; "
            "exits with status 1 when the batch optimiser stops at --max-iterations without converging."
        ),
    )
    p.add_argument("graph", help="input pose graph (.g2o, .graph/.toro, optionally .gz)")
    p.add_argument("-o", "--output", required=True, help="output file (.g2o, or .graph/.toro for TORO)")
    p.add_argument(
        "--robust", choices=["none", "huber", "cauchy"], default="none", help="robust kernel on loop closures"
    )
    p.add_argument("--robust-k", type=float, default=None, help="kernel threshold (whitened units)")
    p.add_argument(
        "--method",
        choices=["dogleg", "lm", "gauss_newton"],
        default="dogleg",
        help="batch optimiser (default dogleg; LM stalls on badly conditioned graphs such as Intel g2o)",
    )
    p.add_argument("--incremental", action="store_true", help="feed the poses one by one to iSAM2")
    p.add_argument("--max-iterations", type=int, default=100)
    p.add_argument("--format", choices=["g2o", "toro"], default=None, help="output format (default: from suffix)")
    p.set_defaults(func=handler)


def _incremental(pg_cls, data, robust, robust_k, progress=True):  # -> (PoseGraph, OptimizationResult)
    """Build and solve the graph pose by pose with iSAM2 (poses in id order; each edge is added once
    both its vertices exist)."""
    from semgraph.slam.pose_graph import GAUGE_PRIOR_INFORMATION

    pg = pg_cls(robust=robust, robust_k=robust_k)
    ids = sorted(data.vertices)
    by_last: dict[int, list] = {}
    for e in data.edges:
        by_last.setdefault(max(e.i, e.j), []).append(e)
    anchors = sorted(data.fixed) or [ids[0]]
    it = ids
    if progress:
        from tqdm import tqdm

        it = tqdm(ids, desc="iSAM2", unit="pose")
    for vid in it:
        pg.add_pose(vid, data.vertices[vid])
        if vid in anchors:
            pg.add_prior(vid, data.vertices[vid], information=GAUGE_PRIOR_INFORMATION)
        for e in by_last.get(vid, []):
            if e.is_odometry:
                pg.add_odometry(e.i, e.j, e.measurement, information=e.information)
            else:
                pg.add_loop_closure(e.i, e.j, e.measurement, information=e.information)
        if pg.graph.size():
            pg.update(compute_error=False)
    final = pg.update(extra_iterations=3)
    return pg, final


def handler(args: argparse.Namespace) -> int:
    import time
    import warnings

    from semgraph.slam.graph_io import read_graph, write_graph
    from semgraph.slam.pose_graph import PoseGraph

    t0 = time.perf_counter()
    data = read_graph(args.graph)
    if not data.vertices:
        from semgraph.cli import CLIError

        raise CLIError(f"{args.graph}: the graph has no vertices (VERTEX_SE2 / VERTEX2 records)")
    print(
        f"read {args.graph}: {len(data.vertices)} poses, {len(data.edges)} edges "
        f"({data.n_loop_closures} loop closures)"
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if args.incremental:
            pg, res = _incremental(PoseGraph, data, args.robust, args.robust_k)
            initial_error = pg.error(pg.initial_poses())
            method = "isam2"
            converged = bool(res.converged)  # measured by the final update (see PoseGraph.update)
            iterations = len(data.vertices)
        else:
            pg = PoseGraph.from_data(data, robust=args.robust, robust_k=args.robust_k)
            res = pg.optimize(method=args.method, max_iterations=args.max_iterations)
            initial_error, method, converged, iterations = res.initial_error, res.method, res.converged, res.iterations
    for w in caught:
        print(f"warning: {w.message}")
    elapsed = time.perf_counter() - t0
    final_error = pg.error()
    print(f"initial error: {initial_error:.6g}")
    print(f"final error:   {final_error:.6g}")
    print(f"method: {method}, robust: {args.robust}, iterations: {iterations}, converged: {converged}")
    print(f"time: {elapsed:.3f} s")
    out = pg.to_data()
    out.fixed = set(data.fixed)
    write_graph(out, args.output, fmt=args.format)
    print(f"wrote {args.output}")
    return 0 if converged else 1
