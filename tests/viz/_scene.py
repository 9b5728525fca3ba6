"""The small scene the figure tests draw: three rooms explored one after the other."""

from __future__ import annotations

from semgraph.conceptual import ConceptualMap

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
GT = {"hall": "hallway", "office1": "professors_office", "lab": "robot_lab"}
POS = {"hall": (2.0, 0.0), "office1": (0.0, 3.0), "lab": (4.0, 3.0)}
PLACES = {"h1": (0.5, 0.0), "h2": (2.0, 0.0), "h3": (3.5, 0.0), "o1": (-0.5, 3.0), "o2": (0.5, 3.3), "l1": (4.0, 3.0)}
POLYS = {"hall": [(-1, -1), (5, -1), (5, 1), (-1, 1)], "office1": [(-1, 1.2), (1.5, 1.2), (1.5, 5), (-1, 5)],
         "lab": [(2.5, 1.2), (5, 1.2), (5, 5), (2.5, 5)]}


def png_ok(path) -> None:
    """``path`` holds a PNG of some content (not an empty canvas)."""
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 5000


def three_room_map() -> ConceptualMap:
    """Three rooms explored one after the other: a hallway, an office told to hold one computer
    (-> professor's office), a lab where a robot is seen; six recorded inference events."""
    m = ConceptualMap("office")
    m.add_room("hall", places=["h1", "h2", "h3"])
    for p in ("h1", "h2", "h3"):
        m.set_place_property(p, "shape", {"elongated": 1.0})
        m.set_place_property(p, "appearance", {"hallway": 0.9, "office": 0.1})
    m.infer()
    m.add_room("office1", places=["o1", "o2"])
    m.connect_rooms("hall", "office1")
    for p in ("o1", "o2"):
        m.set_place_property(p, "size", {"medium": 1.0})
        m.set_place_property(p, "shape", {"square": 1.0})
    m.infer()
    m.set_place_property("o1", "appearance", {"office": 1.0})
    m.infer()
    m.add_room("lab", places=["l1"])
    m.connect_rooms("hall", "lab")
    m.set_place_property("l1", "appearance", {"lab": 1.0})
    m.infer()
    m.observe_objects("lab", "robot", 1)
    m.infer()
    m.assert_objects("office1", "computer", 1)
    m.infer()
    assert len(m.history) == 6
    return m
