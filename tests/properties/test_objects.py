"""Object detections, projection, temporal + spatial association, Kalman fusion, room observations."""

from __future__ import annotations

import numpy as np
import pytest

from semgraph.properties.calibration import (
    CameraIntrinsics,
    LaserCameraExtrinsics,
    project_points,
)
from semgraph.properties.object_association import (
    KalmanPosition,
    SpatialAssociator,
    TemporalAssociator,
)
from semgraph.properties.object_detections import compose_pose, laser_beam_for_bbox
from semgraph.properties.objects import (
    Detection,
    DetectionError,
    LocatedDetection,
    ObjectMapper,
    ObjectObservation,
    filter_detections,
    locate_with_depth,
    locate_with_laser,
    points_in_polygon,
    room_object_observations,
)

K = CameraIntrinsics(500.0, 500.0, 320.0, 240.0, 640, 480)
EXT = LaserCameraExtrinsics.from_offset(0.0, 0.1, 0.05)


def det(cls, bbox, frame, conf=0.9):
    return Detection(cls, bbox, conf, frame)


# ----------------------------------------------------------------------------- detections
def test_detection_validation_and_filtering():
    with pytest.raises(DetectionError, match="inverted"):
        Detection("chair", (10, 10, 5, 20), 0.9, 0)
    with pytest.raises(DetectionError, match="confidence"):
        Detection("chair", (0, 0, 5, 5), 1.5, 0)
    with pytest.raises(DetectionError, match="4 finite"):
        Detection("chair", (0, 0, np.nan, 5), 0.5, 0)
    outside = Detection("chair", (600, 10, 700, 50), 0.9, 3)
    with pytest.raises(DetectionError, match="outside the 640x480 image"):
        filter_detections([outside], 0.5, K)
    ok = [det("chair", (0, 0, 10, 10), 0, 0.9), det("bed", (0, 0, 10, 10), 0, 0.4)]
    assert [d.object_class for d in filter_detections(ok + [outside], 0.5, K, strict=False)] == ["chair"]
    with pytest.raises(DetectionError, match="outside"):
        locate_with_depth(outside, 2.0, (0, 0, 0), K, EXT)


def test_laser_projection_recovers_object_position():
    # object 3 m ahead and 0.5 m to the left of the laser; robot at (1, 2) facing +y
    obj_laser = np.array([3.0, 0.5])
    angles = np.deg2rad(np.arange(-90, 90, 0.25))
    ranges = np.full_like(angles, 8.0)
    b = np.arctan2(obj_laser[1], obj_laser[0])
    near = np.abs(angles - b) < np.deg2rad(2.0)
    ranges[near] = np.hypot(*obj_laser)
    # the box the camera would see around the object's laser point
    pc = EXT.laser_to_camera(np.array([[*obj_laser, 0.0]]))
    uv, _ = project_points(pc, K)
    u = uv[0, 0]
    d = Detection("chair", (u - 15, 100, u + 15, 300), 0.9, 0)
    pose = (1.0, 2.0, np.pi / 2)
    ld = locate_with_laser(d, ranges, angles, pose, K, EXT)
    assert ld is not None
    expected = np.array([1.0 - obj_laser[1], 2.0 + obj_laser[0]])
    np.testing.assert_allclose(ld.position, expected, atol=0.02)
    # no beam inside the box (box far left, beams only straight ahead) -> None
    assert laser_beam_for_bbox((0, 0, 5, 10), [3.0], [0.0], K, EXT) is None
    # depth route gives the same map point
    ld2 = locate_with_depth(d, float(pc[0, 2]), pose, K, EXT)
    np.testing.assert_allclose(ld2.position[0], expected[0], atol=0.05)
    np.testing.assert_allclose(ld2.position[1], expected[1], atol=0.05)
    np.testing.assert_allclose(compose_pose((1, 0, np.pi / 2), (1, 0, 0)), [1, 1, np.pi / 2], atol=1e-12)


