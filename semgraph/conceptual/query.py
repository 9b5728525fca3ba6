"""The textual query language of the semantic map.

Grammar (whitespace is free; names are room / place / placeholder ids, categories, objects and
property values of the map's ontology; synonyms are accepted for categories and objects)::

    P(CATEGORY | ROOM)                 -> float   P(room's category = CATEGORY); an abstract class
                                                  ("office") sums its concrete categories
    P(ROOM)                            -> Distribution over categories
    P(ROOM = CATEGORY [| CONDITIONS])  -> float   (also ROOM.category = CATEGORY)
    P(ROOM.PROPERTY [= VALUE] ...)     -> Distribution / float  (room-level property)
    P(OBJECT in ROOM [| CONDITIONS])   -> float   P(at least one OBJECT in ROOM)
    E(OBJECT in ROOM [| CONDITIONS])   -> float   expected number of OBJECT in ROOM
    P(PLACEHOLDER leads_to CATEGORY)   -> float   P(placeholder leads to a room of CATEGORY)
    MAP                                -> {room: most probable category}

    CONDITIONS := CONDITION ("," CONDITION)*
    CONDITION  := ROOM = CATEGORY | ROOM.OBJECT = COUNT | ROOM.PROPERTY = VALUE

Conditions are *what-if* evidence: the answer is computed on a read-only view of the map
(:meth:`~semgraph.conceptual.ConceptualMap.given`, warm-started from the map's messages); the map
itself is left unchanged. Two conditions giving one variable different values are an error. Unknown names raise :class:`~semgraph.chaingraph.distribution.QueryError` listing
the closest matches.
"""

from __future__ import annotations

import re

from semgraph.chaingraph.distribution import Distribution, QueryError, did_you_mean
from semgraph.ontology import OntologyError

_CALL = re.compile(r"^\s*(?P<fn>[PE])\s*\((?P<body>.*)\)\s*$", re.S)


def _split_conditions(body: str) -> tuple[str, list[tuple[str, str]]]:
    if "|" in body:
        target, cond = body.split("|", 1)
    else:
        target, cond = body, ""
    conds = []
    for part in [c for c in cond.split(",") if c.strip()]:
        if "=" not in part:
            conds.append((part.strip(), ""))
        else:
            k, v = part.split("=", 1)
            conds.append((k.strip(), v.strip()))
    return target.strip(), conds


def _count(text: str) -> int:
    """An object count written in a query (a whole number >= 0)."""
    try:
        n = int(str(text).strip())
    except ValueError:
        raise QueryError(f"object count must be a whole number >= 0, got {text!r}") from None
    if n < 0:
        raise QueryError(f"object count must be a whole number >= 0, got {text!r}")
    return n


def _categories(cmap, name: str) -> list[str]:
    """The concrete categories a name, label, synonym or abstract class ("office") stands for."""

    try:
        return list(cmap.ontology.resolve_category(name))
    except OntologyError:
        raise did_you_mean("category", name, cmap.categories) from None


def evaluate(cmap, text: str):
    """Evaluate a query string against a :class:`~semgraph.conceptual.ConceptualMap`.

    Raises :class:`QueryError` for malformed queries and unknown names (the ontology's unknown-name
    errors, e.g. a property value, are re-raised as :class:`QueryError` with the same message).
    """

    try:
        return _evaluate(cmap, text)
    except OntologyError as exc:
        raise QueryError(str(exc)) from exc


