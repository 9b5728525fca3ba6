"""The ontology data model: room categories with a taxonomy, place properties, objects, connectivity and
the human-assertion model (the schema is documented in ``semgraph/data/ontology/README.md``).

All table accessors return numpy arrays in a fixed order: categories in :attr:`Ontology.categories`
order (the order of the ``categories`` mapping in the YAML file), property values in the order of the
property's ``values`` list.  Rows of probability tables are re-normalised to sum to exactly 1 (the file
may be off by the validation tolerance, e.g. ``0.33333`` x 3).

Lookup of a per-category entry (property row, object rate) for a category ``c``: the entry for ``c``
itself, else the entry of the nearest ancestor along ``is_a`` (breadth-first, in listed order), else the
table's ``default``.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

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
    "normalize_name",
]

#: Tolerance on probability sums (``|sum - 1| <= PROB_TOL``).
PROB_TOL = 0.01

SCHEMA_VERSION = 1


class OntologyError(ValueError):
    """An ontology file or object is invalid.

    ``str(err)`` reads ``"<file>:<line>: <key.path>: <what is wrong>"`` (file / line / key path when known).
    Attributes: ``path`` (file name or ``None``), ``key_path`` (tuple of keys), ``line`` (1-based or ``None``),
    ``reason``.
    """

    def __init__(self, reason: str, key_path: tuple = (), path: str | None = None, line: int | None = None):
        self.reason = reason
        self.key_path = tuple(key_path)
        self.path = path
        self.line = line
        super().__init__(self._format())

    def _format(self) -> str:
        parts = []
        if self.path:
            parts.append(f"{self.path}:{self.line}" if self.line else str(self.path))
        if self.key_path:
            parts.append(".".join(str(k) for k in self.key_path))
        parts.append(self.reason)
        return ": ".join(parts)

    def located(self, path: str | None, line: int | None) -> OntologyError:
        """A copy of this error with the file and line filled in."""
        err = type(self).__new__(type(self))
        OntologyError.__init__(err, self.reason, self.key_path, path, line)
        return err


class UnknownNameError(OntologyError, KeyError):
    """A category / property / value / object name is not in the ontology; the message lists close matches."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return self._format()


def normalize_name(name: str) -> str:
    """Canonical form used to match names and synonyms: lower case, apostrophes dropped, runs of spaces,
    hyphens and underscores -> one underscore (``"Professor's office"`` -> ``"professors_office"``)."""
    s = str(name).strip().lower().replace("'", "").replace("\u2019", "")
    return re.sub(r"[\s\-_]+", "_", s).strip("_")


def _unknown(kind: str, name: str, choices, key_path=()) -> UnknownNameError:
    choices = list(choices)
    close = difflib.get_close_matches(normalize_name(name), [normalize_name(c) for c in choices], n=3, cutoff=0.6)
    back = {normalize_name(c): c for c in choices}
    hint = f" -- did you mean {', '.join(repr(back[c]) for c in close)}?" if close else ""
    return UnknownNameError(f"no {kind} {name!r}{hint}", key_path)


# --------------------------------------------------------------------------------------------------
# data classes


@dataclass
class Category:
    """A concrete room category (a value of the room-category variable)."""

    name: str
    label: str | None = None
    is_a: list[str] = field(default_factory=list)
    synonyms: list[str] = field(default_factory=list)
    prior: float | None = None
    description: str | None = None


@dataclass
class AbstractCategory:
    """A taxonomy-only class (e.g. ``office`` above ``single_office``); not a value of the category variable."""

    name: str
    label: str | None = None
    is_a: list[str] = field(default_factory=list)
    synonyms: list[str] = field(default_factory=list)
    description: str | None = None


@dataclass
class PropertySpec:
    """A place property: ``values`` (ordered), ``default`` p(value) for categories without a row, and
    ``given_category`` rows p(value | category) (keys: concrete or abstract categories)."""

    name: str
    values: list[str]
    default: dict[str, float]
    given_category: dict[str, dict[str, float]] = field(default_factory=dict)
    description: str | None = None


