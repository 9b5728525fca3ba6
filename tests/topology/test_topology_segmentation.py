"""Grid room segmentation, overlap scores, place assignment by BFS, the ipa maps and `semgraph segment`."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from semgraph.topology.evaluation import overlap_matrix, score_segmentation
from semgraph.topology.segmentation import (
    SegmentationParams,
    assign_places_to_segments,
    relabel_sequential,
    segment_rooms,
)

RES = 0.05


def two_rooms_image(door=0.9):
    """8-bit image: rooms 4 m x 4 m and 5 m x 4 m side by side, a ``door`` m opening between them,
    plus a speck of noise in the first room."""
    img = np.zeros((100, 220), np.uint8)
    img[10:90, 10:90] = 255
    img[10:90, 94:210] = 255
    half = round(door / 2 / RES)
    img[50 - half:50 + half, 90:94] = 255
    img[30, 30] = 0
    return img


def test_two_rooms_joined_by_a_door_give_two_segments():
    img = two_rooms_image()
    seg = segment_rooms(img > 250, RES)
    assert seg.n_rooms == 2
    a, b = seg.labels[50, 50], seg.labels[50, 150]
    assert a and b and a != b
    assert seg.labels[img <= 250].max() == 0 or seg.labels[30, 30] == 0
    # The boundary falls inside the door opening (columns 88-96).
    row = seg.labels[50]
    cut = np.nonzero(row[:-1] != row[1:])[0]
    inner = [c for c in cut if row[c] and row[c + 1]]
    assert inner and all(86 <= c <= 97 for c in inner)
    gt = np.zeros_like(seg.labels)
    gt[10:90, 10:92] = 1
    gt[10:90, 92:210] = 2
    gt[img <= 250] = 0
    sc = score_segmentation(gt, seg.labels)
    assert sc.recall > 0.98 and sc.precision > 0.98


def test_wide_opening_is_one_room():
    seg = segment_rooms(two_rooms_image(door=3.6) > 250, RES)
    assert seg.n_rooms == 1


def test_fixed_delta_and_small_leftover_regions():
    img = two_rooms_image()
    img[95:99, 5:60] = 255           # a 0.2 m x 2.75 m strip: no core, too small -> no room
    img[0:8, 100:200] = 255          # a 0.4 m x 5 m strip (2 m^2): no core, own room
    seg = segment_rooms(img > 250, RES, SegmentationParams(delta=0.6))
    assert seg.delta == 0.6
    assert seg.labels[97, 30] == 0
    lab = seg.labels[4, 150]
    assert lab and lab not in (seg.labels[50, 50], seg.labels[50, 150])
    assert seg.n_rooms == 3


def test_segmentation_input_errors():
    with pytest.raises(ValueError, match="2-D"):
        segment_rooms(np.ones(5, bool), RES)
    with pytest.raises(ValueError, match="resolution"):
        segment_rooms(np.ones((5, 5), bool), 0.0)
    with pytest.raises(ValueError, match="cores"):
        segment_rooms(np.ones((50, 50), bool), RES, SegmentationParams(cores="bogus"))


def test_relabel_sequential():
    lab = np.array([[0, 7, 7], [3, 0, 9]])
    assert relabel_sequential(lab).tolist() == [[0, 1, 1], [2, 0, 3]]


def test_scores_from_overlap_matrix_by_hand():
    gt = np.array([[1, 1, 1, 1, 2, 2, 0, 0]])
    pred = np.array([[1, 1, 1, 2, 2, 2, 2, 0]])
    O = overlap_matrix(gt, pred)
    assert O.tolist() == [[1, 0, 1], [0, 3, 1], [0, 0, 2]]
    sc = score_segmentation(gt, pred)
    # recall: room 1 -> 3/4, room 2 -> 2/2; precision: seg 1 -> 3/3, seg 2 -> 2/4 (one cell outside gt).
    assert sc.room_recall.tolist() == [0.75, 1.0]
    assert sc.segment_precision.tolist() == [1.0, 0.5]
    assert sc.recall == pytest.approx(5 / 6) and sc.precision == pytest.approx(5 / 7)
    assert sc.mean_recall == pytest.approx(0.875) and (sc.n_gt, sc.n_pred) == (2, 2)
    with pytest.raises(ValueError, match="shape"):
        score_segmentation(gt, pred[:, :4])


def test_assign_places_by_bfs():
    labels = np.zeros((10, 10), np.int32)
    labels[:, :4] = 1
    labels[:, 6:] = 2
    g = nx.path_graph(5)                       # 0 - 1 - 2 - 3 - 4
    cells = {0: (5, 1), 1: (5, 3), 2: (5, 5), 3: (5, 7), 4: (20, 20)}
    out = assign_places_to_segments(g, cells, labels)
    assert out[0] == 1 and out[1] == 1 and out[3] == 2
    assert out[2] in (1, 2)                    # in the unlabelled gap: nearest labelled neighbour
    assert out[4] == 2                         # outside the image: via its neighbour 3
    g.add_node(9)
    assert assign_places_to_segments(g, {9: (5, 5)}, labels)[9] == 0


@pytest.mark.realdata
def test_ipa_office_e_precision_recall(data_path):
    from semgraph.datasets.ipa import load_ipa_map

    data_path("ipa", "office_e.png")
    m = load_ipa_map("office_e", min_gt_area_px=50)
    seg = segment_rooms(m.free, m.resolution)
    sc = score_segmentation(m.gt_labels, seg.labels)
    # Measured with the default parameters: recall 0.999, precision 0.987, 32 gt rooms and 32 segments
    # (benchmarks/ipa_segmentation.py); the bounds leave room for small parameter changes.
    assert sc.recall > 0.85 and sc.precision > 0.85
    assert abs(seg.n_rooms - m.n_rooms) <= 4


def test_cli_segment_image_and_yaml(tmp_path):
    import cv2

    from semgraph.cli import main

    img = two_rooms_image()
    png = tmp_path / "map.png"
    cv2.imwrite(str(png), img)
    out = tmp_path / "labels.png"
    assert main(["segment", str(png), "-o", str(out)]) == 0
    lab = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert lab.dtype == np.uint16 and lab.shape == img.shape
    assert set(np.unique(lab)) == {0, 1, 2}
    # The same map as a map_server YAML (negate 0: white = free) with a PGM image.
    pgm = tmp_path / "map.pgm"
    cv2.imwrite(str(pgm), img)
    yml = tmp_path / "map.yaml"
    yml.write_text("image: map.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
                   "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    out2 = tmp_path / "labels2.png"
    assert main(["segment", str(yml), "-o", str(out2)]) == 0
    lab2 = cv2.imread(str(out2), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(lab2 > 0, lab > 0) and lab2.max() == 2


def test_cli_segment_errors(tmp_path, capsys):
    from semgraph.cli import main

    assert main(["segment", str(tmp_path / "nope.png"), "-o", str(tmp_path / "x.png")]) == 2
    assert "does not exist" in capsys.readouterr().err
    yml = tmp_path / "bad.yaml"
    yml.write_text("resolution: 0.05\n")
    assert main(["segment", str(yml), "-o", str(tmp_path / "x.png")]) == 2
    assert "image" in capsys.readouterr().err


def test_grid_route_assigns_places_to_rooms():
    from semgraph.topology import GridView, PlaceTracker, segment_place_rooms

    img = two_rooms_image()
    view = GridView.from_image(img, RES)
    # A trajectory from the first room through the door (y = 2.5 m in the flipped view) to the second.
    poses = {k: np.array([1.0 + 0.25 * k, 2.5, 0.0]) for k in range(37)}
    tr = PlaceTracker(spacing=1.0)
    tr.observe_trajectory(sorted(poses), poses)
    _, lab = segment_place_rooms(tr.tmap, poses, view)
    ids, xy = tr.tmap.place_positions(poses)
    left = {lab[int(i)] for i, p in zip(ids, xy) if p[0] < 4.3}
    right = {lab[int(i)] for i, p in zip(ids, xy) if p[0] > 5.0}
    assert len(left) == 1 and len(right) == 1 and left != right and 0 not in left | right


def test_lazy_exports():
    import semgraph.topology as topo

    for name in topo.__all__:
        assert getattr(topo, name) is not None
    with pytest.raises(AttributeError):
        _ = topo.nope


def test_ipa_loader_ground_truth_and_errors(tmp_path):
    import cv2

    from semgraph.datasets import DatasetFormatError
    from semgraph.datasets.ipa import ground_truth_rooms, list_ipa_maps, load_ipa_map

    img = two_rooms_image()
    gt = img.copy()
    gt[:, 91:93] = 0                                  # the door closed by a dark line
    lab = ground_truth_rooms(img, gt)
    assert lab.max() == 2 and lab[50, 50] != lab[50, 150]
    assert ground_truth_rooms(img, gt, min_area_px=7000).max() == 1
    cv2.imwrite(str(tmp_path / "m.png"), img)
    cv2.imwrite(str(tmp_path / "m_gt_segmentation.png"), gt)
    cv2.imwrite(str(tmp_path / "bad.png"), img)
    cv2.imwrite(str(tmp_path / "bad_gt_segmentation.png"), gt[:50])
    assert list_ipa_maps(tmp_path) == ["bad", "m"]
    m = load_ipa_map("m", tmp_path)
    assert m.n_rooms == 2 and m.free.sum() == (img > 250).sum()
    with pytest.raises(DatasetFormatError, match="bad_gt_segmentation.png.*px"):
        load_ipa_map("bad", tmp_path)
    (tmp_path / "junk_gt_segmentation.png").write_text("not an image")
    (tmp_path / "junk.png").write_text("not an image")
    with pytest.raises(DatasetFormatError, match="junk.png: not a readable image"):
        load_ipa_map("junk", tmp_path)


def test_cli_segment_map_written_by_map_io(tmp_path):
    """A map written by semgraph.slam.map_io (row 0 at the origin) comes back in image orientation."""
    import cv2

    map_io = pytest.importorskip("semgraph.slam.map_io")
    from semgraph.cli import main
    from semgraph.slam.occupancy_grid import OccupancyGrid

    img = two_rooms_image()
    img[95:100, 150:200] = 205                            # an unknown strip (not free)
    free = img[::-1] > 250
    unknown = img[::-1] == 205
    lo = np.where(free, -2.0, 3.0)
    lo[unknown] = 0.0
    yml = tmp_path / "grid.yaml"
    map_io.write_map(OccupancyGrid(lo, RES, (0.0, 0.0, 0.0)), yml)
    out = tmp_path / "labels.png"
    assert main(["segment", str(yml), "-o", str(out)]) == 0
    lab = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert lab.shape == img.shape
    assert np.array_equal(lab > 0, img > 250)
    assert lab[50, 50] and lab[50, 150] and lab[50, 50] != lab[50, 150] and lab[97, 170] == 0