# ----------------------------------------------------------------------------- temporal association
def test_temporal_association_paper_example():
    """Fig. 4 of the camera-and-laser paper: A, B, C continue; D (close to C but C is taken) is new."""
    ta = TemporalAssociator((640, 480), th_bbc=0.008, th_as=0.8)
    f0 = [det("statue", (50, 50, 150, 250), 284), det("door", (300, 40, 400, 400), 284), det("hydrant", (500, 200, 560, 300), 284)]
    t0 = ta.update(f0)
    f1 = [
        det("statue", (55, 52, 155, 252), 286),
        det("door", (305, 40, 405, 400), 286),
        det("hydrant", (503, 200, 563, 300), 286),
        det("hydrant", (510, 205, 570, 305), 286),  # D1: meets both criteria for C1, but C1 is taken
    ]
    t1 = ta.update(f1)
    assert [t.track_id for t in t1[:3]] == [t.track_id for t in t0]
    assert t1[3].track_id not in {t.track_id for t in t0}


def test_temporal_association_criteria():
    ta = TemporalAssociator((640, 480), th_bbc=0.008, th_as=0.8, memory=3)
    a = ta.update([det("door", (100, 100, 200, 200), 0)])[0]
    # area too different -> new track
    b = ta.update([det("door", (100, 100, 300, 300), 1)])[0]
    assert b.track_id != a.track_id
    # moved too far: sqrt(0.008 * 640 * 480) ~ 49.6 px
    c = ta.update([det("door", (160, 100, 260, 200), 2)])[0]
    assert c.track_id != a.track_id
    # candidate too old: seen at frame 0, now frame 4 (> 3 frames back)
    d = ta.update([det("door", (102, 100, 202, 200), 4)])[0]
    assert d.track_id != a.track_id
    # class change allowed when no same-class candidate qualifies
    e = ta.update([det("window", (104, 100, 204, 200), 5)])[0]
    assert e.track_id == d.track_id and e.object_class in {"door", "window"}
    with pytest.raises(ValueError, match="share a frame"):
        ta.update([det("door", (0, 0, 1, 1), 6), det("door", (0, 0, 1, 1), 7)])
    with pytest.raises(ValueError, match="older"):
        ta.update([det("door", (0, 0, 1, 1), 1)])


# ----------------------------------------------------------------------------- spatial association
def test_kalman_static_fusion_converges_to_mean():
    rng = np.random.default_rng(0)
    truth = np.array([2.0, -1.0])
    z = truth + rng.normal(0, 0.2, (400, 2))
    kf = KalmanPosition.start(z[0], Q=np.zeros((2, 2)), R=0.04 * np.eye(2))
    for zi in z[1:]:
        kf.update(zi)
    # with Q = 0 the static Kalman filter is exactly the running mean
    np.testing.assert_allclose(kf.mean, z.mean(axis=0), atol=1e-9)
    assert np.allclose(kf.cov, 0.04 / 400 * np.eye(2))


def test_spatial_association_hungarian_alpha_and_ids():
    sa = SpatialAssociator(alpha={"chair": 0.5, "bed": 1.0})
    a = sa.associate("chair", [[0.0, 0.0], [2.0, 0.0]], frame=0)
    assert [i.label for i in a] == ["chair#0", "chair#1"]
    # swapped order, small noise -> Hungarian matches each to its own instance
    b = sa.associate("chair", [[2.1, 0.0], [0.1, 0.05]], frame=1)
    assert [i.label for i in b] == ["chair#1", "chair#0"]
    # 0.7 m away: beyond alpha for chairs -> new instance; but within alpha for beds
    c = sa.associate("chair", [[0.0, 0.7]], frame=2)
    assert c[0].label == "chair#2"
    sa.associate("bed", [[5.0, 5.0]])
    assert sa.associate("bed", [[5.0, 5.7]])[0].label == "bed#0"
    # two observations cannot both take one instance
    d = sa.associate("bed", [[5.0, 5.1], [5.1, 5.0]])
    assert {i.label for i in d} == {"bed#0", "bed#1"}
    with pytest.raises(ValueError, match="shape"):
        sa.associate("bed", [[1.0, 2.0, 3.0]])
    with pytest.raises(ValueError, match="alpha"):
        SpatialAssociator(alpha={"chair": -1.0})


def _simulate_views(mapper: ObjectMapper, objects, n_frames, rng, noise=0.1):
    """A camera panning slowly past static objects; boxes move a few pixels per frame."""
    for f in range(n_frames):
        located = []
        for k, (cls, xy) in enumerate(objects):
            u = 100 + 150 * k + 2 * f
            d = Detection(cls, (u, 100, u + 60, 220), 0.9, f)
            located.append(LocatedDetection(d, np.asarray(xy) + rng.normal(0, noise, 2)))
        mapper.process_frame(located, robot_pose=(0.0, 0.0, 0.0))


