"""A conceptual-map session: rooms, places and evidence in, category and object queries out.

Builds a three-room map with the bundled ``office`` ontology (common-sense knowledge of Pronobis &
Jensfelt's CogX system), feeds it what the property models of a robot would report (place shape,
size and appearance, object detections, a door between two rooms), asks the questions a service
robot asks, and saves and reloads the map.  Usage::

    python examples/conceptual_map_session.py [OUT_FOLDER]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from semgraph.conceptual import ConceptualMap


def build_map() -> ConceptualMap:
    smap = ConceptualMap("office")
    smap.add_room("room1", places=["p1", "p2", "p3"])      # a long, narrow space
    smap.add_room("room2", places=["p4"])
    smap.add_room("room3", places=["p5", "p6"])
    smap.connect_rooms("room1", "room2")                  # a doorway joins them
    smap.connect_rooms("room1", "room3")
    for p in ("p1", "p2", "p3"):
        smap.set_place_property(p, "shape", {"elongated": 0.9, "rectangular": 0.1})
        smap.set_place_property(p, "size", {"large": 0.8, "medium": 0.2})
        smap.set_place_property(p, "appearance", {"hallway": 0.7, "office": 0.3})
    smap.set_place_property("p4", "shape", {"square": 0.8, "rectangular": 0.2})
    smap.set_place_property("p4", "size", {"small": 0.7, "medium": 0.3})
    smap.set_place_property("p4", "appearance", {"office": 0.8, "kitchen": 0.2})
    for p in ("p5", "p6"):
        smap.set_place_property(p, "size", {"medium": 0.6, "large": 0.4})
        smap.set_place_property(p, "appearance", {"kitchen": 0.9, "office": 0.1})
    smap.observe_objects("room2", "computer", 1)          # detections after a search of the room
    smap.observe_objects("room3", "cereal_box", 1)
    return smap


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else Path(tempfile.mkdtemp())
    smap = build_map()
    for room in smap.rooms:
        d = smap.query(f"P({room})")                       # a Distribution (a Mapping: state -> p)
        best = d.map()
        print(f"{room}: most likely {best} (P = {d[best]:.3f})")
    print(f"P(office | room2) = {smap.query('P(office | room2)'):.3f}   (abstract class: any kind of office)")
    print(f"P(computer in room3) = {smap.query('P(computer in room3)'):.3f}")
    # what-if, the map itself unchanged: what if a person said room2 were a meeting room?
    p = smap.query("P(room1 = hallway | room2 = meeting_room)")
    print(f"P(room1 = hallway | room2 = meeting_room) = {p:.3f}")
    # the pgmpy-style call
    q = smap.query(variables=["room3"], evidence={"room2": "single_office"})
    print("P(room3 | room2 = single_office):", {k: round(v, 3) for k, v in sorted(q.items(), key=lambda kv: -kv[1])[:3]})
    print(smap.explain("room3").table())
    path = out / "session_map.json"
    smap.save(path)
    again = ConceptualMap.load(path)
    same = all(abs(again.query(f"P({r})")[c] - smap.query(f"P({r})")[c]) < 1e-6
               for r in smap.rooms for c in smap.categories)
    print(f"saved to {path}; reloaded map gives the same posteriors: {'yes' if same else 'NO'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
