"""SLAM layer on real data: the Intel / CSAIL pose graphs and the Intel Research Lab CARMEN log.

Measured on the reference machine (``python -m pytest -q tests/test_slam_realdata.py``):

* g2o Intel, dogleg + QR: 19 iterations, error 3.35e6 -> 107.9, RMS position difference to
  python-graphslam's ``input_INTEL_optimized.g2o`` after aligning the first pose 0.0019 m (the
  odometry initial guess is 18.2 m RMS away); iSAM2 pose-by-pose 0.003 m; Huber 0.009 m.
* Intel grid (0.1 m, all 910 scans): 87 % of the endpoints fall on occupied cells; built from the
  even scans, 84 % of the odd (held-out) scans' endpoints do (97 % within one cell); with the poses
  perturbed by 5 cm / 1 deg only 53 % do.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.ndimage as ndi

from semgraph.slam.alignment import rms_position_difference
from semgraph.slam.carmen import read_carmen
from semgraph.slam.graph_io import read_graph
from semgraph.slam.map_io import read_map, write_map
from semgraph.slam.pose_graph import PoseGraph
from semgraph.slam.scan_update import InverseSensorModel, grid_for_scans, integrate_scans, scan_endpoints

pytestmark = pytest.mark.realdata


@pytest.fixture(scope="module")
def intel_g2o(data_path):
    data = read_graph(data_path("posegraphs", "python-graphslam", "input_INTEL.g2o"))
    ref = read_graph(data_path("posegraphs", "python-graphslam", "input_INTEL_optimized.g2o"))
    return data, ref


@pytest.fixture(scope="module")
def intel_log(data_path):
    return read_carmen(data_path("carmen", "intel-corrected.log.gz"))


def test_intel_g2o_matches_the_independent_optimum(intel_g2o):
    """Dogleg (GTSAM) vs python-graphslam's Gauss-Newton optimum of the same graph.

    Bound 0.01 m: both minimise the same least-squares cost to convergence, so they should agree to
    the solvers' tolerances; the graph's information matrices are extremely stiff in some directions
    (eigenvalues 11 .. 2.7e12) so a few mm of difference remain along the soft directions (measured
    0.0019 m).  1 cm is 5x that, a fifth of the finest grid resolution used on this map (0.05 m), and
    three orders of magnitude below the 18 m RMS of the odometry initial guess, so a wrong frame
    convention, information layout or a non-converged solve all fail it.
    """
    data, ref = intel_g2o
    assert len(data.vertices) == 1228 and len(data.edges) == 1483 and data.n_loop_closures == 256
    _, ref_poses = ref.poses_array()
    _, init = data.poses_array()
    assert rms_position_difference(init, ref_poses) > 10.0
    pg = PoseGraph.from_data(data)
    res = pg.optimize()
    assert res.converged and res.final_error < 1e-4 * res.initial_error
    _, est = pg.poses_array()
    rms = rms_position_difference(est, ref_poses)
    print(f"Intel g2o: {res.iterations} its, error {res.initial_error:.4g} -> {res.final_error:.4g}, RMS {rms:.4f} m")
    assert rms < 0.01
    # marginals on this badly conditioned graph (gtsam.Marginals' Cholesky refuses it: sparse fallback)
    covs = pg.marginal_covariances([0, 600, 1227])
    for cov in covs.values():
        assert np.all(np.linalg.eigvalsh(cov) > 0)
    assert np.trace(covs[0][:2, :2]) < 1e-5  # anchored by the gauge prior (sigma 1 mm)
    assert np.trace(covs[600][:2, :2]) > np.trace(covs[0][:2, :2])


def test_intel_g2o_incremental_and_robust(intel_g2o):
    """iSAM2 fed pose by pose and a Huber-robustified batch solve reach the same map (bounds 0.01 m
    and 0.05 m; measured 0.003 m and 0.009 m: Intel's loop closures are inliers, so the kernel
    should barely move the optimum)."""
    data, ref = intel_g2o
    _, ref_poses = ref.poses_array()
    pg = PoseGraph()
    by_last: dict[int, list] = {}
    for e in data.edges:
        by_last.setdefault(max(e.i, e.j), []).append(e)
    for vid in sorted(data.vertices):
        pg.add_pose(vid, data.vertices[vid])
        if vid == 0:
            pg.add_prior(0, data.vertices[0], sigmas=[1e-3] * 3)
        for e in by_last.get(vid, []):
            if e.is_odometry:
                pg.add_odometry(e.i, e.j, e.measurement, information=e.information)
            else:
                pg.add_loop_closure(e.i, e.j, e.measurement, information=e.information)
        pg.update(compute_error=False)
    _, est = pg.poses_array()
    assert rms_position_difference(est, ref_poses) < 0.01
    robust = PoseGraph.from_data(data, robust="huber")
    robust.optimize()
    _, est = robust.poses_array()
    assert rms_position_difference(est, ref_poses) < 0.05


@pytest.mark.parametrize(
    "name, n_vertices, n_edges, n_loops", [("INTEL", 1228, 1505, 278), ("CSAIL", 1045, 1172, 128)]
)
def test_toro_graphs_load_and_optimise(data_path, intel_g2o, name, n_vertices, n_edges, n_loops):
    data = read_graph(data_path("posegraphs", "submapping", f"{name}_P_toro.graph"))
    assert (len(data.vertices), len(data.edges), data.n_loop_closures) == (n_vertices, n_edges, n_loops)
    pg = PoseGraph.from_data(data)
    res = pg.optimize()
    assert res.converged and res.final_error < 1e-3 * res.initial_error
    if name == "INTEL":
        # the TORO Intel graph is a different graph of the same run (other edges and information);
        # its optimum lies within 0.1 m RMS of the g2o optimum (measured 0.039 m)
        _, ref_poses = intel_g2o[1].poses_array()
        _, est = pg.poses_array()
        assert rms_position_difference(est, ref_poses) < 0.1
    else:
        lm = PoseGraph.from_data(data)
        res_lm = lm.optimize(method="lm")
        assert res_lm.converged and res_lm.final_error == pytest.approx(res.final_error, rel=1e-4)


@pytest.mark.parametrize(
    "log, scans, beams, odometry",
    [
        ("intel", 910, 180, 14541),
        ("csail", 406, 361, 2394),
        ("freiburg-079", 4791, 360, 9725),
        ("freiburg-101", 292, 360, 4569),
        ("infinite-corridor", 1941, 180, 18191),
    ],
)
def test_carmen_logs_match_the_data_readme(data_path, log, scans, beams, odometry):
    if log == "freiburg-079":
        # the biggest log: read only a prefix to keep the suite fast
        parsed = read_carmen(data_path("carmen", f"{log}-corrected.log.gz"), max_scans=300)
        assert len(parsed.scans) == 300
    else:
        parsed = read_carmen(data_path("carmen", f"{log}-corrected.log.gz"))
        assert (len(parsed.scans), len(parsed.odometry)) == (scans, odometry)
    assert {len(s.ranges) for s in parsed.scans} == {beams}
    angles = np.degrees(parsed.scans[0].angles)
    assert angles[0] == pytest.approx(-90.0)
    assert angles[-1] == pytest.approx(90.0 if beams == 361 else 90.0 - 180.0 / beams)
    # (timestamps are not monotonic in these logs -- Intel jumps back, the corridor log starts
    # negative and ends at 4.29e9 -- so they are only checked for being numbers)
    assert np.all(np.isfinite([s.timestamp for s in parsed.scans]))


def _endpoint_fractions(grid, poses, scans, idx, max_range):
    occ = grid.occupied_mask()
    near = ndi.binary_dilation(occ, np.ones((3, 3), bool))
    ends = np.concatenate([scan_endpoints(poses[i], scans[i].ranges, scans[i].angles, max_range) for i in idx])
    rc = grid.world_to_cell(ends)
    ok = grid.in_bounds(rc)
    return occ[rc[ok, 0], rc[ok, 1]].mean(), near[rc[ok, 0], rc[ok, 1]].mean()


def test_intel_occupancy_grid_explains_the_laser_endpoints(intel_log, tmp_path):
    """Grid of the Intel lab from the corrected poses: the laser endpoints fall on occupied cells.

    Bounds: > 85 % of all endpoints on occupied cells (measured 87 %: the rest are people walking
    through the lab, glass and grazing-angle wall hits cleared by other rays); held-out scans
    (grid from the even scans, endpoints of the odd ones) > 80 % exactly and > 95 % within one cell
    (measured 84 % / 97 %).  Control: perturbing the poses by 5 cm / 1 deg drops the held-out
    figure to 53 %, below the 65 % the test allows, so the check is sensitive to pose errors.
    """
    scans = intel_log.scans
    assert len(scans) == 910
    poses = intel_log.laser_poses()
    model = InverseSensorModel(max_range=scans[0].max_range)
    ranges = [s.ranges for s in scans]
    angles = scans[0].angles
    grid = grid_for_scans(poses, ranges, angles, 0.1, model)
    integrate_scans(grid, poses, ranges, angles, model)
    exact, _ = _endpoint_fractions(grid, poses, scans, range(len(scans)), model.max_range)
    print(f"Intel grid {grid.shape}: {exact:.3f} of endpoints on occupied cells")
    assert exact > 0.85
    assert 0.02 < grid.occupied_mask().mean() < 0.2 and grid.free_mask().mean() > 0.2

    even, odd = list(range(0, len(scans), 2)), list(range(1, len(scans), 2))

    def held_out(p):
        g = grid_for_scans(p, ranges, angles, 0.1, model)
        integrate_scans(g, p[even], [ranges[i] for i in even], angles, model)
        return _endpoint_fractions(g, p, scans, odd, model.max_range)

    exact_ho, near_ho = held_out(poses)
    assert exact_ho > 0.80 and near_ho > 0.95
    rng = np.random.default_rng(0)
    noisy = poses + np.column_stack(
        [rng.normal(0, 0.05, (len(poses), 2)), rng.normal(0, np.radians(1.0), len(poses))]
    )
    exact_noisy, _ = held_out(noisy)
    assert exact_noisy < 0.65 < exact_ho

    # map_server round trip of the real grid keeps every cell's class
    write_map(grid, tmp_path / "intel.yaml")
    back = read_map(tmp_path / "intel.yaml")
    assert back.shape == grid.shape and back.origin == pytest.approx(grid.origin)
    np.testing.assert_array_equal(back.occupied_mask(), grid.occupied_mask())
    np.testing.assert_array_equal(back.free_mask(), grid.free_mask())
    known_between = ~grid.occupied_mask() & ~grid.free_mask() & ~grid.unknown_mask()
    # map_saver writes cells between the thresholds as unknown (205)
    np.testing.assert_array_equal(back.unknown_mask(), grid.unknown_mask() | known_between)


@pytest.mark.parametrize("log", ["csail", "freiburg-101"])
def test_other_logs_build_consistent_grids(data_path, log):
    """The 361-beam (CSAIL, 0.5 deg incl. both ends) and 360-beam (Freiburg 101, 0.5 deg) geometry:
    > 80 % of the endpoints on occupied cells at 0.1 m (measured 88 % and 85 %; shifting the beams
    by a quarter step, or applying Freiburg's -0.04 m laser offset on top of the logged laser pose,
    lowers both figures)."""
    parsed = read_carmen(data_path("carmen", f"{log}-corrected.log.gz"))
    scans = parsed.scans
    poses = parsed.laser_poses()
    model = InverseSensorModel(max_range=scans[0].max_range)
    ranges = [s.ranges for s in scans]
    grid = grid_for_scans(poses, ranges, scans[0].angles, 0.1, model)
    integrate_scans(grid, poses, ranges, scans[0].angles, model)
    exact, near = _endpoint_fractions(grid, poses, scans, range(len(scans)), model.max_range)
    assert exact > 0.80 and near > 0.95


def test_cold_map_server_yaml(data_path, tmp_path):
    """A real map_server YAML (COLD Saarbruecken seq1; its map.pgm is not shipped, map.png is the same
    grid): metadata, then the real image -- cropped to the mapped area and capped at 1200 px a side
    to keep the test fast (the full image has 25 M cells) -- read through a YAML with the same keys:
    orientation, origin of the crop, and a write/read round trip."""
    import cv2
    import yaml

    from semgraph.slam.map_io import load_map_yaml, read_map_with_metadata

    folder = data_path("cold", "cold-groundtruth", "Saarbrucken", "groundtruth", "seq1")
    meta = load_map_yaml(folder / "map.yaml")
    assert meta.resolution == 0.02 and meta.origin == (-50.0, -50.0, 0.0) and meta.mode == "trinary"
    assert meta.image == folder / "map.pgm"
    full = cv2.imread(str(folder / "map.png"), cv2.IMREAD_GRAYSCALE)
    rows, cols = np.nonzero(full < 100)  # occupied pixels
    top, left = int(rows.min()), int(cols.min())
    crop = full[top : min(rows.max() + 1, top + 1200), left : min(cols.max() + 1, left + 1200)]
    cv2.imwrite(str(tmp_path / "crop.png"), crop)
    # the crop's lower-left pixel is image row top + h - 1 of the full image, i.e. grid row H - top - h
    h = crop.shape[0]
    origin = [meta.origin[0] + left * meta.resolution, meta.origin[1] + (full.shape[0] - top - h) * meta.resolution, 0.0]
    doc = yaml.safe_load((folder / "map.yaml").read_text())
    doc.update(image="crop.png", origin=origin)
    (tmp_path / "crop.yaml").write_text(yaml.safe_dump(doc))
    grid, meta2 = read_map_with_metadata(tmp_path / "crop.yaml")
    assert grid.shape == crop.shape and grid.origin == pytest.approx(tuple(origin))
    # row flip: the image's top row is the grid's last row
    np.testing.assert_array_equal(grid.occupied_mask()[::-1], (255 - crop) / 255.0 > 0.65)
    np.testing.assert_array_equal(grid.free_mask()[::-1], (255 - crop) / 255.0 < 0.196)
    assert grid.occupied_mask().sum() > 1000 and grid.free_mask().sum() > 3 * grid.occupied_mask().sum()
    write_map(grid, tmp_path / "seq1.yaml", image_name="seq1.png")
    back = read_map(tmp_path / "seq1.yaml")
    np.testing.assert_array_equal(back.occupied_mask(), grid.occupied_mask())
    np.testing.assert_array_equal(back.free_mask(), grid.free_mask())
    assert back.origin == grid.origin and back.resolution == grid.resolution


@pytest.mark.slow
def test_scan_slam_on_the_freiburg_101_log_finds_true_closures_only(data_path):
    """The SLAM front end alone on Freiburg 101's laser + odometry (the corrected poses only score it):
    it closes loops by itself, every accepted closure agrees with the corrected relative pose, and the
    trajectory is within 0.15 m RMS of the corrected one (measured 0.054 m, 22 closures; before the
    correlative search / closure pairs: 0.300 m)."""
    from semgraph.robot_logs import read_log
    from semgraph.slam.alignment import align_2d
    from semgraph.slam.scan_slam import ScanSLAM, between

    log = read_log(data_path("carmen", "freiburg-101-corrected.log.gz"))
    slam = ScanSLAM()
    for m in log.messages:
        if m.kind == "odometry":
            slam.add_odometry(np.array([m.dx, m.dy, m.dtheta]), np.asarray(m.covariance))
        else:
            slam.add_scan(np.asarray(m.ranges), np.asarray(m.angles), m.max_range, m.min_range)
    slam.pose_graph.update(compute_error=False)
    slam.refresh()
    est = np.array([slam.poses[k] for k in range(log.n_scans)])
    ref = log.reference_poses
    err = np.hypot(*(align_2d(est, ref, "lsq")[:, :2] - ref[:, :2]).T)
    assert np.sqrt(np.mean(err**2)) < 0.15
    assert len(slam.loop_closures) >= 10
    for lc in slam.loop_closures:
        d = between(ref[lc.key_from], ref[lc.key_to]) - lc.measurement
        assert np.hypot(d[0], d[1]) < 0.2, (lc.key_from, lc.key_to, d)