@pytest.mark.parametrize("mode", ["full", "spatial"])
def test_mapper_recovers_objects(mode):
    rng = np.random.default_rng(1)
    objs = [("chair", (1.0, 1.0)), ("chair", (1.6, 1.0)), ("bed", (4.0, 0.0))]
    m = ObjectMapper(image_size=(640, 480), association=mode, R=0.01)
    _simulate_views(m, objs, 30, rng, noise=0.08)
    inst = m.instances(min_observations=5)
    assert sorted(i.label for i in inst) == ["bed#0", "chair#0", "chair#1"]
    for i in inst:
        truth = [xy for c, xy in objs if c == i.object_class]
        assert min(np.linalg.norm(i.position - np.array(t)) for t in truth) < 0.1


def test_temporal_tracks_absorb_position_outliers_that_spatial_alone_splits():
    """A tracked chair whose laser position sometimes jumps 0.8 m (> alpha = 0.5 m, beam on the wall
    behind): the image track keeps it one instance; spatial-only association spawns extra ones."""
    def run(mode):
        m = ObjectMapper(association=mode, R=0.01)
        for f in range(20):
            xy = np.array([2.0, 1.0]) + (np.array([0.8, 0.0]) if f % 4 == 3 else 0.0)
            m.process_frame([LocatedDetection(Detection("chair", (200 + f, 100, 260 + f, 220), 0.9, f), xy)])
        return m

    assert [i.label for i in run("full").instances()] == ["chair#0"]
    assert len(run("spatial").instances()) == 2
    assert len(run("none").instances()) == 20


def test_room_observations_searched_not_seen():
    rooms = {
        "kitchen": np.array([[0, 0], [4, 0], [4, 4], [0, 4]], float),
        "office": np.array([[4, 0], [8, 0], [8, 4], [4, 4]], float),
        "lab": np.array([[0, 4], [4, 4], [4, 8], [0, 8]], float),
    }
    m = ObjectMapper()
    m.process_frame([LocatedDetection(Detection("cup", (0, 0, 10, 10), 0.9, 0), np.array([1.0, 1.0]))], (1.0, 2.0, 0.0))
    m.process_frame([LocatedDetection(Detection("cup", (300, 0, 310, 10), 0.9, 1), np.array([3.0, 3.0]))], (5.0, 2.0, 0.0))
    obs = m.observations(rooms, classes=["cup", "book"])
    assert ObjectObservation("kitchen", "cup", 2, True) in obs
    assert ObjectObservation("kitchen", "book", 0, True) in obs
    assert ObjectObservation("office", "cup", 0, True).searched_not_seen
    assert ObjectObservation("office", "cup", 0, True) in obs
    assert not any(o.room_id == "lab" for o in obs)  # never searched, nothing seen: no information
    assert points_in_polygon([[2, 2], [5, 5]], rooms["kitchen"]).tolist() == [True, False]
    with pytest.raises(KeyError, match="no polygon"):
        room_object_observations([], rooms, ["garage"], ["cup"])
    with pytest.raises(ValueError, match="polygon"):
        points_in_polygon([[0, 0]], [[0, 0], [1, 1]])


def test_beam_selection_is_robust_to_a_beam_passing_the_object():
    angles = np.deg2rad(np.arange(-30, 30, 0.5))
    ranges = np.full_like(angles, 6.0)  # wall
    on_obj = np.abs(angles) < np.deg2rad(5.0)
    ranges[on_obj] = 2.0
    ranges[np.argmin(np.abs(angles))] = 6.0  # the beam at the box centre slips past the object
    ranges[np.argmin(np.abs(angles - np.deg2rad(0.5)))] = 6.0
    pc = EXT.laser_to_camera(np.array([[2.0, 0.0, 0.0]]))
    u = project_points(pc, K)[0][0, 0]
    half = 525 * np.tan(np.deg2rad(5.0)) * 2.0 / 2.0
    box = (u - half, 100, u + half, 300)
    k = laser_beam_for_bbox(box, ranges, angles, K, EXT)
    assert ranges[k] == 2.0
    k0 = laser_beam_for_bbox(box, ranges, angles, K, EXT, central_fraction=0.0)
    assert ranges[k0] == 6.0  # nearest-to-centre beam alone would hit the wall
    with pytest.raises(ValueError, match="central_fraction"):
        laser_beam_for_bbox(box, ranges, angles, K, EXT, central_fraction=2.0)
