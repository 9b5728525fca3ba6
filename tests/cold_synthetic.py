"""Write a small synthetic building in the COLD (GraphSPN) layout, for tests that a new building dropped
into the data root works without code changes.

Layout written under ``root`` (a data root)::

    cold/cold-topomaps/<building>/<map>_run<k>/{nodes.dat, rooms.dat}
    cold/cold-groundtruth/<building>/groundtruth/<map>/{labels.json, map.png, map.yaml}

Map names are ``partA`` / ``partB`` (not ``floorN`` / ``seqN``), so the sequence -> map naming must be
read from the folders.  Each map: a 14 x 2 m corridor with rooms above and below it, 0.9 m doors, walls
0.1 m, 0.05 m per pixel; place nodes every ~0.8 m along a route through every room.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

RES = 0.05
#: map -> rooms ``(code, x0, y0, x1, y1)`` in metres; the corridor is y in [4, 6], x in [0, 14].
LAYOUTS = {
    "partA": [("1PO", 0, 6, 4, 9.5), ("2PO", 4, 6, 8.5, 10), ("KT", 8.5, 6, 12, 9.5),
              ("BA", 0, 2, 2.5, 4), ("MR", 2.5, 0.5, 6.5, 4), ("PT", 6.5, 2, 8.5, 4), ("1PO", 8.5, 0.5, 12.5, 4)],
    "partB": [("PRO", 0, 6, 4.5, 10), ("1PO", 4.5, 6, 8.5, 9.5), ("AT", 8.5, 6, 11, 8.5),
              ("BA", 0, 2, 2.5, 4), ("2PO", 2.5, 0, 7, 4), ("KT", 7, 0.5, 10.5, 4)],
}


def _rect(x0, y0, x1, y1):
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


def _outline(poly):
    return [[[*poly[i], 0.0], [*poly[(i + 1) % len(poly)], 0.0]] for i in range(len(poly))]


def _write_map(d: Path, rooms, floor: int):
    import cv2

    w, h = 14.0, 10.5
    W, H = int(round(w / RES)), int(round(h / RES))
    img = np.full((H, W), 205, np.uint8)

    def px(x0, y0, x1, y1):  # metres -> pixel slices (row 0 = top = largest y)
        c0, c1 = int(round(x0 / RES)), int(round(x1 / RES))
        r0, r1 = H - int(round(y1 / RES)), H - int(round(y0 / RES))
        return slice(max(r0, 0), min(r1, H)), slice(max(c0, 0), min(c1, W))

    t = 0.1
    boxes = [("CR", 0, 4, 14, 6)] + list(rooms)
    for _code, x0, y0, x1, y1 in boxes:  # walls then free interiors
        img[px(x0 - t, y0 - t, x1 + t, y1 + t)] = 0
    for _code, x0, y0, x1, y1 in boxes:
        img[px(x0, y0, x1, y1)] = 254
    labels, doors = {}, []
    labels[f"{floor}-CR-1"] = {"outline": _outline(_rect(0, 4, 14, 6))}
    counts: dict[str, int] = {}
    room_ids = []
    for code, x0, y0, x1, y1 in rooms:
        counts[code] = counts.get(code, 0) + 1
        rid = f"{floor}-{code}-{counts[code]}"
        room_ids.append(rid)
        labels[rid] = {"outline": _outline(_rect(x0, y0, x1, y1))}
        cx = 0.5 * (x0 + x1)
        yd = 6.0 if y0 >= 6 else 4.0  # the wall shared with the corridor
        img[px(cx - 0.45, yd - t - 0.01, cx + 0.45, yd + t + 0.01)] = 254
        k = len(doors) + 1
        labels[f"{floor}-DW-{k}"] = {"outline": _outline(_rect(cx - 0.45, yd - 0.15, cx + 0.45, yd + 0.15))}
        doors.append((rid, cx, yd, y0 >= 6, (x0, y0, x1, y1)))
    d.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(d / "map.png"), img)
    (d / "map.yaml").write_text(f"image: map.pgm\nresolution: {RES}\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
                                "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    (d / "labels.json").write_text(json.dumps({"rooms": labels}))
    return labels, doors


def _route(doors):
    """Waypoints: along the corridor, into each room (door -> centre -> door) in x order."""
    pts = [(0.6, 5.0)]
    for _rid, cx, yd, _above, (x0, y0, x1, y1) in sorted(doors, key=lambda d: d[1]):
        pts += [(cx, 5.0), (cx, yd), (0.5 * (x0 + x1), 0.5 * (y0 + y1)), (cx, yd), (cx, 5.0)]
    pts.append((13.4, 5.0))
    out = []
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(1, int(math.ceil(math.dist(a, b) / 0.8)))
        for k in range(n):
            out.append((a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n))
    out.append(pts[-1])
    dedup = [out[0]]
    for p in out[1:]:
        if math.dist(p, dedup[-1]) > 0.3:
            dedup.append(p)
    return dedup


def _room_of(labels, x, y):
    best, area = None, math.inf
    for rid, e in labels.items():
        poly = np.array([s[0][:2] for s in e["outline"]])
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        if lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1]:
            a = float(np.prod(hi - lo))
            if a < area:
                best, area = rid, a
    return best or "0-UN-0"


def _write_sequence(d: Path, labels, doors, jitter: float, seed: int):
    rng = np.random.default_rng(seed)
    pts = [(x + rng.normal(0, jitter), y + rng.normal(0, jitter)) for x, y in _route(doors)]
    n = len(pts)
    nbrs = {i: {} for i in range(n)}
    for i in range(n - 1):
        for a, b in ((i, i + 1), (i + 1, i)):
            ang = math.atan2(pts[b][1] - pts[a][1], pts[b][0] - pts[a][0])
            view = int(round(ang / (math.pi / 4))) % 8
            nbrs[a].setdefault(view, (b, round(math.dist(pts[a], pts[b]), 4)))
    lines, rooms = [], []
    for i, (x, y) in enumerate(pts):
        rid = _room_of(labels, x, y)
        code = rid.split("-")[1]
        f = [str(i), "0", f"{x:.4f}", f"{y:.4f}", f"{x:.4f}", f"{y:.4f}", f"{x:.4f}", f"{y:.4f}", code,
             f"{1000.0 + i:.3f}"]
        for v in range(8):
            m, w = nbrs[i].get(v, (-1, -1.0))
            f += [str(m), str(w), str(v)]
        lines.append(" ".join(f))
        rooms.append(f"{i} {rid}")
    d.mkdir(parents=True, exist_ok=True)
    (d / "nodes.dat").write_text("\n".join(lines) + "\n")
    (d / "rooms.dat").write_text("\n".join(rooms) + "\n")


def write_building(root: Path, name: str = "Testville", runs: int = 2) -> Path:
    """Write building ``name`` (maps partA, partB; ``runs`` sequences per map) under the data root ``root``."""
    root = Path(root)
    for floor, (mp, rooms) in enumerate(LAYOUTS.items(), 1):
        labels, doors = _write_map(root / "cold" / "cold-groundtruth" / name / "groundtruth" / mp, rooms, floor)
        for k in range(1, runs + 1):
            _write_sequence(root / "cold" / "cold-topomaps" / name / f"{mp}_run{k}", labels, doors,
                            jitter=0.05 * k, seed=floor * 10 + k)
    return root
