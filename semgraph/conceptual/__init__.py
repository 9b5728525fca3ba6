"""The conceptual layer: the probabilistic conceptual map over a YAML ontology, its query API,
explanations, unexplored-space reasoning and the semantic-map JSON file.

>>> from semgraph.conceptual import ConceptualMap
>>> smap = ConceptualMap("office")
>>> smap.add_room("room1", places=["p1"])
>>> smap.set_place_property("p1", "size", {"medium": 1.0})
True
>>> round(float(sum(smap.category("room1").probabilities)), 6)
1.0
"""

from semgraph.chaingraph.distribution import Distribution, QueryError
from semgraph.conceptual.conceptual_map import (
    Assertion,
    ConceptualMap,
    HistoryEvent,
    ObjectObservation,
    Place,
    Placeholder,
    Room,
    load_map,
    map_from_dict,
)
from semgraph.conceptual.explain import EvidenceRow, Explanation
from semgraph.conceptual.mapfile import MapFormatError, save_map, to_spark_dsg
from semgraph.conceptual.query import evaluate as evaluate_query

__all__ = [
    "Assertion",
    "ConceptualMap",
    "Distribution",
    "EvidenceRow",
    "Explanation",
    "HistoryEvent",
    "MapFormatError",
    "ObjectObservation",
    "Place",
    "Placeholder",
    "QueryError",
    "Room",
    "evaluate_query",
    "load_map",
    "map_from_dict",
    "save_map",
    "to_spark_dsg",
]
