"""Where ontologies are found: bundled package data (works from a wheel) and the user's own folders."""

from __future__ import annotations

import shutil

import pytest

from semgraph.config import ONTOLOGY_ENV, PACKAGE_DIR, bundled_ontology_dir, ontology_search_path
from semgraph.ontology import available_ontologies, load_ontology, ontology_path


def test_bundled_ontologies_are_package_data():
    folder = bundled_ontology_dir()
    # inside the package, so `pip install .` / a wheel carries them (pyproject: package-data data/**/*)
    assert folder.is_relative_to(PACKAGE_DIR)
    assert {"office", "home"} <= {p.stem for p in folder.glob("*.yaml")}
    assert ontology_path("office") == folder / "office.yaml"
    assert load_ontology("office").name == "office"


def test_user_folder_overrides_and_extends(tmp_path, monkeypatch):
    user = tmp_path / "my_ontologies"
    user.mkdir()
    text = (bundled_ontology_dir() / "home.yaml").read_text()
    (user / "flat.yaml").write_text(text.replace("name: home", "name: flat", 1))
    (user / "office.yaml").write_text(text.replace("name: home", "name: office", 1))
    monkeypatch.setenv(ONTOLOGY_ENV, str(user))
    assert ontology_search_path()[0] == user
    assert "flat" in available_ontologies() and "home" in available_ontologies()
    assert load_ontology("flat").name == "flat"
    # the user's office.yaml shadows the bundled one
    assert ontology_path("office") == user / "office.yaml"
    assert len(load_ontology("office").categories) == len(load_ontology("home").categories)


def test_missing_name_lists_available(monkeypatch, tmp_path):
    monkeypatch.setenv(ONTOLOGY_ENV, str(tmp_path / "absent"))
    with pytest.raises(FileNotFoundError, match=r"available: .*office"):
        load_ontology("no_such_ontology")


def test_path_argument_is_used_as_is(tmp_path):
    dst = tmp_path / "edited.yaml"
    shutil.copy(bundled_ontology_dir() / "office.yaml", dst)
    assert ontology_path(str(dst)) == dst
    assert load_ontology(dst).name == "office"