@dataclass
class ObjectRate:
    """Existence / count model of an object class in a room: exactly one of ``p`` (probability that at
    least one is present; Poisson with ``rate = -ln(1 - p)``), ``lam`` (Poisson rate: expected count) or
    ``counts`` (an explicit count distribution: ``counts[k]`` = P(exactly k objects), k = 0 .. K-1,
    summing to 1 -- e.g. learned per category, narrower than a Poisson when rooms hold one object per
    person)."""

    p: float | None = None
    lam: float | None = None
    counts: tuple[float, ...] | None = None

    @property
    def rate(self) -> float:
        """Expected count (the mean of ``counts`` when given)."""
        if self.counts is not None:
            return float(sum(k * q for k, q in enumerate(self.counts)))
        if self.lam is not None:
            return float(self.lam)
        assert self.p is not None
        return math.inf if self.p >= 1.0 else -math.log1p(-float(self.p))

    @property
    def probability(self) -> float:
        """P(at least one): ``1 - counts[0]``, else 1 - exp(-rate)."""
        if self.counts is not None:
            return float(1.0 - self.counts[0])
        if self.p is not None:
            return float(self.p)
        return -math.expm1(-float(self.lam))  # type: ignore[arg-type]

    def count_pmf(self, max_count: int) -> np.ndarray:
        """``(max_count + 1,)`` P(n) for n = 0 .. max_count, the last state meaning n >= max_count."""
        if self.counts is None:
            from semgraph.ontology.counts import poisson_count_table

            lam = self.rate
            if not math.isfinite(lam):
                raise ValueError(f"object rate {lam} has no count distribution")
            return poisson_count_table(np.array([lam]), max_count)[0]
        q = np.asarray(self.counts, dtype=float)
        out = np.zeros(max_count + 1)
        head = min(len(q), max_count)
        out[:head] = q[:head]
        out[max_count] += q[max_count:].sum()
        return out / out.sum()


@dataclass
class Detector:
    """Object-detector observation model: P(detected | present) and P(not detected | absent)."""

    true_positive: float
    true_negative: float

    @property
    def false_positive(self) -> float:
        return 1.0 - self.true_negative

    @property
    def false_negative(self) -> float:
        return 1.0 - self.true_positive


@dataclass
class ObjectSpec:
    """An object class: per-category existence models, a default, an optional detector (else the ontology's
    ``object_defaults.detector``), synonyms."""

    name: str
    default: ObjectRate | None = None
    given_category: dict[str, ObjectRate] = field(default_factory=dict)
    detector: Detector | None = None
    label: str | None = None
    synonyms: list[str] = field(default_factory=list)
    description: str | None = None


@dataclass
class Connectivity:
    """Room-connectivity potentials phi_rc(c1, c2) >= 0 (symmetric); ``default`` for unlisted pairs."""

    default: float
    given_category: dict[str, dict[str, float]] = field(default_factory=dict)
    description: str | None = None


@dataclass
class AssertionModel:
    """Human-assertion potential phi_ha: ``match`` on the asserted value(s), ``1 - match`` spread evenly over
    the others (0.8 / 0.2 in the paper)."""

    match: float = 0.8
    description: str | None = None


# --------------------------------------------------------------------------------------------------
# the ontology


