"""Laser training and test samples from the COLD ground-truth maps: 360° scans ray-cast at the place
positions of COLD topological maps, labelled with the shape / size of the place's annotated room
(:func:`semgraph.properties.room_geometry.room_geometry`) and whether it is a doorway.

SIMULATION: the maps and place positions are real (COLD); the scans are ray-cast in them with noise.
Used to train and test the laser property models (``semgraph eval``, ``benchmarks/laser_properties.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from semgraph.datasets import DatasetFormatError
from semgraph.datasets.cold import groundtruth_key, load_groundtruth, load_topomap
from semgraph.properties.room_geometry import RoomGeometry, room_geometry
from semgraph.slam.scan_simulation import OccupancyImage, ScanSimulator, beam_angles

__all__ = ["LaserPlaceSamples", "cold_laser_samples"]


@dataclass
class LaserPlaceSamples:
    """Simulated scans at COLD place positions with their property labels (one row per scan).

    ``ranges`` ``(n, n_beams)`` metres, ``angles`` ``(n_beams,)`` radians, ``max_range`` metres;
    ``xy`` ``(n, 2)`` and ``heading`` ``(n,)`` the scan poses (map frame, metres / radians);
    ``shape`` / ``size`` state names of the place's room (``""`` for doorway places, whose "room" is
    the doorway itself); ``doorway`` bool (COLD category ``DW``); ``category`` the place category
    code; ``room`` room id; ``floor`` the ground-truth map key (``"floor4"``); ``sequence`` the
    topological map it came from; ``node`` the node id.
    """

    ranges: np.ndarray
    angles: np.ndarray
    max_range: float
    xy: np.ndarray
    heading: np.ndarray
    shape: np.ndarray
    size: np.ndarray
    doorway: np.ndarray
    category: np.ndarray
    room: np.ndarray
    floor: np.ndarray
    sequence: np.ndarray
    node: np.ndarray

    def __len__(self) -> int:
        return int(self.ranges.shape[0])

    def subset(self, mask) -> LaserPlaceSamples:
        """Rows selected by a boolean mask or index array."""
        m = np.asarray(mask)
        kw = {k: getattr(self, k)[m] for k in ("ranges", "xy", "heading", "shape", "size", "doorway",
                                                 "category", "room", "floor", "sequence", "node")}
        return LaserPlaceSamples(angles=self.angles, max_range=self.max_range, **kw)

    @property
    def has_room_label(self) -> np.ndarray:
        """Rows with shape/size labels (i.e. not doorway places)."""
        return self.shape != ""


def cold_laser_samples(
    sequences,
    *,
    building: str = "Stockholm",
    n_beams: int = 360,
    max_range: float = 10.0,
    noise_std: float = 0.01,
    noise_prop: float = 0.005,
    dropout: float = 0.0,
    scans_per_place: int = 1,
    max_places_per_sequence: int | None = None,
    position_jitter: float = 0.0,
    rng: np.random.Generator | int | None = 0,
    progress: bool = False,
) -> LaserPlaceSamples:
    """Ray-cast 360 degree scans in the COLD ground-truth maps at the place positions of ``sequences``.

    ``sequences``: COLD topological-map names (``"floor4_cloudy_a1"``); their ground-truth map is
    found with :func:`semgraph.datasets.cold.groundtruth_key`.  Placeholder nodes and nodes of
    room ``0-UN-0`` (unknown) are skipped, as are nodes whose room has no ground-truth outline.
    Scans get random headings, Gaussian range noise ``noise_std + noise_prop * range`` (metres),
    beam dropout and range limit ``max_range``; ``position_jitter`` (metres, std) perturbs the pose
    (data augmentation for training).  ``max_places_per_sequence`` subsamples places at random.
    """
    gen = np.random.default_rng(rng)
    angles = beam_angles(n_beams)
    sims: dict[str, tuple[ScanSimulator, dict[str, RoomGeometry]]] = {}
    cols: dict[str, list] = {k: [] for k in ("ranges", "xy", "heading", "shape", "size", "doorway",
                                              "category", "room", "floor", "sequence", "node")}
    seqs = list(sequences)
    if not seqs:
        raise DatasetFormatError("cold_laser_samples: no sequences given")
    iterator = seqs
    if progress:
        iterator = tqdm(seqs, desc="ray-casting COLD places", unit="seq")
    for seq in iterator:
        key = groundtruth_key(building, seq)
        if key not in sims:
            gt = load_groundtruth(building, key)
            occ = ~gt.free_mask()  # obstacles and unknown space block the beams
            grid = OccupancyImage(occ, gt.resolution, tuple(gt.origin[:2]))
            sim = ScanSimulator(grid, max_range=max_range, noise_std=noise_std, noise_prop=noise_prop, dropout=dropout)
            sims[key] = (sim, room_geometry(gt.rooms))
        sim, geo = sims[key]
        topo = load_topomap(building, seq)
        ids = [i for i in topo.node_ids(include_placeholders=False)
               if topo.node_room[i] in geo and topo.nodes[i].category != "UN"]
        if max_places_per_sequence is not None and len(ids) > max_places_per_sequence:
            ids = sorted(gen.choice(ids, size=max_places_per_sequence, replace=False).tolist())
        for _ in range(int(scans_per_place)):
            xy = np.array([topo.nodes[i].xy for i in ids], dtype=float).reshape(-1, 2)
            if position_jitter > 0:
                xy = xy + gen.normal(scale=position_jitter, size=xy.shape)
            heading = gen.uniform(-np.pi, np.pi, size=len(ids))
            scans = sim.scan(np.column_stack([xy, heading]), angles, rng=gen)
            for _j, i in enumerate(ids):
                rid = topo.node_room[i]
                is_door = topo.nodes[i].category == "DW" or "-DW-" in rid
                cols["shape"].append("" if is_door else geo[rid].shape)
                cols["size"].append("" if is_door else geo[rid].size)
                cols["doorway"].append(is_door)
                cols["category"].append(topo.nodes[i].category)
                cols["room"].append(rid)
                cols["floor"].append(key)
                cols["sequence"].append(seq)
                cols["node"].append(i)
            cols["ranges"].append(scans.ranges)
            cols["xy"].append(xy)
            cols["heading"].append(heading)
    if not cols["node"]:
        raise DatasetFormatError(f"cold_laser_samples: no usable place in sequences {seqs}")
    return LaserPlaceSamples(
        ranges=np.concatenate(cols["ranges"]),
        angles=angles,
        max_range=float(max_range),
        xy=np.concatenate(cols["xy"]),
        heading=np.concatenate(cols["heading"]),
        shape=np.array(cols["shape"]),
        size=np.array(cols["size"]),
        doorway=np.array(cols["doorway"], dtype=bool),
        category=np.array(cols["category"]),
        room=np.array(cols["room"]),
        floor=np.array(cols["floor"]),
        sequence=np.array(cols["sequence"]),
        node=np.array(cols["node"]),
    )
