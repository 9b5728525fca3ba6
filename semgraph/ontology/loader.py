"""Load, validate and save ontology YAML files (schema: ``semgraph/data/ontology/README.md``).

* :func:`load_ontology` -- ``"office"`` (-> ``office.yaml`` in the first folder of
  :func:`semgraph.config.ontology_search_path` that has it: ``SEMGRAPH_ONTOLOGY_PATH`` folders, then the
  bundled package data ``semgraph/data/ontology/``) or a path; ``yaml.safe_load`` (the C loader when available), full validation, errors name the file, the
  line (via ``yaml.compose``, computed only when an error is raised) and the key path.
* :func:`save_ontology` -- writes the data back; ``load -> save -> load`` gives an equal ontology and the saved
  data equals the data of the loaded file (comments are not kept).
* :func:`ontology_from_dict` / :func:`ontology_to_dict` -- the same on plain Python data.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from semgraph.config import ontology_search_path
from semgraph.ontology.schema import (
    PROB_TOL,
    SCHEMA_VERSION,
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
    normalize_name,
    ontology_to_dict,
)

__all__ = ["load_ontology", "save_ontology", "ontology_from_dict", "ontology_to_dict", "ontology_path", "available_ontologies",
           "validate_ontology"]

_SafeLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

#: Size limits checked before any table is built (a 20 000-category file would need a 3.2 GB connectivity
#: table): categories (concrete + abstract), values of one property, objects.
MAX_CATEGORIES = 2000
MAX_VALUES = 1000
MAX_OBJECTS = 5000
_SafeDumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)

_TOP_KEYS = {
    "schema_version", "name", "description", "provenance", "categories", "abstract_categories",
    "properties", "objects", "object_defaults", "connectivity", "assertions",
}
_CAT_KEYS = {"label", "is_a", "synonyms", "prior", "description"}
_ABS_KEYS = {"label", "is_a", "synonyms", "description"}
_PROP_KEYS = {"values", "default", "given_category", "description"}
_OBJ_KEYS = {"label", "synonyms", "default", "given_category", "detector", "description"}
_RATE_KEYS = {"p", "lambda", "counts"}
#: longest explicit count distribution an ontology may give (counts 0 .. MAX_COUNT_STATES - 1)
MAX_COUNT_STATES = 1000
_DET_KEYS = {"true_positive", "true_negative"}
_CONN_KEYS = {"default", "given_category", "description"}
_ASSERT_KEYS = {"match", "description"}
_OBJDEF_KEYS = {"default", "detector"}


# --------------------------------------------------------------------------------------------------
# small checkers


def _err(reason: str, *key_path) -> OntologyError:
    return OntologyError(reason, tuple(key_path))


def _mapping(v, kp, allowed: set | None = None, required: tuple = ()) -> dict:
    if not isinstance(v, dict):
        raise _err(f"expected a mapping, got {type(v).__name__}", *kp)
    for k in v:
        if not isinstance(k, str):
            raise _err(f"keys must be strings, got {k!r}", *kp)
    if allowed is not None:
        unknown = sorted(set(v) - allowed)
        if unknown:
            raise _err(f"unknown key '{unknown[0]}' (allowed: {', '.join(sorted(allowed))})", *kp, unknown[0])
    for r in required:
        if r not in v:
            raise _err(f"missing required key '{r}'", *kp)
    return v


def _str(v, kp, optional=False) -> str | None:
    if v is None and optional:
        return None
    if isinstance(v, bool):
        raise _err(f"expected a string, got {v!r} (quote yes / no / on / off / true / false in YAML)", *kp)
    if not isinstance(v, str) or not v.strip():
        raise _err(f"expected a non-empty string, got {v!r}", *kp)
    return v


def _str_list(v, kp) -> list[str]:
    if v is None:
        return []
    if isinstance(v, str):
        raise _err("expected a list of strings (write [a, b]), got a string", *kp)
    if not isinstance(v, list):
        raise _err(f"expected a list of strings, got {type(v).__name__}", *kp)
    for i, s in enumerate(v):
        _str(s, (*kp, i))
    return list(v)


def _num(v, kp, lo: float | None = 0.0, hi: float | None = None, name="value") -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _err(f"{name} must be a number, got {v!r}", *kp)
    x = float(v)
    if not math.isfinite(x):
        raise _err(f"{name} must be finite, got {v!r}", *kp)
    if lo is not None and x < lo:
        raise _err(f"negative {name} {v!r}" if lo == 0 else f"{name} {v!r} below {lo}", *kp)
    if hi is not None and x > hi:
        raise _err(f"{name} {v!r} above {hi}", *kp)
    return x


def _distribution(v, values: list[str], kp) -> dict[str, float]:
    row = _mapping(v, kp)
    unknown = [k for k in row if k not in values]
    if unknown:
        raise _err(f"unknown value '{unknown[0]}' (values: {', '.join(values)})", *kp, unknown[0])
    missing = [x for x in values if x not in row]
    if missing:
        raise _err(f"missing probabilities for {', '.join(missing)}", *kp)
    out = {k: _num(row[k], (*kp, k), 0.0, 1.0, "probability") for k in values}
    total = sum(out.values())
    if abs(total - 1.0) > PROB_TOL:
        raise _err(f"probabilities sum to {total:.4g}, expected 1 (tolerance {PROB_TOL})", *kp)
    # keep the numbers as written (ints stay ints) so that saving reproduces the file's data
    return {k: row[k] for k in values}


def _rate(v, kp) -> ObjectRate:
    m = _mapping(v, kp, _RATE_KEYS)
    if sum(k in m for k in _RATE_KEYS) != 1:
        raise _err("give exactly one of 'p' (existence probability), 'lambda' (Poisson rate) or "
                   "'counts' (count distribution {count: probability})", *kp)
    if "counts" in m:
        return ObjectRate(counts=_count_distribution(m["counts"], (*kp, "counts")))
    if "p" in m:
        _num(m["p"], (*kp, "p"), 0.0, 1.0, "probability")
        if float(m["p"]) >= 1.0:
            raise _err("existence probability p must be < 1 (lambda = -ln(1 - p) would be infinite)", *kp, "p")
        return ObjectRate(p=m["p"])
    _num(m["lambda"], (*kp, "lambda"), 0.0, None, "rate")
    return ObjectRate(lam=m["lambda"])


def _count_distribution(v, kp) -> tuple[float, ...]:
    """``{count: probability}`` (counts: integers >= 0, unlisted counts have probability 0) ->
    ``(K,)`` probabilities of counts 0 .. K-1."""
    if not isinstance(v, Mapping) or not v:
        raise _err("a count distribution must be a non-empty mapping {count: probability}", *kp)
    probs: dict[int, float] = {}
    for k, q in v.items():
        try:
            n = int(k)
            ok = str(n) == str(k).strip() and n >= 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise _err(f"count {k!r} is not an integer >= 0", *kp)
        if n >= MAX_COUNT_STATES:
            raise _err(f"count {n} is above the limit {MAX_COUNT_STATES - 1}", *kp)
        if n in probs:
            raise _err(f"count {n} is given twice", *kp)
        probs[n] = float(_num(q, (*kp, str(k)), 0.0, 1.0, "probability"))
    total = sum(probs.values())
    if abs(total - 1.0) > PROB_TOL:
        raise _err(f"count probabilities sum to {total:.4g}, expected 1 (tolerance {PROB_TOL})", *kp)
    out = np.zeros(max(probs) + 1)
    for n, q in probs.items():
        out[n] = q
    return tuple(float(x) for x in out / total)


def _detector(v, kp) -> Detector:
    m = _mapping(v, kp, _DET_KEYS, required=tuple(sorted(_DET_KEYS)))
    for k in ("true_positive", "true_negative"):
        _num(m[k], (*kp, k), 0.0, 1.0, "probability")
    return Detector(m["true_positive"], m["true_negative"])


# --------------------------------------------------------------------------------------------------
# dict -> Ontology


def ontology_from_dict(data: Any) -> Ontology:
    """Validate plain data (as from ``yaml.safe_load``) and build an :class:`Ontology`.

    Raises :class:`OntologyError` with the key path of the first problem (no file / line).
    """
    top = _mapping(data, (), _TOP_KEYS, required=("name", "categories"))
    version = top.get("schema_version", SCHEMA_VERSION)
    if isinstance(version, bool) or not isinstance(version, int):
        raise _err(f"expected an integer, got {version!r}", "schema_version")
    if version != SCHEMA_VERSION:
        raise _err(f"unsupported schema version {version} (this semgraph reads {SCHEMA_VERSION})", "schema_version")
    name = _str(top["name"], ("name",))
    description = _str(top.get("description"), ("description",), optional=True)
    provenance = top.get("provenance", {})
    if provenance is None:
        provenance = {}
    _mapping(provenance, ("provenance",))

    # categories ----------------------------------------------------------------------------------
    cats_raw = _mapping(top["categories"], ("categories",))
    if not cats_raw:
        raise _err("at least one category is required", "categories")
    n_abs = len(top.get("abstract_categories") or {}) if isinstance(top.get("abstract_categories"), dict) else 0
    if len(cats_raw) + n_abs > MAX_CATEGORIES:
        raise _err(f"{len(cats_raw)} categories and {n_abs} abstract categories exceed the limit of {MAX_CATEGORIES} "
                   f"(the connectivity table alone would hold {len(cats_raw) ** 2:,} entries)", "categories")
    objs_top = top.get("objects")
    if isinstance(objs_top, dict) and len(objs_top) > MAX_OBJECTS:
        raise _err(f"{len(objs_top)} objects exceed the limit of {MAX_OBJECTS}", "objects")
    categories: dict[str, Category] = {}
    for cname, entry in cats_raw.items():
        kp = ("categories", cname)
        entry = {} if entry is None else _mapping(entry, kp, _CAT_KEYS)
        prior = entry.get("prior")
        if prior is not None:
            _num(prior, (*kp, "prior"), 0.0, 1.0, "probability")
        categories[cname] = Category(
            cname,
            label=_str(entry.get("label"), (*kp, "label"), optional=True),
            is_a=_str_list(entry.get("is_a"), (*kp, "is_a")),
            synonyms=_str_list(entry.get("synonyms"), (*kp, "synonyms")),
            prior=prior,
            description=_str(entry.get("description"), (*kp, "description"), optional=True),
        )
    abstract: dict[str, AbstractCategory] = {}
    for aname, entry in _mapping(top.get("abstract_categories") or {}, ("abstract_categories",)).items():
        kp = ("abstract_categories", aname)
        if aname in categories:
            raise _err(f"'{aname}' is both a category and an abstract category", *kp)
        entry = {} if entry is None else _mapping(entry, kp, _ABS_KEYS)
        abstract[aname] = AbstractCategory(
            aname,
            label=_str(entry.get("label"), (*kp, "label"), optional=True),
            is_a=_str_list(entry.get("is_a"), (*kp, "is_a")),
            synonyms=_str_list(entry.get("synonyms"), (*kp, "synonyms")),
            description=_str(entry.get("description"), (*kp, "description"), optional=True),
        )
    known = {**categories, **abstract}
    for group, kind in ((categories, "categories"), (abstract, "abstract_categories")):
        for n, c in group.items():
            for i, p in enumerate(c.is_a):
                if p not in known:
                    raise _err(f"is_a names unknown category '{p}'", kind, n, "is_a", i)
                if p in categories:
                    raise _err(
                        f"is_a target '{p}' is a concrete category; parents must be abstract categories", kind, n, "is_a", i
                    )
    # cycles (parents are abstract, so only abstract -> abstract chains can loop)
    for a in abstract:
        seen, frontier = set(), list(abstract[a].is_a)
        while frontier:
            p = frontier.pop()
            if p == a:
                raise _err("is_a cycle", "abstract_categories", a, "is_a")
            if p not in seen:
                seen.add(p)
                frontier.extend(abstract[p].is_a)
    # names, labels and synonyms must not be ambiguous
    owner: dict[str, str] = {}
    for group, kind in ((categories, "categories"), (abstract, "abstract_categories")):
        for n, c in group.items():
            for j, alias in enumerate([n, c.label, *c.synonyms]):
                if not alias:
                    continue
                key = normalize_name(alias)
                if key in owner and owner[key] != n:
                    where = (kind, n) if j == 0 else (kind, n, "label") if j == 1 else (kind, n, "synonyms", j - 2)
                    raise _err(f"name '{alias}' is already used by '{owner[key]}'", *where)
                owner[key] = n
    priors = [c.prior for c in categories.values()]
    if any(p is not None for p in priors):
        missing = [n for n, c in categories.items() if c.prior is None]
        if missing:
            raise _err(f"priors are given for some categories but not for {', '.join(missing)}", "categories", missing[0])
        total = sum(float(p) for p in priors)  # type: ignore[arg-type]
        if abs(total - 1.0) > PROB_TOL:
            raise _err(f"category priors sum to {total:.4g}, expected 1 (tolerance {PROB_TOL})", "categories")

    # properties ----------------------------------------------------------------------------------
    properties: dict[str, PropertySpec] = {}
    for pname, entry in _mapping(top.get("properties") or {}, ("properties",)).items():
        kp = ("properties", pname)
        entry = _mapping(entry, kp, _PROP_KEYS, required=("values", "default"))
        values = _str_list(entry["values"], (*kp, "values"))
        if len(values) > MAX_VALUES:
            raise _err(f"{len(values)} values exceed the limit of {MAX_VALUES}", *kp, "values")
        if len(values) < 2:
            raise _err("a property needs at least 2 values", *kp, "values")
        if len(set(values)) != len(values):
            raise _err("duplicate values", *kp, "values")
        default = _distribution(entry["default"], values, (*kp, "default"))
        given: dict[str, dict[str, float]] = {}
        for cname, row in _mapping(entry.get("given_category") or {}, (*kp, "given_category")).items():
            if cname not in known:
                raise _err(f"unknown category '{cname}'", *kp, "given_category", cname)
            given[cname] = _distribution(row, values, (*kp, "given_category", cname))
        properties[pname] = PropertySpec(pname, values, default, given, _str(entry.get("description"), (*kp, "description"), True))

    # objects -------------------------------------------------------------------------------------
    od = _mapping(top.get("object_defaults") or {}, ("object_defaults",), _OBJDEF_KEYS)
    od_rate = _rate(od["default"], ("object_defaults", "default")) if "default" in od else None
    od_det = _detector(od["detector"], ("object_defaults", "detector")) if "detector" in od else None
    objects: dict[str, ObjectSpec] = {}
    obj_names: dict[str, str] = {}
    for oname, entry in _mapping(top.get("objects") or {}, ("objects",)).items():
        kp = ("objects", oname)
        entry = {} if entry is None else _mapping(entry, kp, _OBJ_KEYS)
        default = _rate(entry["default"], (*kp, "default")) if "default" in entry else None
        if default is None and od_rate is None:
            raise _err("missing 'default' (and no object_defaults.default)", *kp)
        given_o: dict[str, ObjectRate] = {}
        for cname, r in _mapping(entry.get("given_category") or {}, (*kp, "given_category")).items():
            if cname not in known:
                raise _err(f"unknown category '{cname}'", *kp, "given_category", cname)
            given_o[cname] = _rate(r, (*kp, "given_category", cname))
        det = _detector(entry["detector"], (*kp, "detector")) if "detector" in entry else None
        syn = _str_list(entry.get("synonyms"), (*kp, "synonyms"))
        label = _str(entry.get("label"), (*kp, "label"), optional=True)
        for alias in [oname, label, *syn]:
            if alias:
                key = normalize_name(alias)
                if key in obj_names and obj_names[key] != oname:
                    raise _err(f"object name '{alias}' is already used by '{obj_names[key]}'", *kp)
                obj_names[key] = oname
        objects[oname] = ObjectSpec(oname, default, given_o, det, label, syn, _str(entry.get("description"), (*kp, "description"), True))

    # connectivity --------------------------------------------------------------------------------
    connectivity = None
    if "connectivity" in top and top["connectivity"] is not None:
        kp = ("connectivity",)
        c = _mapping(top["connectivity"], kp, _CONN_KEYS, required=("default",))
        _num(c["default"], (*kp, "default"), 0.0, None, "potential")
        cdef = c["default"]
        given_c: dict[str, dict[str, float]] = {}
        seen_pairs: dict[frozenset, tuple[float, tuple]] = {}
        for a, row in _mapping(c.get("given_category") or {}, (*kp, "given_category")).items():
            if a not in categories:
                raise _err(f"unknown category '{a}'", *kp, "given_category", a)
            row = _mapping(row, (*kp, "given_category", a))
            given_c[a] = {}
            for b, v in row.items():
                ekp = (*kp, "given_category", a, b)
                if b not in categories:
                    raise _err(f"unknown category '{b}'", *ekp)
                x = _num(v, ekp, 0.0, None, "potential")
                pair = frozenset((a, b))
                if pair in seen_pairs and not math.isclose(seen_pairs[pair][0], x, rel_tol=1e-9, abs_tol=1e-12):
                    other = ".".join(seen_pairs[pair][1])
                    raise _err(f"potential {v} disagrees with {other} = {seen_pairs[pair][0]:g} (phi_rc is symmetric)", *ekp)
                seen_pairs[pair] = (x, tuple(ekp))
                given_c[a][b] = v
        connectivity = Connectivity(cdef, given_c, _str(c.get("description"), (*kp, "description"), True))

    # assertions ----------------------------------------------------------------------------------
    assertions = None
    if "assertions" in top and top["assertions"] is not None:
        kp = ("assertions",)
        a = _mapping(top["assertions"], kp, _ASSERT_KEYS, required=("match",))
        m = _num(a["match"], (*kp, "match"), 0.0, 1.0, "probability")
        if m <= 0.0:
            raise _err("match must be > 0", *kp, "match")
        assertions = AssertionModel(a["match"], _str(a.get("description"), (*kp, "description"), True))

    onto = Ontology(
        name=name,  # type: ignore[arg-type]
        categories=categories,
        properties=properties,
        objects=objects,
        connectivity=connectivity,
        assertions=assertions,
        abstract_categories=abstract,
        object_defaults_rate=od_rate,
        object_defaults_detector=od_det,
        provenance=provenance,
        description=description,
        schema_version=version,
    )
    onto._cache["has"] = {k for k in top}  # which optional sections the source had (for faithful saving)
    return onto


def validate_ontology(onto: Ontology) -> Ontology:
    """Check a whole :class:`Ontology` built or edited in code (the same checks as loading a file);
    returns ``onto``; raises :class:`OntologyError` naming the key."""
    ontology_from_dict(ontology_to_dict(onto))
    return onto


# --------------------------------------------------------------------------------------------------
# files


def ontology_path(name_or_path: str | Path) -> Path:
    """``"office"`` -> ``office.yaml`` in the first folder of the search path that holds it (user folders of
    ``SEMGRAPH_ONTOLOGY_PATH``, then the bundled ``semgraph/data/ontology/``); a path (anything with a suffix
    or a separator) as is.  When no folder has the name, the bundled location is returned (and loading it
    reports the missing file with the available names)."""
    s = str(name_or_path)
    p = Path(s)
    if p.suffix in (".yaml", ".yml") or "/" in s or "\\" in s:
        return p

    folders = ontology_search_path()
    for folder in folders:
        for ext in (".yaml", ".yml"):
            cand = folder / f"{s}{ext}"
            if cand.is_file():
                return cand
    return folders[-1] / f"{s}.yaml"


def available_ontologies() -> list[str]:
    """Names of the ontologies that can be loaded by name (user folders and the bundled ones)."""

    names = set()
    for folder in ontology_search_path():
        if folder.is_dir():
            names.update(p.stem for p in folder.glob("*.y*ml") if p.suffix in (".yaml", ".yml"))
    return sorted(names)


def _line_of(text: str, key_path: tuple) -> int | None:
    """1-based line of the deepest node of ``key_path`` present in the YAML text (``None`` if not composable)."""
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return None
    line = node.start_mark.line + 1 if node is not None else None
    for key in key_path:
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                if k.value == str(key):
                    line = k.start_mark.line + 1
                    node = v
                    break
            else:
                return line
        elif isinstance(node, yaml.SequenceNode) and isinstance(key, int) and key < len(node.value):
            node = node.value[key]
            line = node.start_mark.line + 1
        else:
            return line
    return line


def load_ontology(name_or_path: str | Path) -> Ontology:
    """Load and validate an ontology (``"office"``, ``"home"`` or a YAML path).

    Raises :class:`OntologyError` (a :class:`ValueError`) as ``"office.yaml:57: properties.shape.given_category.
    kitchen: probabilities sum to 0.93, expected 1 (tolerance 0.01)"``, and :class:`FileNotFoundError` when the
    file is missing.
    """
    path = ontology_path(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        extra = ""
        if path.parent.is_dir():
            extra = f" (available: {', '.join(available_ontologies())})"
        raise FileNotFoundError(f"ontology file {path} does not exist{extra}") from None
    try:
        data = yaml.load(text, Loader=_SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise OntologyError(f"invalid YAML: {getattr(exc, 'problem', exc)}", (), path.name, mark.line + 1 if mark else None) from None
    try:
        onto = ontology_from_dict(data)
    except OntologyError as exc:
        raise exc.located(path.name, _line_of(text, exc.key_path)) from None
    onto._cache["source"] = str(path)
    return onto


def _represent_str(dumper, value: str):
    style = "|" if "\n" in value else None
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


class _Dumper(yaml.SafeDumper):
    pass


def _short_scalar(v) -> bool:
    return v is None or isinstance(v, (int, float, bool)) or (isinstance(v, str) and len(v) <= 30 and "\n" not in v)


def _represent_dict(dumper, value: dict):
    flow = bool(value) and all(_short_scalar(v) for v in value.values())
    return dumper.represent_mapping("tag:yaml.org,2002:map", value.items(), flow_style=flow)


def _represent_list(dumper, value: list):
    flow = all(_short_scalar(v) for v in value)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", value, flow_style=flow)


_Dumper.add_representer(str, _represent_str)
_Dumper.add_representer(dict, _represent_dict)
_Dumper.add_representer(list, _represent_list)


def dump_ontology(onto: Ontology | dict) -> str:
    """YAML text of an ontology (keys in schema order; flow style for rows of numbers / short names)."""
    data = onto if isinstance(onto, dict) else ontology_to_dict(onto)
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, allow_unicode=True, width=120)


def save_ontology(onto: Ontology, path: str | Path, validate: bool = True) -> Path:
    """Write an ontology to a YAML file (validated first unless ``validate=False``); returns the path."""
    data = ontology_to_dict(onto)
    if validate:
        ontology_from_dict(data)
    path = Path(path)
    header = f"# semgraph ontology '{onto.name}' (schema version {onto.schema_version}; see semgraph/data/ontology/README.md)\n"
    path.write_text(header + dump_ontology(data), encoding="utf-8")
    return path
