"""Room formation on the real COLD topological maps (doorway labels -> rooms vs annotated rooms.dat).

How the data represents doorways: places of category ``DW`` form rooms of their own in ``rooms.dat``
(``4-DW-2``), placeholders (flag 1) and unlabelled places sit in the catch-all room ``0-UN-0``.  We mark
every ``DW`` place as a doorway (probability 1), form rooms over the non-placeholder places and
compare with the annotated non-doorway, non-``UN`` rooms.

Measured on all 74 sequences (Stockholm + Saarbrücken): the annotated rooms are **not** all
separated by ``DW`` places -- many open passages (corridor -> printer area, corridor -> kitchen, ...)
join two annotated rooms by a direct edge -- so the rooms found equal the annotated rooms for
366 of 604 annotated rooms (60.6 %; Stockholm 68.1 %, Saarbrücken 38.6 %); the found rooms are
unions of whole annotated rooms except where an annotated room is split (14 of 604, 2.3 %: annotated
rooms whose places are only linked through a doorway place).  The annotation also closes rooms where the place category changes:
cutting, in addition, the edges between places of different categories recovers 589 of 604
rooms (97.5 %).  The bounds below are set just under these figures.
"""

from __future__ import annotations

import pytest

from semgraph.topology.rooms import form_rooms

pytestmark = pytest.mark.realdata


def _compare(tm, cut_category_changes=False):
    g = tm.graph
    places = [n for n, d in g.nodes(data=True) if not d["placeholder"]]
    pg = g.subgraph(places)
    if cut_category_changes:
        pg = pg.copy()
        pg.remove_edges_from([(a, b) for a, b in pg.edges if tm.nodes[a].category != tm.nodes[b].category])
    doorway = {n: 1.0 for n in places if tm.nodes[n].category == "DW"}
    rm = form_rooms(pg, doorway)
    found = [r.places for r in rm.rooms.values()]
    annotated: dict[str, set[int]] = {}
    for n in places:
        rid = tm.node_room[n]
        cat = tm.room_category(rid)
        if cat in ("DW", "UN"):
            continue
        annotated.setdefault(rid, set()).add(n)
    exact = sum(1 for s in annotated.values() if frozenset(s) in set(found))
    split = sum(1 for s in annotated.values() if sum(1 for f in found if f & s) > 1)
    # Every doorway place is outside all rooms and attached to at least one room.
    assert set(doorway) == set(rm.doorway_places)
    assert not set(rm.assignment()) & set(doorway)
    return len(annotated), exact, split


def test_cold_room_formation_matches_annotation(shared_data):
    from semgraph.datasets.cold import list_sequences, load_topomap

    total = exact = split = 0
    per_building = {}
    for building in ("Stockholm", "Saarbrucken"):
        b_tot = b_exact = 0
        for seq in list_sequences(building):
            n, e, s = _compare(load_topomap(building, seq))
            total += n
            exact += e
            split += s
            b_tot += n
            b_exact += e
        per_building[building] = b_exact / b_tot
    print(f"COLD rooms: {exact}/{total} annotated rooms recovered exactly, {split} split; {per_building}")
    assert total > 500
    assert exact / total >= 0.55
    assert split / total <= 0.03
    # Stockholm's rooms are mostly closed by DW places (measured 0.681); Saarbrücken's are open-plan.
    assert per_building["Stockholm"] >= 0.65


def test_cold_single_sequence_exact_rooms(shared_data):
    """floor4_cloudy_a1: 8 of its 10 annotated rooms come out exactly; the other two (corridor and
    printer area ``4-PT-1``) are joined by a direct corridor edge without a doorway place."""
    from semgraph.datasets.cold import load_topomap

    tm = load_topomap("Stockholm", "floor4_cloudy_a1")
    n, e, s = _compare(tm)
    assert (n, e, s) == (10, 8, 0)


def test_cold_rooms_with_category_boundaries(shared_data):
    from semgraph.datasets.cold import list_sequences, load_topomap

    total = exact = 0
    for building in ("Stockholm", "Saarbrucken"):
        for seq in list_sequences(building):
            n, e, _ = _compare(load_topomap(building, seq), cut_category_changes=True)
            total += n
            exact += e
    assert exact / total >= 0.95