def _evaluate(cmap, text: str):
    if not isinstance(text, str) or not text.strip():
        raise QueryError("empty query; e.g. 'P(kitchen | room3)'")
    if text.strip().upper() in ("MAP", "MAP()"):
        return cmap.map_labels()
    m = _CALL.match(text)
    if not m:
        raise QueryError(f"cannot parse query {text!r}; expected P(...), E(...) or MAP, e.g. 'P(kitchen | room3)'")
    fn, body = m.group("fn"), m.group("body")
    target, conds = _split_conditions(body)
    if not target:
        raise QueryError(f"query {text!r} has nothing to ask about")
    # P(CATEGORY | ROOM): a bare name before "|" that is not a room, with one bare room condition
    words = [w.lower() for w in target.split()]
    if (fn == "P" and len(conds) == 1 and conds[0][1] == "" and target not in cmap.rooms
            and "=" not in target and "." not in target and not {"in", "leads_to", "->"} & set(words)):
        room = conds[0][0]
        cmap._room(room)
        dist = cmap.category(room)
        return float(sum(dist[c] for c in _categories(cmap, target)))
    bad = [k for k, v in conds if v == ""]
    if bad:
        raise QueryError(f"condition {bad[0]!r} needs a value, e.g. 'room3 = kitchen' or 'room3.computer = 1'")
    target_map = cmap.given(conds) if conds else cmap
    # OBJECT in ROOM (object names may contain spaces: "cereal box in room2")
    m_in = re.match(r"^(?P<obj>.+?)\s+in\s+(?P<room>\S+)$", target)
    if m_in and "=" not in target:
        obj = cmap.resolve_object(m_in.group("obj").strip())
        room = m_in.group("room")
        cmap._room(room)
        return target_map.expected_count(room, obj) if fn == "E" else target_map.object_presence(room, obj)
    if fn == "E":
        raise QueryError(f"E(...) asks for an expected count: 'E(OBJECT in ROOM)', got {target!r}")
    # PLACEHOLDER leads_to CATEGORY (category names may contain spaces)
    m_ph = re.match(r"^(?P<ph>\S+)\s+(?:leads_to|leadsto|->)\s+(?P<cat>.+)$", target)
    if m_ph:
        ph, cat = m_ph.group("ph"), cmap.resolve_category(m_ph.group("cat").strip())
        return target_map.placeholder_categories(ph)[cat]
    tokens = target.split()
    # ROOM = CATEGORY  /  ROOM.PROPERTY = VALUE
    if "=" in target:
        lhs, rhs = (s.strip() for s in target.split("=", 1))
        if "." in lhs:
            room, attr = lhs.split(".", 1)
            cmap._room(room)
            if attr == "category":
                dist = target_map.category(room)
                return float(sum(dist[c] for c in _categories(cmap, rhs)))
            try:
                obj = cmap.resolve_object(attr)
            except QueryError:
                obj = None
            if obj is not None:
                n = _count(rhs)
                dist = target_map.object_count(room, obj)
                return float(dist.probabilities[min(n, cmap.max_count)])
            dist = target_map.room_property(room, attr)
            prop = cmap._property_name(attr)
            return float(dist.probabilities[cmap.ontology.value_index(prop, rhs)])
        cmap._room(lhs)
        dist = target_map.category(lhs)
        return float(sum(dist[c] for c in _categories(cmap, rhs)))
    if len(tokens) != 1 and "=" not in target:
        raise QueryError(f"cannot parse {target!r}; see the grammar in semgraph.conceptual.query")
    name = tokens[0]
    if "." in name:
        room, attr = name.split(".", 1)
        cmap._room(room)
        if attr == "category":
            return target_map.category(room)
        try:
            obj = cmap.resolve_object(attr)
        except QueryError:
            obj = None
        if obj is not None:
            return target_map.object_count(room, obj)
        return target_map.room_property(room, attr)
    if name in cmap.rooms:
        return target_map.category(name)
    raise did_you_mean("room", name, cmap.rooms)


def format_answer(answer) -> str:
    """Human-readable rendering of a query answer (CLI output)."""
    if isinstance(answer, Distribution):
        return "\n".join(f"{v:24s} {p:.4f}" for v, p in sorted(answer.as_dict().items(), key=lambda kv: -kv[1]))
    if isinstance(answer, dict):
        return "\n".join(f"{k:16s} {v}" for k, v in answer.items())
    return f"{float(answer):.6g}"


def answer_to_json(answer):
    if isinstance(answer, Distribution):
        return {"variable": answer.variable, "distribution": answer.as_dict(), "map": answer.map(),
                "entropy": answer.entropy()}
    if isinstance(answer, dict):
        return {"map_labels": answer}
    return {"value": float(answer)}