@dataclass
class Ontology:
    """Common-sense knowledge for the conceptual map.  Build with :func:`semgraph.ontology.load_ontology`
    (validated) or directly and check it with :func:`semgraph.ontology.validate_ontology`.  Tables are cached on first access: after editing
    fields in place call :meth:`clear_cache`.  Equality compares the file data (:meth:`to_dict`)."""

    name: str
    categories: dict[str, Category]
    properties: dict[str, PropertySpec] = field(default_factory=dict)
    objects: dict[str, ObjectSpec] = field(default_factory=dict)
    connectivity: Connectivity | None = None
    assertions: AssertionModel | None = None
    abstract_categories: dict[str, AbstractCategory] = field(default_factory=dict)
    object_defaults_rate: ObjectRate | None = None
    object_defaults_detector: Detector | None = None
    provenance: dict[str, Any] = field(default_factory=dict)
    description: str | None = None
    schema_version: int = SCHEMA_VERSION

    def __post_init__(self) -> None:
        self._cache: dict = {}

    def clear_cache(self) -> None:
        """Forget cached tables and name indices; call after changing the ontology's fields in place."""
        keep = {k: v for k, v in self._cache.items() if k in ("has", "source")}
        self._cache = keep

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Ontology):
            return NotImplemented
        return ontology_to_dict(self) == ontology_to_dict(other)

    # ---- names ---------------------------------------------------------------------------------
    @property
    def category_names(self) -> list[str]:
        """Concrete categories in the fixed order of all accessors."""
        return list(self.categories)

    @property
    def n_categories(self) -> int:
        return len(self.categories)

    @property
    def property_names(self) -> list[str]:
        return list(self.properties)

    @property
    def object_names(self) -> list[str]:
        return list(self.objects)

    def category_index(self, name: str) -> int:
        """Index of a concrete category (name, label or synonym resolving to exactly one category)."""
        cats = self.resolve_category(name)
        if len(cats) != 1:
            raise OntologyError(f"{name!r} names {len(cats)} categories ({', '.join(cats)}), not one")
        return self.category_names.index(cats[0])

    def _name_index(self) -> dict[str, str]:
        """normalised name / label / synonym -> category or abstract-category name."""
        if "names" not in self._cache:
            idx: dict[str, str] = {}
            for group in (self.abstract_categories, self.categories):
                for n, c in group.items():
                    for alias in [n, c.label, *c.synonyms]:
                        if alias:
                            idx.setdefault(normalize_name(alias), n)
            for n in [*self.abstract_categories, *self.categories]:  # own names win over synonyms
                idx[normalize_name(n)] = n
            self._cache["names"] = idx
        return self._cache["names"]

    def parents(self, name: str) -> list[str]:
        node = self.categories.get(name) or self.abstract_categories.get(name)
        if node is None:
            raise _unknown("category", name, [*self.categories, *self.abstract_categories])
        return list(node.is_a)

    def ancestors(self, name: str) -> list[str]:
        """All ``is_a`` ancestors of a (concrete or abstract) category, nearest first (breadth-first)."""
        out: list[str] = []
        frontier = self.parents(name)
        while frontier:
            nxt = []
            for p in frontier:
                if p not in out:
                    out.append(p)
                    nxt.extend(self.parents(p))
            frontier = nxt
        return out

    def descendants(self, name: str) -> list[str]:
        """Concrete categories that are ``name`` or have it among their ancestors (category order)."""
        return [c for c in self.categories if c == name or name in self.ancestors(c)]

    def resolve_category(self, name: str) -> list[str]:
        """Concrete categories a name refers to: a category (by name, label or synonym) -> ``[it]``; an abstract
        class (e.g. ``"office"``) -> all its concrete descendants.  :class:`UnknownNameError` with close
        matches otherwise."""
        key = normalize_name(name)
        idx = self._name_index()
        if key not in idx:
            raise _unknown("category", name, [*self.categories, *self.abstract_categories])
        target = idx[key]
        return [target] if target in self.categories else self.descendants(target)

    def _lineage(self, category: str) -> list[str]:
        return [category, *self.ancestors(category)]

    # ---- priors ----------------------------------------------------------------------------------
    def category_prior(self) -> np.ndarray:
        """``(n_cat,)`` prior p(category); uniform when the file gives no priors."""
        priors = [c.prior for c in self.categories.values()]
        if all(p is None for p in priors):
            return np.full(self.n_categories, 1.0 / self.n_categories)
        arr = np.array(priors, dtype=float)
        return arr / arr.sum()

    # ---- properties ------------------------------------------------------------------------------
    def _property(self, name: str) -> PropertySpec:
        key = normalize_name(name)
        for n, spec in self.properties.items():
            if normalize_name(n) == key:
                return spec
        raise _unknown("property", name, self.properties)

    def property_values(self, name: str) -> list[str]:
        return list(self._property(name).values)

    def property_table(self, name: str) -> np.ndarray:
        """``(n_categories, n_values)`` p(value | category), rows sum to 1."""
        ck = ("prop", name)
        if ck not in self._cache:
            spec = self._property(name)
            rows = []
            for c in self.categories:
                row = next((spec.given_category[a] for a in self._lineage(c) if a in spec.given_category), spec.default)
                rows.append([row[v] for v in spec.values])
            t = np.array(rows, dtype=float).reshape(self.n_categories, len(spec.values))
            t /= t.sum(axis=1, keepdims=True)
            t.setflags(write=False)
            self._cache[ck] = t
        return self._cache[ck].copy()

    def property_default(self, name: str) -> np.ndarray:
        """``(n_values,)`` the property's default distribution (normalised)."""
        spec = self._property(name)
        d = np.array([spec.default[v] for v in spec.values], dtype=float)
        return d / d.sum()

    def value_index(self, prop: str, value: str) -> int:
        values = self.property_values(prop)
        key = normalize_name(value)
        for i, v in enumerate(values):
            if normalize_name(v) == key:
                return i
        raise _unknown(f"value of property '{prop}'", value, values)

    # ---- connectivity ----------------------------------------------------------------------------
    def connectivity_matrix(self) -> np.ndarray:
        """``(n_cat, n_cat)`` symmetric phi_rc; unlisted pairs get ``connectivity.default`` (1 everywhere when the
        ontology has no connectivity section)."""
        if "conn" not in self._cache:
            n = self.n_categories
            if self.connectivity is None:
                m = np.ones((n, n))
            else:
                m = np.full((n, n), float(self.connectivity.default))
                pos = {c: i for i, c in enumerate(self.categories)}
                for a, row in self.connectivity.given_category.items():
                    for b, v in row.items():
                        m[pos[a], pos[b]] = m[pos[b], pos[a]] = float(v)
            m.setflags(write=False)
            self._cache["conn"] = m
        return self._cache["conn"].copy()

    # ---- objects ---------------------------------------------------------------------------------
    def _object(self, name: str) -> ObjectSpec:
        key = normalize_name(name)
        for n, spec in self.objects.items():
            if key in {normalize_name(n), *(normalize_name(s) for s in spec.synonyms)} or (
                spec.label and normalize_name(spec.label) == key
            ):
                return spec
        raise _unknown("object", name, self.objects)

    def resolve_object(self, name: str) -> str:
        """Object class name for a name / label / synonym."""
        return self._object(name).name

    def _object_rates(self, name: str) -> list[ObjectRate]:
        spec = self._object(name)
        out = []
        for c in self.categories:
            r = next((spec.given_category[a] for a in self._lineage(c) if a in spec.given_category), None)
            out.append(r or spec.default or self.object_defaults_rate or ObjectRate(p=0.0))
        return out

    def object_rate(self, name: str) -> np.ndarray:
        """``(n_cat,)`` Poisson rates lambda (expected count of the object in a room of each category)."""
        return np.array([r.rate for r in self._object_rates(name)], dtype=float)

    def object_count_table(self, name: str, max_count: int) -> np.ndarray:
        """``(n_cat, max_count + 1)`` P(n | category) of the object's count, n = 0 .. max_count (last
        state: n >= max_count): Poisson for ``p`` / ``lambda`` rates, the explicit distribution for
        ``counts``."""
        return np.stack([r.count_pmf(int(max_count)) for r in self._object_rates(name)])

    def object_count_distribution(self, name: str, category: str) -> np.ndarray | None:
        """The explicit count distribution ``(K,)`` (P(n = k), k = 0 .. K-1) of the object in rooms of
        ``category``, or ``None`` when its model there is a Poisson rate."""
        r = self._object_rates(name)[self.category_index(category)]
        return None if r.counts is None else np.asarray(r.counts, dtype=float)

    def object_probability(self, name: str) -> np.ndarray:
        """``(n_cat,)`` P(at least one object) = 1 - exp(-lambda)."""
        return np.array([r.probability for r in self._object_rates(name)], dtype=float)

    def detector(self, name: str) -> Detector:
        """Detector model of an object class (its own, else ``object_defaults.detector``, else perfect 1/1)."""
        spec = self._object(name)
        return spec.detector or self.object_defaults_detector or Detector(1.0, 1.0)

    # ---- human assertions ------------------------------------------------------------------------
    def assertion_likelihood(self, name: str) -> np.ndarray:
        """``(n_cat,)`` phi_ha(assertion, category) for an asserted category name / synonym / abstract class.

        The ``match`` mass (0.8) is spread evenly over the matched categories (one for a concrete category,
        all descendants for an abstract class) and ``1 - match`` evenly over the rest; sums to 1.
        """
        matched = set(self.resolve_category(name))
        match = self.assertions.match if self.assertions else 0.8
        n, k = self.n_categories, len(matched)
        if k == n:
            return np.full(n, 1.0 / n)
        return np.array([match / k if c in matched else (1.0 - match) / (n - k) for c in self.categories])

    def value_assertion_likelihood(self, prop: str, value: str) -> np.ndarray:
        """``(n_values,)`` assertion potential about a property value (same match / spread rule)."""
        values = self.property_values(prop)
        i = self.value_index(prop, value)
        match = self.assertions.match if self.assertions else 0.8
        n = len(values)
        out = np.full(n, (1.0 - match) / max(n - 1, 1))
        out[i] = match if n > 1 else 1.0
        return out

    # ---- misc ------------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The YAML data of this ontology (see ``semgraph/data/ontology/README.md``)."""
        return ontology_to_dict(self)


