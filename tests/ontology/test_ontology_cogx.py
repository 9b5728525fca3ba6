"""office.yaml / home.yaml agree with their sources (semgraph.ontology.cogx_import)."""

from __future__ import annotations

import numpy as np
import pytest

from semgraph.datasets import DatasetFormatError
from semgraph.ontology import cogx_import as ci
from semgraph.ontology import load_ontology


@pytest.fixture(scope="module")
def xml(data_path):
    return ci.parse_semmap_xml(data_path("cogx", ci.SEMMAP_XML))


@pytest.fixture(scope="module")
def office():
    return load_ontology("office")


@pytest.mark.realdata
def test_parse_semmap_xml(xml):
    assert sorted(xml["categories"]) == sorted(ci.COGX_TO_OFFICE)
    assert xml["connectivity_default"] == 0.1 and xml["object_existence_default"] == 0.1
    assert xml["connectivity"][("hallway", "singleoffice")] == 1.0
    assert xml["shape"]["hallway"] == {"elongated": 0.6, "rectangular": 0.3, "square": 0.1}
    assert xml["object_models"] == {"book": (0.9, 0.7)}
    assert xml["default_detector"] == (0.8, 0.8)


@pytest.mark.realdata
@pytest.mark.parametrize("prop", ["shape", "size", "appearance"])
def test_office_property_tables_match_xml(xml, office, prop):
    vm = ci.COGX_APPEARANCE if prop == "appearance" else {}
    spec = office.properties[prop]
    assert spec.default == {vm.get(v, v): p for v, p in xml["defaults"][prop].items()}
    for cx, c in ci.COGX_TO_OFFICE.items():
        assert spec.given_category[c] == {vm.get(v, v): p for v, p in xml[prop][cx].items()}, c
    # the accessor's table is the row-normalised source table in the fixed category order
    table = office.property_table(prop)
    for i, c in enumerate(office.category_names):
        cx = next(k for k, v in ci.COGX_TO_OFFICE.items() if v == c)
        src = np.array([xml[prop][cx][next(k for k in xml[prop][cx] if vm.get(k, k) == v)] for v in spec.values])
        np.testing.assert_allclose(table[i], src / src.sum())


@pytest.mark.realdata
def test_office_connectivity_matches_xml(xml, office):
    m = office.connectivity_matrix()
    names = office.category_names
    inv = {v: k for k, v in ci.COGX_TO_OFFICE.items()}
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            expected = xml["connectivity"].get((inv[a], inv[b]), xml["connectivity"].get((inv[b], inv[a]), xml["connectivity_default"]))
            assert m[i, j] == expected, (a, b)
    assert office.connectivity.default == xml["connectivity_default"]


@pytest.mark.realdata
def test_office_objects_match_sources(xml, office, data_path):
    assert office.object_defaults_rate.p == xml["object_existence_default"]
    d = office.object_defaults_detector
    assert (d.true_positive, d.true_negative) == xml["default_detector"]
    book = office.detector("book")
    assert (book.true_positive, book.true_negative) == xml["object_models"]["book"]
    cooc = {(s, o): v for s, _p, o, v in ci.parse_nt(data_path("cogx", ci.COOC_NT))}
    objloc = {(s, o): v for s, _p, o, v in ci.parse_nt(data_path("cogx", ci.OBJLOC_NT))}
    cereal = office.objects["cereal_box"].given_category
    assert cereal["kitchen"].p == cooc[("cereal_box", "kitchen")] == 0.7
    assert cereal["bathroom"].p == objloc[("cereal_box", "bathroom")]
    assert cereal["office"].p == objloc[("cereal_box", "office")]
    assert cereal["conference_hall"].p == objloc[("cereal_box", "lecture_hall")]
    # the λ = -ln(1 - p) conversion
    k = office.category_names.index("kitchen")
    assert office.object_rate("cereal_box")[k] == pytest.approx(-np.log(0.3))


@pytest.mark.realdata
def test_bundled_files_are_what_the_importer_builds(shared_data):
    assert ci.build_office_ontology(shared_data) == load_ontology("office")
    assert ci.build_home_ontology(shared_data) == load_ontology("home")


@pytest.mark.realdata
def test_write_bundled(shared_data, tmp_path):
    paths = ci.write_bundled_ontologies(tmp_path, shared_data)
    assert [p.name for p in paths] == ["office.yaml", "home.yaml"]
    assert load_ontology(paths[0]) == load_ontology("office")


@pytest.mark.realdata
def test_office_priors_from_cold(office):
    prov = office.provenance["sources"]["cold_stockholm"]["rooms_per_category"]
    counts = np.array([prov[c] for c in office.category_names], dtype=float)
    np.testing.assert_allclose(office.category_prior(), (counts + 1) / (counts + 1).sum(), rtol=1e-5)


def test_parse_nt_errors(tmp_path):
    p = tmp_path / "x.nt"
    p.write_text('<http://a/#cup> <http://a/#in> <http://a/#kitchen> "0.5"^^<xsd:float> .\nnot a triple\n')
    with pytest.raises(DatasetFormatError, match=r"x.nt:2: not an N-Triples statement"):
        ci.parse_nt(p)
    p.write_text('<http://a/#cup> <http://a/#in> <http://a/#kitchen> "0.5"^^<xsd:float>\n'
                 "<http://a#Mug> <http://a#typicalObjectInRoom> <http://a#Kitchen> .\n")
    assert ci.parse_nt(p) == [("cup", "in", "kitchen", 0.5), ("Mug", "typicalObjectInRoom", "Kitchen", None)]


def test_parse_semmap_errors(tmp_path):
    p = tmp_path / "k.xml"
    p.write_text("<default><room_category_connectivity/></default>")
    with pytest.raises(DatasetFormatError, match="missing <default_room_category_connectivity_potential>"):
        ci.parse_semmap_xml(p)
    p.write_text("<default><oops></default>")
    with pytest.raises(DatasetFormatError, match="invalid XML"):
        ci.parse_semmap_xml(p)
