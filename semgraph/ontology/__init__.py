"""Common-sense knowledge for the conceptual map: the YAML ontology (schema in ``semgraph/data/ontology/README.md``).

* :func:`load_ontology` / :func:`save_ontology` -- ``load_ontology("office")`` reads ``semgraph/data/ontology/office.yaml``;
* :class:`Ontology` -- categories, taxonomy, property tables, objects, connectivity, assertion model, with
  accessors returning numpy arrays in a fixed category / value order;
* :class:`OntologyError` -- invalid files (names the file, line and key path);
* :mod:`semgraph.ontology.learning` -- learn the tables from annotated maps (``semgraph learn-ontology``);
* :mod:`semgraph.ontology.cogx_import` -- build ``office.yaml`` / ``home.yaml`` from the CogX sources.
"""

from __future__ import annotations

from semgraph.ontology.loader import (
    available_ontologies,
    dump_ontology,
    load_ontology,
    ontology_from_dict,
    ontology_path,
    ontology_to_dict,
    save_ontology,
    validate_ontology,
)
from semgraph.ontology.schema import (
    AbstractCategory,
    AssertionModel,
    Category,
    Connectivity,
    Detector,
    ObjectRate,
    ObjectSpec,
    Ontology,
    OntologyError,
    PropertySpec,
    UnknownNameError,
    normalize_name,
)

__all__ = [
    "AbstractCategory",
    "AssertionModel",
    "Category",
    "Connectivity",
    "Detector",
    "ObjectRate",
    "ObjectSpec",
    "Ontology",
    "OntologyError",
    "PropertySpec",
    "UnknownNameError",
    "available_ontologies",
    "dump_ontology",
    "load_ontology",
    "normalize_name",
    "ontology_from_dict",
    "ontology_path",
    "ontology_to_dict",
    "save_ontology",
    "validate_ontology",
]