# --------------------------------------------------------------------------------------------------
# Ontology -> dict


def _rate_dict(r: ObjectRate) -> dict:
    if r.counts is not None:
        return {"counts": {k: q for k, q in enumerate(r.counts)}}
    return {"p": r.p} if r.p is not None else {"lambda": r.lam}


def _put(d: dict, key: str, value, empty_ok=False) -> None:
    if value is None or (not empty_ok and value in ([], {})):
        return
    d[key] = value


def ontology_to_dict(onto: Ontology) -> dict:
    """Plain data of an ontology, in the file layout (optional keys left out when unset)."""
    d: dict[str, Any] = {"schema_version": onto.schema_version, "name": onto.name}
    _put(d, "description", onto.description)
    _put(d, "provenance", onto.provenance)
    cats = {}
    for n, c in onto.categories.items():
        e: dict[str, Any] = {}
        _put(e, "label", c.label)
        _put(e, "description", c.description)
        _put(e, "is_a", list(c.is_a))
        _put(e, "synonyms", list(c.synonyms))
        _put(e, "prior", c.prior)
        cats[n] = e or None
    d["categories"] = cats
    if onto.abstract_categories:
        ab = {}
        for n, c in onto.abstract_categories.items():
            e = {}
            _put(e, "label", c.label)
            _put(e, "description", c.description)
            _put(e, "is_a", list(c.is_a))
            _put(e, "synonyms", list(c.synonyms))
            ab[n] = e or None
        d["abstract_categories"] = ab
    if onto.properties:
        props = {}
        for n, p in onto.properties.items():
            e = {}
            _put(e, "description", p.description)
            e["values"] = list(p.values)
            e["default"] = dict(p.default)
            _put(e, "given_category", {k: dict(v) for k, v in p.given_category.items()})
            props[n] = e
        d["properties"] = props
    if onto.object_defaults_rate is not None or onto.object_defaults_detector is not None:
        od: dict[str, Any] = {}
        if onto.object_defaults_rate is not None:
            od["default"] = _rate_dict(onto.object_defaults_rate)
        if onto.object_defaults_detector is not None:
            det = onto.object_defaults_detector
            od["detector"] = {"true_positive": det.true_positive, "true_negative": det.true_negative}
        d["object_defaults"] = od
    if onto.objects:
        objs = {}
        for n, o in onto.objects.items():
            e = {}
            _put(e, "label", o.label)
            _put(e, "description", o.description)
            _put(e, "synonyms", list(o.synonyms))
            if o.default is not None:
                e["default"] = _rate_dict(o.default)
            _put(e, "given_category", {k: _rate_dict(v) for k, v in o.given_category.items()})
            if o.detector is not None:
                e["detector"] = {"true_positive": o.detector.true_positive, "true_negative": o.detector.true_negative}
            objs[n] = e or None
        d["objects"] = objs
    if onto.connectivity is not None:
        c = onto.connectivity
        e = {}
        _put(e, "description", c.description)
        e["default"] = c.default
        _put(e, "given_category", {k: dict(v) for k, v in c.given_category.items() if v})
        d["connectivity"] = e
    if onto.assertions is not None:
        e = {"match": onto.assertions.match}
        _put(e, "description", onto.assertions.description)
        d["assertions"] = e
    return d
