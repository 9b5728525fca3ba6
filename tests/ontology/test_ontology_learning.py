"""Learning ontology tables from annotated maps (semgraph.ontology.learning, `semgraph learn-ontology`)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from semgraph.cli import main
from semgraph.ontology import OntologyError, load_ontology, ontology_from_dict, save_ontology, validate_ontology
from semgraph.ontology import learning as L


def rect(w, h, x0=0.0, y0=0.0, angle_deg=0.0):
    pts = np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=float)
    a = math.radians(angle_deg)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    return pts @ rot.T + [x0, y0]


def tiny_map():
    rooms = {
        "c1": L.AnnotatedRoom("c1", "CORRIDOR", rect(10, 2), n_places=10, n_doorway_places=3),
        "c2": L.AnnotatedRoom("c2", "CORRIDOR", rect(8, 1.5, angle_deg=30), n_places=5, n_doorway_places=1),
        "o1": L.AnnotatedRoom("o1", "OFFICE", rect(4, 3), n_places=4, n_doorway_places=1),
        "o2": L.AnnotatedRoom("o2", "OFFICE", rect(3, 3), n_places=4, n_doorway_places=1),
        "k": L.AnnotatedRoom("k", "KITCHEN", rect(2, 2), n_places=3, n_doorway_places=1),
        "x": L.AnnotatedRoom("x", "STAIRS", rect(2, 1)),  # dropped by the category map below
    }
    edges = {frozenset(e) for e in [("c1", "o1"), ("c1", "o2"), ("c1", "k"), ("o1", "o2"), ("c1", "c2"), ("c2", "x")]}
    return L.AnnotatedMap("tiny", rooms, edges, source="hand-made")


CMAP = {"CORRIDOR": "hallway", "OFFICE": "office", "KITCHEN": "kitchen", "STAIRS": None}


def test_shape_size_rules():
    assert L.shape_of(rect(1, 2.5)) == "elongated"  # ratio 0.4 is elongated
    assert L.shape_of(rect(1.0, 2.4)) == "rectangular"
    assert L.shape_of(rect(4, 5)) == "square"  # ratio 0.8 is square
    assert L.shape_of(rect(3.9, 5)) == "rectangular"
    assert L.shape_of(rect(10, 2, angle_deg=37)) == "elongated"
    assert L.size_of(rect(1, 2.99)) == "small"
    assert L.size_of(rect(1, 3.0)) == "medium"
    assert L.size_of(rect(2, 4.99)) == "medium"
    assert L.size_of(rect(2, 5.0)) == "large"
    short, long_ = L.rectangle_dims(rect(3, 7, angle_deg=60))
    assert short == pytest.approx(3, abs=1e-4) and long_ == pytest.approx(7, abs=1e-4)
    # an L-shaped room: the fitted rectangle is its bounding box (4 x 4)
    ell = np.array([[0, 0], [4, 0], [4, 1], [1, 1], [1, 4], [0, 4]], dtype=float)
    assert L.shape_of(ell) == "square" and L.size_of(ell) == "medium"
    with pytest.raises(ValueError, match="at least 3 points"):
        L.shape_of([[0, 0], [1, 1]])
    with pytest.raises(ValueError, match="degenerate"):
        L.shape_of([[0, 0], [1, 1], [2, 2]])


def test_counts_exact():
    c = L.count_cooccurrences([tiny_map()], CMAP)
    assert c.categories == ["hallway", "kitchen", "office"]
    np.testing.assert_array_equal(c.connectivity, [[2, 1, 2], [1, 0, 0], [2, 0, 2]])
    np.testing.assert_array_equal(c.properties["shape"], [[2, 0, 0], [0, 0, 1], [0, 1, 1]])
    np.testing.assert_array_equal(c.properties["size"], [[0, 0, 2], [1, 0, 0], [0, 2, 0]])
    np.testing.assert_array_equal(c.properties["doorway"], [[4, 15], [1, 3], [2, 8]])
    np.testing.assert_array_equal(c.rooms, [2, 1, 2])


def test_learned_tables_exact_and_normalised():
    o = L.learn_ontology([tiny_map()], CMAP, name="tiny", connectivity_model="joint", connectivity_alpha=1.0)
    assert o.category_names == ["hallway", "kitchen", "office"]
    phi = o.connectivity_matrix()
    np.testing.assert_allclose(phi, np.array([[3, 2, 3], [2, 1, 1], [3, 1, 3]]) / 19, rtol=1e-5)
    assert phi.sum() == pytest.approx(1.0, abs=1e-5)
    assert o.connectivity.default == pytest.approx(1 / 19, rel=1e-5)
    np.testing.assert_allclose(o.property_table("shape"), [[3 / 5, 1 / 5, 1 / 5], [1 / 4, 1 / 4, 2 / 4], [1 / 5, 2 / 5, 2 / 5]], rtol=1e-5)
    np.testing.assert_allclose(o.property_table("size"), [[1 / 5, 1 / 5, 3 / 5], [2 / 4, 1 / 4, 1 / 4], [1 / 5, 3 / 5, 1 / 5]], rtol=1e-5)
    np.testing.assert_allclose(o.property_table("doorway"), [[5 / 21, 16 / 21], [2 / 6, 4 / 6], [3 / 12, 9 / 12]], rtol=1e-5)
    np.testing.assert_allclose(o.property_default("shape"), [3 / 8, 2 / 8, 3 / 8], rtol=1e-5)
    np.testing.assert_allclose(o.category_prior(), [3 / 8, 2 / 8, 3 / 8], rtol=1e-5)
    for p in ("shape", "size", "doorway"):
        np.testing.assert_allclose(o.property_table(p).sum(axis=1), 1.0)
        for row in o.properties[p].given_category.values():
            assert sum(row.values()) == pytest.approx(1.0, abs=1e-9)
    assert o.provenance["rooms_per_category"] == {"hallway": 2, "kitchen": 1, "office": 2}
    assert o.provenance["adjacent_pairs"] == 5
    # alpha = 2 changes the smoothing exactly
    o2 = L.learn_ontology([tiny_map()], CMAP, alpha=2.0, properties=("shape",))
    np.testing.assert_allclose(o2.property_table("shape")[1], [2 / 7, 2 / 7, 3 / 7], rtol=1e-5)
    assert set(o2.properties) == {"shape"}


def test_native_labels_and_fixed_categories():
    o = L.learn_ontology([tiny_map()])
    assert o.category_names == ["corridor", "kitchen", "office", "stairs"]
    assert o.resolve_category("CORRIDOR") == ["corridor"]
    o2 = L.learn_ontology([tiny_map()], CMAP, categories=["office", "hallway", "kitchen", "bathroom"])
    assert o2.category_names == ["office", "hallway", "kitchen", "bathroom"]
    # bathroom never observed: its property rows fall back to the default, its prior is alpha / total
    np.testing.assert_allclose(o2.property_table("shape")[3], o2.property_default("shape"))
    assert o2.category_prior()[3] == pytest.approx(1 / 9, rel=1e-5)


def test_base_ontology_keeps_objects():
    base = load_ontology("office")
    m = tiny_map()
    cmap = {"CORRIDOR": "hallway", "OFFICE": "single_office", "KITCHEN": "kitchen"}
    o = L.learn_ontology([m], cmap, base=base, properties=("shape",), name="office-tiny")
    assert o.category_names == base.category_names
    assert set(o.objects) == set(base.objects) and o.detector("book") == base.detector("book")
    np.testing.assert_allclose(o.property_table("appearance"), base.property_table("appearance"))
    assert not np.allclose(o.property_table("shape"), base.property_table("shape"))
    assert o.provenance["base"] == "office"


def test_learning_errors():
    with pytest.raises(ValueError, match="no annotated maps"):
        L.learn_ontology([])
    with pytest.raises(ValueError, match="alpha"):
        L.learn_ontology([tiny_map()], alpha=0)
    with pytest.raises(ValueError, match="cannot learn property 'colour'"):
        L.learn_ontology([tiny_map()], properties=("colour",))
    with pytest.raises(ValueError, match="no room of the maps"):
        L.learn_ontology([tiny_map()], {"GARAGE": "garage"})
    with pytest.raises(ValueError, match="must join two distinct rooms"):
        L.AnnotatedMap("bad", {"a": L.AnnotatedRoom("a", "X")}, {frozenset(("a", "zz"))})


def test_learned_yaml_is_valid(tmp_path):
    o = L.learn_ontology([tiny_map()], CMAP)
    p = save_ontology(o, tmp_path / "learned.yaml")
    again = load_ontology(p)
    assert again == o
    ontology_from_dict(yaml.safe_load(p.read_text()))


@pytest.mark.realdata
def test_real_cold_stockholm(data_path, tmp_path):
    data_path("cold", "cold-groundtruth", "Stockholm")
    maps = L.annotated_maps_from_cold("Stockholm", [4, 5, 7])
    assert [len(m.rooms) for m in maps] == [10, 11, 14]  # ground-truth rooms without doorways
    o = L.learn_ontology(maps, name="cold")
    out = save_ontology(o, tmp_path / "cold.yaml")
    learned = load_ontology(out)  # passes the validator
    assert "corridor" in learned.category_names and "kitchen" in learned.category_names
    for p in ("shape", "size", "doorway"):
        np.testing.assert_allclose(learned.property_table(p).sum(axis=1), 1.0)
    corridor = learned.category_names.index("corridor")
    assert learned.property_table("shape")[corridor].argmax() == 0  # corridors are elongated
    assert learned.property_table("doorway")[corridor, 0] > learned.property_default("doorway")[0]
    phi = learned.connectivity_matrix()
    # exp(PMI): corridors are the hub, so offices are favoured next to a corridor and not next to
    # each other; the pair is not a probability (no prior inside)
    office = learned.category_names.index("one_person_office")
    # office-office was never seen adjacent, but same-category pairs are neutral (rooms mapped in pieces)
    assert phi[corridor, office] > 1.0 == phi[office, office]
    assert learned.provenance["connectivity"]["model"] == "pmi"


@pytest.mark.realdata
def test_real_cli_cold_and_floorplans(data_path, tmp_path, capsys):
    data_path("cold")
    data_path("floorplans", "OFFICE")
    out = tmp_path / "cold.yaml"
    assert main(["learn-ontology", "--cold", "Stockholm", "--floors", "4", "5", "7", "-o", str(out)]) == 0
    assert "learned 15 categories from 3 maps" in capsys.readouterr().out
    load_ontology(out)
    out2 = tmp_path / "fp.yaml"
    assert main(["learn-ontology", "--floorplans", "OFFICE", "-o", str(out2)]) == 0
    fp = load_ontology(out2)
    assert "corridor" in fp.category_names and fp.provenance["rooms_per_category"]["office"] == 146
    out3 = tmp_path / "office.yaml"
    assert main(["learn-ontology", "--cold", "Stockholm", "--floorplans", "OFFICE", "--categories", "office",
                 "-o", str(out3)]) == 0
    off = load_ontology(out3)
    assert off.category_names == load_ontology("office").category_names and "computer" in off.objects
    assert off.provenance["connectivity"]["unscored_rooms"] == "pass-through"
    out4 = tmp_path / "office-drop.yaml"
    assert main(["learn-ontology", "--cold", "Stockholm", "--floors", "4", "5", "7", "--categories", "office",
                 "--unscored-rooms", "drop", "-o", str(out4)]) == 0
    assert load_ontology(out4).provenance["connectivity"]["unscored_rooms"] == "drop"


def test_alpha_across_buildings_flattens_a_table_the_other_buildings_contradict():
    home = tiny_map()
    rooms = dict(home.rooms)
    # elsewhere offices open on kitchens, which the home building never shows
    away = L.AnnotatedMap("away", rooms, {frozenset(e) for e in [("c1", "o1"), ("o1", "k"), ("o2", "k"), ("c1", "c2")]})
    cats = ["hallway", "kitchen", "office"]
    best, scores = L.select_connectivity_alpha_across_buildings([home], [away], CMAP, CMAP, cats)
    assert set(scores) == set(L.CROSS_BUILDING_ALPHA_GRID) and all(np.isfinite(list(scores.values())))
    assert best > 0.01 and scores[best] == max(scores.values())
    # the same building held out: the sharpest table wins, as leave-one-floor-out would say
    same, _ = L.select_connectivity_alpha_across_buildings([home], [tiny_map()], CMAP, CMAP, cats)
    assert same == 0.01
    # a direct computation of one score: mean over buildings of the held-out log-likelihood
    train = L.count_cooccurrences([home], CMAP, cats, ())
    prior = (train.rooms + 1) / (train.rooms + 1).sum()
    test = L.count_cooccurrences([away], CMAP, cats, ())
    assert scores[1.0] == pytest.approx(L.connectivity_heldout_loglik(train, test, prior, alpha=1.0, neutral=[0, 1, 2]))
    with pytest.raises(ValueError, match="at least one map of another building"):
        L.select_connectivity_alpha_across_buildings([home], [], CMAP, CMAP, cats)
    lonely = L.AnnotatedMap("lonely", {"o1": rooms["o1"]}, set())
    with pytest.raises(ValueError, match="no map of the other buildings has an adjacent pair"):
        L.select_connectivity_alpha_across_buildings([home], [lonely], CMAP, CMAP, cats)


@pytest.mark.realdata
def test_real_connectivity_alpha_on_other_buildings_is_flatter_than_leave_one_floor_out(data_path):
    """Stockholm 4/5/7 -> the OFFICE floor plans (15 buildings, none of them COLD): leave-one-floor-out
    picks the sharpest table (the floors repeat one another); the other buildings want a flat one, and with
    it the links predict their neighbours better than the category prior alone does."""
    data_path("cold")
    data_path("floorplans", "OFFICE")
    from semgraph.datasets.floorplans import list_floorplans, load_floorplan

    maps = L.annotated_maps_from_cold("Stockholm", floors=["floor4", "floor5", "floor7"])
    others = [L.annotated_map_from_floorplan(load_floorplan(p)) for p in list_floorplans("OFFICE")]
    cats = load_ontology("office").category_names
    floors_alpha, _ = L.select_connectivity_alpha(maps, L.COLD_TO_OFFICE, cats)
    alpha, scores = L.select_connectivity_alpha_across_buildings(maps, others, L.COLD_TO_OFFICE, L.FLOORPLAN_TO_OFFICE, cats)
    assert floors_alpha <= 0.03 and alpha >= 1.0
    assert scores[alpha] > scores[floors_alpha] + 0.05


@pytest.mark.realdata
def test_real_stockholm_anterooms_reach_the_corridor_through_the_printer_area(data_path):
    """COLD Stockholm: every anteroom is entered from the printer area (no category), which opens on the
    corridor; passed through, the anteroom-corridor adjacency is counted on each floor."""
    data_path("cold")
    maps = L.annotated_maps_from_cold("Stockholm", floors=["floor4", "floor5", "floor7"])
    cats = load_ontology("office").category_names
    i, j = cats.index("anteroom"), cats.index("hallway")
    through = L.count_cooccurrences(maps, L.COLD_TO_OFFICE, cats, ())
    dropped = L.count_cooccurrences(maps, L.COLD_TO_OFFICE, cats, (), unscored_rooms="drop")
    assert dropped.connectivity[i, j] == 0 and through.connectivity[i, j] == 3
    assert np.all(through.connectivity >= dropped.connectivity)


def test_cli_errors(tmp_path, capsys):
    assert main(["learn-ontology", "-o", str(tmp_path / "x.yaml")]) == 2
    assert "give --cold BUILDING and/or --floorplans TYPE" in capsys.readouterr().err
    assert main(["learn-ontology", "--floors", "4", "-o", str(tmp_path / "x.yaml")]) == 2
    assert "--floors needs --cold" in capsys.readouterr().err
    assert main(["learn-ontology", "--cold", "Freiburgg", "-o", str(tmp_path / "x.yaml")]) == 2
    assert "unknown COLD building" in capsys.readouterr().err


def test_invalid_learned_ontology_is_caught():
    o = L.learn_ontology([tiny_map()], CMAP)
    o.properties["shape"].given_category["hallway"]["square"] = 0.9
    with pytest.raises(OntologyError, match="hallway: probabilities sum to"):
        validate_ontology(o)


def test_annotated_map_from_floorplan():
    from pathlib import Path

    from semgraph.datasets.floorplans import FloorPlan, Portal, Space

    def space(sid, label, poly):
        poly = np.asarray(poly, float)
        return Space(sid, "R", label, poly.mean(axis=0), poly, (0, 0, 0, 0))

    plan = FloorPlan(
        Path("tiny.xml"), "b", "tiny", "OFFICE", 0.05,
        {
            "c": space("c", "CORRIDOR", rect(10, 2)),
            "o": space("o", "OFFICE", rect(4, 3)),
            "z": space("z", "CLOSET", [[0, 0], [0, 0], [0, 0]]),  # degenerate: no outline
        },
        [Portal("c", "o"), Portal("c", "o"), Portal("c", "z")],
    )
    m = L.annotated_map_from_floorplan(plan)
    assert set(m.rooms) == {"c", "o", "z"} and m.rooms["z"].polygon is None
    assert m.edges == {frozenset(("c", "o")), frozenset(("c", "z"))}
    o = L.learn_ontology([m], {"CORRIDOR": "hallway", "OFFICE": "single_office", "CLOSET": "closet"})
    assert o.provenance["rooms_per_category"] == {"closet": 1, "hallway": 1, "single_office": 1}
    np.testing.assert_allclose(o.property_table("shape")[o.category_index("closet")], o.property_default("shape"))
    assert L.FLOORPLAN_TO_OFFICE["SHARED OFFICE"] == "double_office" and L.COLD_TO_OFFICE["PRO"] == "professors_office"


def hub_map():
    """An anteroom and a lab reached from the corridor through an uncategorised printer area (two
    pieces: pt1 - pt2), as on COLD Stockholm; the bathroom is behind the anteroom."""
    names = {"cr": "CORRIDOR", "at": "ANTEROOM", "ba": "BATH", "lab": "LAB", "pt1": "PRINTER", "pt2": "PRINTER",
             "ev": "ELEVATOR"}
    rooms = {k: L.AnnotatedRoom(k, v) for k, v in names.items()}
    edges = [("cr", "pt1"), ("pt1", "pt2"), ("pt2", "at"), ("pt2", "lab"), ("at", "ba"), ("cr", "lab"), ("ev", "cr")]
    return L.AnnotatedMap("hub", rooms, {frozenset(e) for e in edges})


HUB_CMAP = {"CORRIDOR": "hallway", "ANTEROOM": "anteroom", "BATH": "bathroom", "LAB": "robot_lab",
            "PRINTER": None, "ELEVATOR": None}


def test_uncategorised_rooms_are_passed_through():
    m = hub_map()
    cats = {rid: HUB_CMAP[r.category] for rid, r in m.rooms.items()}
    through = {tuple(sorted(e)) for e in L.category_edges(m, cats)}
    # the group pt1-pt2 joins cr, at and lab pairwise; cr-lab (also direct) once; the elevator (one neighbour) adds nothing
    assert through == {("at", "ba"), ("cr", "lab"), ("at", "cr"), ("at", "lab")}
    assert {tuple(sorted(e)) for e in L.category_edges(m, cats, unscored="drop")} == {("at", "ba"), ("cr", "lab")}
    c = L.count_cooccurrences([m], HUB_CMAP)
    i = {k: c.categories.index(k) for k in c.categories}
    assert c.connectivity[i["anteroom"], i["hallway"]] == 1 and c.connectivity[i["hallway"], i["robot_lab"]] == 1
    old = L.count_cooccurrences([m], HUB_CMAP, unscored_rooms="drop")
    assert old.connectivity[i["anteroom"], i["hallway"]] == 0 and old.connectivity.sum() == 4
    assert c.connectivity.sum() == 8
    # a room whose category is outside the requested list is passed through as well
    sub = L.count_cooccurrences([m], HUB_CMAP, categories=["anteroom", "hallway", "robot_lab"])
    assert sub.connectivity.sum() == 6          # at-cr, at-lab, cr-lab; the bathroom not counted
    with pytest.raises(ValueError, match="unscored rooms must be one of"):
        L.count_cooccurrences([m], HUB_CMAP, unscored_rooms="merge")
    o = L.learn_ontology([m, m], HUB_CMAP, name="hub", unscored_rooms="drop")
    assert o.provenance["connectivity"]["unscored_rooms"] == "drop"


def test_pmi_connectivity_against_a_direct_computation():
    c = L.count_cooccurrences([tiny_map()], CMAP)
    N = c.connectivity  # [[2, 1, 2], [1, 0, 0], [2, 0, 2]]
    a = 0.1
    phi = L.connectivity_table(N, alpha=a)
    total = N.sum() + 9 * a
    J = lambda i, j: (N[i, j] + a) / total  # noqa: E731
    m = [sum(J(i, j) for j in range(3)) for i in range(3)]
    for i in range(3):
        for j in range(3):
            assert phi[i, j] == pytest.approx(J(i, j) / (m[i] * m[j]))
    np.testing.assert_allclose(phi, phi.T)
    # hallway-hallway neutral: never below 1; other entries unchanged
    neutral = L.connectivity_table(N, alpha=a, neutral=[0])
    assert neutral[0, 0] == pytest.approx(max(1.0, phi[0, 0]))
    np.testing.assert_allclose(np.delete(neutral.ravel(), 0), np.delete(phi.ravel(), 0))
    # a category never seen at an edge carries no information
    N2 = np.zeros((4, 4))
    N2[:3, :3] = N
    assert np.all(L.connectivity_table(N2, alpha=a)[3] == 1.0)
    with pytest.raises(ValueError, match="symmetric"):
        L.connectivity_table(np.array([[0, 1], [0, 0]]))
    with pytest.raises(ValueError, match="pseudo-count"):
        L.connectivity_table(N, alpha=0)


def test_learned_pmi_written_with_provenance_and_alpha_selected_leave_one_out():
    o = L.learn_ontology([tiny_map()], CMAP, name="tiny", connectivity_alpha=0.3)
    prov = o.provenance["connectivity"]
    assert prov == {"model": "pmi", "alpha": 0.3, "neutral_pairs": "every same-category pair",
                    "unscored_rooms": "pass-through"}
    c = L.count_cooccurrences([tiny_map()], CMAP)
    np.testing.assert_allclose(o.connectivity_matrix(),
                               L.connectivity_table(c.connectivity, alpha=0.3, neutral=[0]), rtol=1e-5)
    best, scores = L.select_connectivity_alpha([tiny_map(), tiny_map()], CMAP, grid=(0.01, 1.0, 100.0))
    # the held-out map is the same as the training one: the sharpest table predicts it best
    assert best == 0.01 and scores[0.01] > scores[1.0] > scores[100.0]
    with pytest.raises(ValueError, match="at least two"):
        L.select_connectivity_alpha([tiny_map()], CMAP)
