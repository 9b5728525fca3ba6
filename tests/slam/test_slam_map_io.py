"""ROS map_server YAML + PGM/PNG: conventions (row flip, origin), modes, round trips and key errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml

from semgraph.slam.map_io import (
    MapFormatError,
    image_to_values,
    load_map_yaml,
    read_map,
    read_map_with_metadata,
    values_to_image,
    write_map,
)
from semgraph.slam.occupancy_grid import OccupancyGrid


def _grid():
    vals = np.full((6, 8), -1, dtype=np.int8)
    vals[0, :] = 100  # bottom row (lowest y) is a wall
    vals[1:5, 1:7] = 0
    vals[4, 6] = 100
    return OccupancyGrid.from_ros(vals, 0.05, (-1.0, 2.0, 0.0)), vals


def _write_yaml(tmp_path, **doc):
    base = {"image": "m.pgm", "resolution": 0.1, "origin": [0.0, 0.0, 0.0], "negate": 0,
            "occupied_thresh": 0.65, "free_thresh": 0.196}
    base.update(doc)
    base = {k: v for k, v in base.items() if v is not None}
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump(base))
    return p


@pytest.mark.parametrize("image_name", ["map.pgm", "map.png"])
def test_trinary_round_trip_and_row_flip(tmp_path, image_name):
    grid, vals = _grid()
    img_path = write_map(grid, tmp_path / "map.yaml", image_name=image_name)
    img = cv2.imread(str(img_path), cv2.IMREAD_UNCHANGED)
    assert img.shape == (6, 8) and img.dtype == np.uint8
    # map_saver layout: image row 0 is the top (max y), so the wall row 0 is the last image row
    assert np.all(img[-1] == 0) and img[0, 0] == 205 and img[4, 3] == 254 and img[1, 6] == 0
    back, meta = read_map_with_metadata(tmp_path / "map.yaml")
    assert meta.mode == "trinary" and meta.image == tmp_path / image_name
    assert back.resolution == pytest.approx(0.05) and back.origin == (-1.0, 2.0, 0.0)
    np.testing.assert_array_equal(back.occupied_mask(), vals == 100)
    np.testing.assert_array_equal(back.free_mask(), vals == 0)
    np.testing.assert_array_equal(back.unknown_mask(), vals == -1)
    # cell (0, 0) sits at the origin in both
    np.testing.assert_allclose(back.cell_to_world([[0, 0]]), [[-0.975, 2.025]])


def test_modes_and_negate_follow_map_server():
    img = np.array([[0, 254, 205, 128]], dtype=np.uint8)  # black, white, ROS gray, mid gray
    np.testing.assert_array_equal(image_to_values(img), [[100, 0, -1, -1]])
    np.testing.assert_array_equal(image_to_values(img, negate=1), [[0, 100, 100, -1]])
    scale = image_to_values(img, mode="scale")
    p = (255 - 128) / 255
    assert scale[0, 3] == round(99 * (p - 0.196) / (0.65 - 0.196))
    assert scale[0, 2] == 0  # p = 50/255 = 0.19608 is above free_thresh -> 99 * tiny -> 0
    raw = np.array([[0, 37, 100, 255]], dtype=np.uint8)
    np.testing.assert_array_equal(image_to_values(raw, mode="raw"), [[0, 37, 100, -1]])
    with pytest.raises(ValueError, match="raw map pixel 150"):
        image_to_values(np.array([[150]], dtype=np.uint8), mode="raw")
    # colour and alpha: transparent pixels are unknown in scale mode
    bgra = np.zeros((1, 2, 4), dtype=np.uint8)
    bgra[0, :, 3] = [255, 0]
    np.testing.assert_array_equal(image_to_values(bgra, mode="scale"), [[100, -1]])
    # vertical flip
    two = np.array([[0], [254]], dtype=np.uint8)
    np.testing.assert_array_equal(image_to_values(two), [[0], [100]])
    np.testing.assert_array_equal(values_to_image(np.array([[0], [100]])), two)


def test_raw_and_scale_writing(tmp_path):
    grid, vals = _grid()
    write_map(grid, tmp_path / "raw.yaml", mode="raw")
    back = read_map(tmp_path / "raw.yaml")
    np.testing.assert_array_equal(back.to_ros(), grid.to_ros())
    write_map(grid, tmp_path / "scale.yaml", image_name="scale.png", mode="scale")
    back = read_map(tmp_path / "scale.yaml")
    np.testing.assert_array_equal(back.occupied_mask(), vals == 100)
    np.testing.assert_array_equal(back.free_mask(), vals == 0)
    np.testing.assert_array_equal(back.unknown_mask(), vals == -1)
    with pytest.raises(ValueError, match="png"):
        write_map(grid, tmp_path / "scale2.yaml", mode="scale")


@pytest.mark.parametrize(
    "doc, key, match",
    [
        ({"resolution": None}, "resolution", "required key is missing"),
        ({"resolution": -0.1}, "resolution", "positive"),
        ({"resolution": "fine"}, "resolution", "must be a number"),
        ({"origin": [0, 0]}, "origin", r"\[x, y, yaw\]"),
        ({"origin": [0, 0, 0.5]}, "origin", "yaw"),
        ({"image": None}, "image", "required key is missing"),
        ({"negate": 2}, "negate", "0 or 1"),
        ({"mode": "fancy"}, "mode", "trinary, scale, raw"),
        ({"occupied_thresh": 0.1}, "occupied_thresh", "above free_thresh"),
        ({"free_thresh": 1.5}, "free_thresh", r"\[0, 1\]"),
    ],
)
def test_yaml_errors_name_the_key(tmp_path, doc, key, match):
    p = _write_yaml(tmp_path, **doc)
    with pytest.raises(MapFormatError, match=match) as info:
        load_map_yaml(p)
    assert info.value.key == key and f"key {key!r}" in str(info.value) and str(p) in str(info.value)


def test_missing_or_broken_image(tmp_path):
    p = _write_yaml(tmp_path)
    with pytest.raises(MapFormatError, match="does not exist"):
        read_map(p)
    (tmp_path / "m.pgm").write_bytes(b"not an image")
    with pytest.raises(MapFormatError, match="cannot decode"):
        read_map(p)
    (tmp_path / "m.yaml").write_text("- just\n- a list\n")
    with pytest.raises(MapFormatError, match="mapping"):
        load_map_yaml(tmp_path / "m.yaml")
