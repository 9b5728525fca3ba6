"""The semantic-map JSON file: read, write, and export to a Spark-DSG (Hydra) scene graph.

(Length: one module for the one file format on purpose -- the reader's key-by-key checks, the writer's
fast paths for large maps and the Spark-DSG export share the format's layout and helpers.)

Format (``"format": "semgraph-map"``, ``"version": 2``; version 1 files are read too); every section but ``rooms`` is optional, so
a problem can be written by hand::

    {
      "format": "semgraph-map", "version": 1,
      "ontology": "office",                      # bundled name or a path to a YAML ontology
      "settings": {"max_count": 16, "change_threshold": 0.05, "placeholder_space_scale": 5.0},
      "rooms": [{"id": "room1", "places": ["p1", "p2"],
                 "geometry": {"size": {"medium": 0.6, "large": 0.4}},    # optional room-level factor
                 "category_evidence": {"kitchen": 0.2, ...}},   # optional: every category, room-level
                {"id": "room2"}],
      "connections": [["room1", "room2"]],
      "places": [{"id": "p1", "properties": {
                    "shape": {"square": 0.7, "rectangular": 0.3},   # distribution (normalised on load)
                    "size": [0.1, 0.8, 0.1],                        # or a list in the ontology's value order
                    "appearance": "office-like"}}],                  # or one value (0.9 on it)
      "objects": [{"room": "room1", "class": "computer", "detected": 2}],   # 0 = searched, not seen
      "assertions": [{"room": "room1", "category": "professor's office"},
                     {"room": "room1", "object": "computer", "count": 1},   # or "present" / "absent"
                     {"room": "room1", "property": "size", "value": "large"}],
      "placeholders": [{"id": "ph1", "room": "room2", "doorway": 0.8, "associated_space": 12.0}],
      "beliefs": {...},   # written by save_map (categories, properties, objects, placeholders); ignored on load
      "history": [...]    # inference events with the beliefs of every room (restored on load)
    }

Errors name the file and the key path (``map.json: rooms[1].places[0]: ...``).

The full specification is docs/semantic_map_format.md.
"""

from __future__ import annotations

import dataclasses
import gc
import json
from pathlib import Path
from typing import Any

import numpy as np
import orjson

from semgraph.conceptual.history import HistoryEvent

FORMAT = "semgraph-map"
VERSION = 2


class MapFormatError(ValueError):
    """A semantic-map file is malformed; the message names the file and the key path."""


def _err(path, key: str, msg: str) -> MapFormatError:
    where = f"{path}: " if path else ""
    return MapFormatError(f"{where}{key}: {msg}")


def map_to_dict(cmap, *, beliefs: bool = True, history: bool = True, places: bool = True) -> dict:
    """The map as the JSON data of its file (``places=False``: without the ``places`` key)."""
    onto = cmap.ontology
    source = onto.provenance.get("source_file") if isinstance(onto.provenance, dict) else None
    data: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "ontology": getattr(cmap, "ontology_ref", None) or source or onto.name,
        "settings": _settings_entry(cmap),
        "rooms": [_room_entry(r, cmap) for r in cmap.rooms.values()],
        "connections": sorted(sorted(c) for c in cmap.connections),
        **({"places": [_place_entry(cmap, p) for p in cmap.places.values()]} if places else {}),
        "objects": [{"room": o.room, "class": o.object, "detected": o.detected}
                    for o in cmap.object_observations.values()],
        "assertions": [],
        "placeholders": [{"id": h.id, "room": h.room, "doorway": h.doorway, "associated_space": h.associated_space,
                          **({"position": list(h.position)} if h.position is not None else {})}
                         for h in cmap.placeholders.values()],
    }
    nodes = set(cmap.places) | set(cmap.placeholders)
    edges = sorted(sorted(e) for e in cmap.place_edges if e <= nodes)
    if edges:
        data["place_edges"] = edges
    for a in cmap.assertions.values():
        entry = {"id": a.id, "room": a.room}
        if a.kind == "category":
            entry["category"] = a.value
        elif a.kind == "object":
            entry["object"], entry["count"] = a.target, a.value
        else:
            entry["property"], entry["value"] = a.target, a.value
        data["assertions"].append(entry)
    if beliefs and cmap.rooms:
        cmap.infer()
        rooms = list(cmap.rooms)
        arrays = cmap._belief_arrays(rooms, expected=True)
        expected = {o: arrays["e:" + o].tolist() for o in cmap.objects}
        data["beliefs"] = {
            "rooms": cmap._beliefs_from_arrays(rooms, arrays),
            "expected_counts": {r: {o: expected[o][i] for o in cmap.objects} for i, r in enumerate(rooms)},
            "placeholders": {h: {"p_room": cmap.placeholder_room_probability(h),
                                 "leads_to": cmap.placeholder_categories(h)} for h in cmap.placeholders},
        }
    if history:
        h = cmap.history
        data["history"] = [_history_entry(h, i) for i in range(len(h))]
    return data


def _settings_entry(cmap) -> dict:
    """Model settings; ``category_prior``, ``place_evidence``, ``connectivity_factors`` and ``object_classes``
    only when they differ from the defaults (the ontology's prior, the paper's per-place links, phi_rc on
    every connection, every object class of the ontology), so default maps stay as before."""
    settings: dict[str, Any] = {"max_count": cmap.max_count, "change_threshold": cmap.change_threshold,
                                "placeholder_space_scale": cmap.placeholder_space_scale}
    if getattr(cmap, "category_prior", "ontology") != "ontology":
        settings["category_prior"] = cmap.category_prior
    if getattr(cmap, "place_evidence", "place") != "place":
        settings["place_evidence"] = cmap.place_evidence
    if not getattr(cmap, "connectivity_factors", True):
        settings["connectivity_factors"] = False
    if list(cmap.objects) != list(cmap.ontology.object_names):
        settings["object_classes"] = list(cmap.objects)
    return settings


def _history_entry(history, i: int) -> dict:
    """Version 2: an event stores the rooms recorded at it (``changes``) and the rooms removed."""
    index, t, trigger = history._meta[i]
    changes = history.changes(i)
    entry = {"index": index, "time": t, "trigger": trigger,
             "changes": {r: b for r, b in changes.items() if b is not None}}
    removed = [r for r, b in changes.items() if b is None]
    if removed:
        entry["removed"] = removed
    return entry


def _room_entry(r, cmap=None) -> dict:
    entry: dict[str, Any] = {"id": r.id, "places": list(r.places)}
    for key in ("label", "position", "description"):
        value = getattr(r, key)
        if value is not None:
            entry[key] = list(value) if key == "position" else value
    if r.geometry and cmap is not None:
        entry["geometry"] = {k: dict(zip(cmap._prop_values[k], v.tolist())) for k, v in r.geometry.items()}
    if r.category_evidence is not None and cmap is not None:
        entry["category_evidence"] = dict(zip(cmap.categories, r.category_evidence.tolist()))
    return entry


def _place_entry(cmap, p) -> dict:
    entry: dict[str, Any] = {"id": p.id}
    if p.position is not None:
        entry["position"] = list(p.position)
    entry["properties"] = {k: dict(zip(cmap._prop_values[k], v.tolist())) for k, v in p.properties.items()}
    return entry


def dumps_map(data: dict) -> str:
    """JSON text of a map dict: one line per top-level key and per list entry (readable and diffable;
    each line is written by the C encoder, so large maps save fast)."""
    lines = ["{"]
    items = list(data.items())
    for n, (key, value) in enumerate(items):
        end = "," if n < len(items) - 1 else ""
        head = json.dumps(key) + ": "
        if isinstance(value, list) and value:
            lines.append(head + "[")
            lines.extend(" " + json.dumps(v, allow_nan=False) + ("," if j < len(value) - 1 else "")
                         for j, v in enumerate(value))
            lines.append("]" + end)
        elif isinstance(value, dict) and value and key == "beliefs":
            lines.append(head + "{")
            sub = list(value.items())
            lines.extend(" " + json.dumps(k) + ": " + json.dumps(v, allow_nan=False) + ("," if j < len(sub) - 1 else "")
                         for j, (k, v) in enumerate(sub))
            lines.append("}" + end)
        else:
            lines.append(head + json.dumps(value, allow_nan=False) + end)
    lines.append("}")
    return "\n".join(lines) + "\n"


def save_map(cmap, path, *, beliefs: bool = True, history: bool = True) -> None:
    """Write the map to a JSON file (versioned; see the module docstring).

    The text is the JSON of :func:`map_to_dict` (one line per list entry, per room of
    ``beliefs.rooms`` and per history event), written without building the large sections as
    Python objects: a place's line and a history event's line are formatted once and reused by later
    saves while the place's observations are unchanged (events never change), so saving again costs
    time in what changed since; the posterior ``beliefs`` (recomputed on load) are formatted from
    the belief arrays with 10 significant digits (BP's tolerance is 1e-9). Observations and history
    keep every digit (shortest round-trip repr).

    The write is atomic (:func:`semgraph.atomicio.atomic_write_text`: temporary file in the same
    folder, fsync, rename): a crash, a kill or a full disk during the save leaves the previous file
    intact and loadable.
    """
    from semgraph.atomicio import atomic_write_text

    paused = gc.isenabled()
    gc.disable()  # the text is built from ~10^6 short-lived objects: no collector passes over the map meanwhile
    try:
        text = dumps_map_fast(cmap, beliefs=beliefs, history=history)
    finally:
        if paused:
            gc.enable()
    atomic_write_text(path, text)


def dumps_map_fast(cmap, *, beliefs: bool = True, history: bool = True) -> str:
    """The text :func:`save_map` writes: ``json.loads`` of it equals :func:`map_to_dict` (up to the
    10-digit rounding of ``beliefs``), see :func:`save_map`."""
    data = map_to_dict(cmap, beliefs=False, history=False, places=False)
    keys = list(data)
    out = ["{"]
    body: list[tuple[str, list[str] | None, str | None]] = []  # (key, lines of a list/object, or one value)
    for key in keys:
        if key == "objects":
            body.append(("places", _place_lines(cmap), None) if cmap.places else ("places", None, "[]"))
        value = data[key]
        if isinstance(value, list) and value:
            body.append((key, list(map(_ENC.encode, value)), None))
        else:
            body.append((key, None, _ENC.encode(value)))
    if beliefs and cmap.rooms:
        body.append(("beliefs", _belief_lines(cmap), "{"))
    if history:
        lines = _history_lines(cmap.history)
        body.append(("history", lines, None) if lines else ("history", None, "[]"))
    for n, (key, lines, one) in enumerate(body):
        end = "," if n < len(body) - 1 else ""
        head = json.dumps(key) + ": "
        if lines is None:
            out.append(head + one + end)
        elif one == "{":  # an object whose lines are given whole (beliefs)
            out.append(head + "{")
            out.extend(lines)
            out.append("}" + end)
        else:
            out.append(head + "[\n " + ",\n ".join(lines) + "\n]" + end)
    out.append("}")
    return "\n".join(out) + "\n"


#: one encoder for the many short entries of a save (json.dumps with options builds one per call)
_ENC = json.JSONEncoder(allow_nan=False)

_ORJSON_OPTIONS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


def _encode_compact(value) -> str:
    """Compact JSON of ``value`` by orjson (numbers in their shortest round-trip form, as ``repr``;
    ~20x faster than :mod:`json` on the many floats of place observations and history events).
    orjson writes NaN and infinities as ``null``: a text with ``null`` is encoded again by
    :mod:`json`, which refuses them (``allow_nan=False``) -- so the bulk sections never turn a
    non-finite number silently into ``null``; anything orjson does not serialise goes to
    :mod:`json` as well."""
    try:
        text = orjson.dumps(value, option=_ORJSON_OPTIONS).decode()
    except (TypeError, orjson.JSONEncodeError):
        return _ENC.encode(value)
    return _ENC.encode(value) if "null" in text else text


def _place_lines(cmap) -> list[str]:
    """JSON of every place entry (:func:`_place_entry`), each reused from the last save while the
    place's position and observation arrays are the same objects (observations are read-only; the
    cache keeps the arrays, so their ids are not reused)."""
    cache = cmap.__dict__.setdefault("_place_json", {})
    lines: list[str | None] = []
    missing: list[tuple[int, Any, tuple]] = []
    for p in cmap.places.values():
        props = p.properties
        key = (p.position, tuple(props), tuple(map(id, props.values())))
        hit = cache.get(p.id)
        if hit is None or hit[0] != key:
            missing.append((len(lines), p, key))
            lines.append(None)
        else:
            lines.append(hit[1])
    for (i, p, key), line in zip(missing, _format_places(cmap, [p for _, p, _ in missing])):
        cache[p.id] = (key, line, tuple(p.properties.values()))
        lines[i] = line
    if len(cache) > 2 * len(cmap.places) + 64:  # forget removed places
        for k in [k for k in cache if k not in cmap.places]:
            del cache[k]
    return lines


def _format_places(cmap, places: list) -> list[str]:
    """JSON lines of :func:`_place_entry` for ``places``, formatted in bulk: places with the same
    layout (position dimension, observed properties) share a ``%`` template, and all their numbers
    are written by one orjson call on a numeric array (shortest round-trip form). A block with a
    non-finite number is encoded entry by entry (:func:`_encode_compact` then refuses it)."""
    out: list[str] = [""] * len(places)
    groups: dict[tuple, list[int]] = {}
    for i, p in enumerate(places):
        dim = -1 if p.position is None else len(p.position)
        groups.setdefault((dim, tuple(p.properties)), []).append(i)
    for (dim, props), idx in groups.items():
        def esc(x) -> str:
            return json.dumps(x).replace("%", "%%")

        width = max(dim, 0) + sum(len(cmap._prop_values[k]) for k in props)
        rows = np.empty((len(idx), width))
        for r, i in enumerate(idx):
            p = places[i]
            parts = ([np.asarray(p.position, dtype=float)] if dim >= 0 else []) + [p.properties[k] for k in props]
            if sum(a.shape[0] for a in parts) != width:
                rows = None  # an observation of unexpected length: entry by entry
                break
            rows[r] = np.concatenate(parts) if parts else rows[r]
        if rows is None or not np.isfinite(rows).all() or width == 0:
            for i in idx:
                out[i] = _encode_compact(_place_entry(cmap, places[i]))
            continue
        template = '{"id":%s'
        if dim >= 0:
            template += ',"position":[' + ",".join(["%s"] * dim) + "]"
        template += ',"properties":{' + ",".join(
            esc(k) + ":{" + ",".join(esc(v) + ":%s" for v in cmap._prop_values[k]) + "}" for k in props) + "}}"
        text = orjson.dumps(rows, option=orjson.OPT_SERIALIZE_NUMPY).decode()
        numbers = text[2:-2].split("],[")
        for r, i in enumerate(idx):
            out[i] = template % (_ENC.encode(places[i].id), *numbers[r].split(","))
    return out


def _history_lines(h) -> list[str]:
    """JSON of every history event (:func:`_history_entry`), formatted once per event."""
    cache = h._json_lines
    if len(cache) > len(h):
        cache.clear()
    for i in range(len(cache), len(h)):
        cache.append(_encode_compact(_history_entry(h, i)))
    return cache


def _template(parts: list[tuple[str, list[str]]]) -> str:
    """A ``%``-template of nested JSON objects ``{"a": {"x": %.10g, ...}, ...}`` (``parts``: key and
    its value names; an empty name list means one number)."""
    def esc(x: str) -> str:
        return json.dumps(x).replace("%", "%%")

    items = []
    for key, names in parts:
        if names:
            items.append(esc(key) + ": {" + ", ".join(esc(n) + ": %.10g" for n in names) + "}")
        else:
            items.append(esc(key) + ": %.10g")
    return ", ".join(items)


def _belief_lines(cmap) -> list[str]:
    """Lines of the ``beliefs`` object (see the format documentation): one per room of ``rooms`` and
    ``expected_counts``, formatted from the belief arrays (10 significant digits)."""
    cmap.infer()
    rooms = list(cmap.rooms)
    arrays = cmap._belief_arrays(rooms, expected=True)
    props, objs = list(cmap.properties), list(cmap.objects)
    M = np.concatenate([arrays["category"]] + [arrays["p:" + k] for k in props]
                       + [arrays["o:" + o][:, None] for o in objs], axis=1)
    E = np.stack([arrays["e:" + o] for o in objs], axis=1) if objs else np.zeros((len(rooms), 0))
    if not (np.isfinite(M).all() and np.isfinite(E).all()):
        raise ValueError("the map's beliefs are not finite numbers; cannot write them")
    t_room = ("{" + _template([("category", list(cmap.categories))]) + ', "properties": {'
              + _template([(k, list(cmap._prop_values[k])) for k in props]) + '}, "objects": {'
              + _template([(o, []) for o in objs]) + "}}")
    t_exp = "{" + _template([(o, []) for o in objs]) + "}"
    keys = [json.dumps(r).replace("%", "%%") for r in rooms]
    rows_m, rows_e = M.tolist(), E.tolist()
    lines = [' "rooms": {']
    lines.extend(("  " + keys[i] + ": " + t_room) % tuple(rows_m[i]) + ("," if i < len(rooms) - 1 else "")
                 for i in range(len(rooms)))
    lines.append(" },")
    lines.append(' "expected_counts": {')
    lines.extend(("  " + keys[i] + ": " + t_exp) % tuple(rows_e[i]) + ("," if i < len(rooms) - 1 else "")
                 for i in range(len(rooms)))
    lines.append(" },")
    ph = {h: {"p_room": cmap.placeholder_room_probability(h), "leads_to": cmap.placeholder_categories(h)}
          for h in cmap.placeholders}
    lines.append(' "placeholders": ' + json.dumps(ph, allow_nan=False))
    return lines


def _as_list(value, path, key) -> list:
    if value is None:
        return []
    if not isinstance(value, list):
        raise _err(path, key, f"expected a list, got {type(value).__name__}")
    return value


def _as_obj(value, path, key, required: tuple[str, ...] = (), allowed: tuple[str, ...] | None = None) -> dict:
    if not isinstance(value, dict):
        raise _err(path, key, f"expected an object, got {type(value).__name__}")
    for r in required:
        if r not in value:
            raise _err(path, key, f"missing key {r!r}")
    if allowed is not None:
        extra = sorted(set(value) - set(allowed))
        if extra:
            raise _err(path, key, f"unknown key(s) {extra}; allowed: {sorted(allowed)}")
    return value


def build_map(data: dict, cls, *, path=None, ontology=None, bp_options=None):
    """Build a map of class ``cls`` (:class:`~semgraph.conceptual.ConceptualMap`; passed in, so that this
    module does not import the class that imports it) from the JSON data (errors name the key).  Users
    call :func:`semgraph.conceptual.map_from_dict`.  ``ontology`` replaces the file's ontology (same
    categories, e.g. other tables); ``bp_options`` are the new map's BP options (not stored in files)."""

    data = _as_obj(data, path, "<top>", required=("rooms",),
                   allowed=("format", "version", "ontology", "settings", "rooms", "connections", "places",
                            "objects", "assertions", "placeholders", "beliefs", "history", "description",
                            "place_edges"))
    if data.get("format", FORMAT) != FORMAT:
        raise _err(path, "format", f"expected {FORMAT!r}, got {data.get('format')!r}")
    version = data.get("version", VERSION)
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise _err(path, "version", f"expected a positive integer, got {version!r}")
    if version > VERSION:
        raise _err(path, "version", f"file version {version} is newer than this semgraph ({VERSION})")
    settings = dict(_as_obj(data.get("settings", {}), path, "settings",
                            allowed=("max_count", "change_threshold", "placeholder_space_scale", "category_prior",
                                     "place_evidence", "object_classes", "connectivity_factors")))
    model_options: dict[str, Any] = {}
    if "category_prior" in settings:
        prior = settings.pop("category_prior")
        if prior not in ("ontology", "uniform"):
            raise _err(path, "settings.category_prior", f"expected 'ontology' or 'uniform', got {prior!r}")
        model_options["category_prior"] = prior
    if "place_evidence" in settings:
        how = settings.pop("place_evidence")
        if how not in ("place", "room"):
            raise _err(path, "settings.place_evidence", f"expected 'place' or 'room', got {how!r}")
        model_options["place_evidence"] = how
    if "connectivity_factors" in settings:
        flag = settings.pop("connectivity_factors")
        if not isinstance(flag, bool):
            raise _err(path, "settings.connectivity_factors", f"expected true or false, got {flag!r}")
        model_options["connectivity_factors"] = flag
    if "object_classes" in settings:
        classes = settings.pop("object_classes")
        if not isinstance(classes, list) or not all(isinstance(c, str) for c in classes):
            raise _err(path, "settings.object_classes", f"expected a list of object class names, got {classes!r}")
        model_options["objects"] = classes
    for k, v in settings.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (k == "max_count" and not isinstance(v, int)):
            raise _err(path, f"settings.{k}", f"expected a number, got {v!r}")
    if "max_count" in settings:
        from semgraph.conceptual.observation_models import check_max_count

        try:
            check_max_count(settings["max_count"])
        except ValueError as exc:
            raise _err(path, "settings.max_count", str(exc)) from None
    onto_ref = ontology if ontology is not None else data.get("ontology", "office")
    if isinstance(onto_ref, str) and path is not None and (onto_ref.endswith(".yaml") or onto_ref.endswith(".yml")):
        candidate = Path(path).parent / onto_ref
        onto_ref = str(candidate) if candidate.exists() else onto_ref
    try:
        cmap = cls(onto_ref, change_threshold=0.0, bp_options=bp_options,
                   **{k: v for k, v in settings.items() if k != "change_threshold"}, **model_options)
    except (ValueError, KeyError, OSError) as exc:
        key = "settings.object_classes" if "objects" in model_options and "object" in str(exc) else "ontology"
        raise _err(path, key, str(exc)) from exc
    cmap.ontology_ref = data.get("ontology", "office") if ontology is None else None
    try:
        place_entries = _as_list(data.get("places"), path, "places")
        place_props: dict[str, dict] = {}
        place_index: dict[str, int] = {}
        place_pos: dict[str, tuple] = {}
        for i, p in enumerate(place_entries):
            key = f"places[{i}]"
            p = _as_obj(p, path, key, required=("id",), allowed=("id", "room", "properties", "position"))
            if str(p["id"]) in place_props:
                raise _err(path, f"{key}.id", f"duplicate place id {str(p['id'])!r}")
            place_index[str(p["id"])] = i
            place_props[str(p["id"])] = dict(_as_obj(p.get("properties", {}), path, f"{key}.properties"))
            if p.get("position") is not None:
                place_pos[str(p["id"])] = _position(p["position"], path, f"{key}.position")
            if "room" in p:
                place_props[str(p["id"])]["__room__"] = p["room"]
        for i, r in enumerate(_as_list(data["rooms"], path, "rooms")):
            key = f"rooms[{i}]"
            r = _as_obj(r, path, key, required=("id",), allowed=("id", "places", "label", "position", "description", "geometry",
                                                                  "category_evidence"))
            room_id = str(r["id"])
            if room_id in cmap.rooms:
                raise _err(path, f"{key}.id", f"duplicate room id {room_id!r}")
            cmap.add_room(room_id)
            for field_ in ("label", "description"):
                if r.get(field_) is not None and not isinstance(r[field_], str):
                    raise _err(path, f"{key}.{field_}", f"expected a string, got {r[field_]!r}")
            cmap.set_room_info(room_id, label=r.get("label"), description=r.get("description"),
                               position=None if r.get("position") is None
                               else _position(r["position"], path, f"{key}.position"))
            for j, pid in enumerate(_as_list(r.get("places"), path, f"{key}.places")):
                pid = str(pid)
                if pid in cmap.places:
                    raise _err(path, f"{key}.places[{j}]",
                               f"place {pid!r} is already in room {cmap.places[pid].room!r}")
                cmap.add_place(pid, room_id)
            for k, dist in _as_obj(r.get("geometry", {}), path, f"{key}.geometry").items():
                try:
                    cmap.set_room_geometry(room_id, k, dist)
                except (ValueError, KeyError, TypeError) as exc:
                    raise _err(path, f"{key}.geometry.{k}", str(exc)) from exc
            if r.get("category_evidence") is not None:
                ev = _as_obj(r["category_evidence"], path, f"{key}.category_evidence")
                try:
                    cmap.set_room_category_evidence(room_id, dict(ev))
                except (ValueError, KeyError, TypeError) as exc:
                    raise _err(path, f"{key}.category_evidence", str(exc)) from exc
        for pid, props in place_props.items():
            room = props.pop("__room__", None)
            key = f"places[{place_index[pid]}]"
            if pid not in cmap.places:
                try:
                    cmap.add_place(pid, None if room is None else str(room))
                except (ValueError, KeyError) as exc:
                    raise _err(path, f"{key}.room", str(exc)) from exc
            elif room is not None and str(room) != cmap.places[pid].room:
                raise _err(path, f"{key}.room", f"place {pid!r} is listed in room {cmap.places[pid].room!r}")
            if pid in place_pos:
                cmap.places[pid].position = place_pos[pid]
            for k, dist in props.items():
                try:
                    cmap.set_place_property(pid, k, dist, force=True)
                except (ValueError, KeyError, TypeError) as exc:
                    raise _err(path, f"{key}.properties.{k}", str(exc)) from exc
        for i, c in enumerate(_as_list(data.get("connections"), path, "connections")):
            if not (isinstance(c, list) and len(c) == 2):
                raise _err(path, f"connections[{i}]", f"expected a pair of room ids, got {c!r}")
            try:
                cmap.connect_rooms(str(c[0]), str(c[1]))
            except (ValueError, KeyError, TypeError) as exc:
                raise _err(path, f"connections[{i}]", str(exc)) from exc
        for i, o in enumerate(_as_list(data.get("objects"), path, "objects")):
            key = f"objects[{i}]"
            o = _as_obj(o, path, key, required=("room", "class"), allowed=("room", "class", "detected"))
            detected = o.get("detected", 0)
            if isinstance(detected, bool) or not isinstance(detected, int):
                raise _err(path, f"{key}.detected", f"expected a whole number of detections, got {detected!r}")
            try:
                cmap.observe_objects(str(o["room"]), str(o["class"]), detected)
            except (ValueError, KeyError, TypeError) as exc:
                raise _err(path, key, str(exc)) from exc
        assertion_entries = _as_list(data.get("assertions"), path, "assertions")
        explicit_ids: dict[str, int] = {}
        for i, a in enumerate(assertion_entries):
            if isinstance(a, dict) and "id" in a:
                if str(a["id"]) in explicit_ids:
                    raise _err(path, f"assertions[{i}].id", f"duplicate assertion id {str(a['id'])!r} "
                               f"(also assertions[{explicit_ids[str(a['id'])]}])")
                if str(a["id"]) in cmap.graph:
                    raise _err(path, f"assertions[{i}].id", f"id {str(a['id'])!r} clashes with a variable of the map")
                explicit_ids[str(a["id"])] = i
        for i, a in enumerate(assertion_entries):
            key = f"assertions[{i}]"
            a = _as_obj(a, path, key, required=("room",),
                        allowed=("id", "room", "category", "object", "count", "property", "value"))
            kinds = [k for k in ("category", "object", "property") if k in a]
            if len(kinds) > 1:
                raise _err(path, key, f"an assertion has exactly one of 'category', 'object', 'property'; got {kinds}")
            if "object" in a and "value" in a:
                raise _err(path, f"{key}.value", "an object assertion gives its number as 'count' "
                           "(an integer, 'present' or 'absent')")
            if "property" in a and "value" not in a:
                raise _err(path, key, "a property assertion needs a 'value'")
            if "count" in a and "object" not in a:
                raise _err(path, f"{key}.count", "'count' belongs to an object assertion ('object' missing)")
            try:
                if "category" in a:
                    aid = cmap.assert_category(str(a["room"]), str(a["category"]))
                elif "object" in a:
                    aid = cmap.assert_objects(str(a["room"]), str(a["object"]), a.get("count", "present"))
                elif "property" in a:
                    aid = cmap.assert_property(str(a["room"]), str(a["property"]), str(a["value"]))
                else:
                    raise ValueError("an assertion needs 'category', 'object' (+ 'count') or 'property' (+ 'value')")
            except (ValueError, KeyError, TypeError) as exc:
                raise _err(path, key, str(exc)) from exc
            if "id" in a and str(a["id"]) != aid:
                _rename_assertion(cmap, aid, str(a["id"]))
            elif "id" not in a and aid in explicit_ids:
                # a generated id that a later entry claims: pick one nobody uses
                n = len(cmap.assertions)
                while f"assertion{n}" in cmap.assertions or f"assertion{n}" in explicit_ids:
                    n += 1
                _rename_assertion(cmap, aid, f"assertion{n}")
        for i, h in enumerate(_as_list(data.get("placeholders"), path, "placeholders")):
            key = f"placeholders[{i}]"
            h = _as_obj(h, path, key, required=("id", "room"),
                        allowed=("id", "room", "doorway", "associated_space", "position"))
            if str(h["id"]) in cmap.placeholders:
                raise _err(path, f"{key}.id", f"duplicate placeholder id {str(h['id'])!r}")
            pos = None if h.get("position") is None else _position(h["position"], path, f"{key}.position")
            try:
                cmap.set_placeholder(str(h["id"]), str(h["room"]), float(h.get("doorway", 0.0)),
                                     float(h.get("associated_space", 0.0)), position=pos)
            except (ValueError, KeyError, TypeError) as exc:
                raise _err(path, key, str(exc)) from exc
        for i, e in enumerate(_as_list(data.get("place_edges"), path, "place_edges")):
            if not (isinstance(e, list) and len(e) == 2):
                raise _err(path, f"place_edges[{i}]", f"expected a pair of place / placeholder ids, got {e!r}")
            try:
                cmap.connect_places(str(e[0]), str(e[1]))
            except (ValueError, KeyError) as exc:
                raise _err(path, f"place_edges[{i}]", str(exc)) from exc
    except MapFormatError:
        raise
    cmap.change_threshold = float(settings.get("change_threshold", 0.05))
    for i, e in enumerate(_as_list(data.get("history"), path, "history")):
        key = f"history[{i}]"
        e = _as_obj(e, path, key, allowed=("index", "time", "trigger", "rooms", "changes", "removed"))
        if ("rooms" in e) == ("changes" in e):
            raise _err(path, key, "an event has 'rooms' (version 1: every room) or 'changes' (version 2), "
                       "exactly one of them")
        try:
            index, t, trigger = int(e.get("index", i)), float(e.get("time", 0.0)), str(e.get("trigger", ""))
        except (ValueError, TypeError) as exc:
            raise _err(path, key, str(exc)) from exc
        if "rooms" in e:  # version 1: a full snapshot per event, stored as the delta to the previous one
            cmap.history.append(HistoryEvent(index, t, trigger, dict(_as_obj(e["rooms"], path, f"{key}.rooms"))))
        else:
            changes: dict = dict(_as_obj(e["changes"], path, f"{key}.changes"))
            for r in _as_list(e.get("removed"), path, f"{key}.removed"):
                changes[str(r)] = None
            cmap.history.record(t, trigger, changes, index)
    if len(cmap.history):
        cmap._history_last = _history_reference(cmap, cmap.history.state_at(len(cmap.history) - 1))
    if "history" in data and cmap.rooms:
        # re-establish the saved beliefs without recording a new inference event: loading is not a
        # change of the map, so save -> load -> save keeps the history unchanged
        cmap.infer(record=False)
    return cmap


def _position(value, path, key) -> tuple:
    if not (isinstance(value, list) and len(value) in (2, 3)
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            and all(np.isfinite(value))):
        raise _err(path, key, f"expected [x, y] or [x, y, z] in metres, got {value!r}")
    return tuple(float(v) for v in value)


def _history_reference(cmap, state: dict) -> tuple | None:
    """The last recorded beliefs of the current rooms as the stacked arrays the next inference event
    compares against (None when the history does not cover every room with every belief)."""
    rooms = tuple(cmap.rooms)
    rows = []
    try:
        for r in rooms:
            b = state[r]
            row = [b["category"][c] for c in cmap.categories]
            for k in cmap.properties:
                row += [b["properties"][k][v] for v in cmap._prop_values[k]]
            row += [b["objects"][o] for o in cmap.objects]
            rows.append(row)
    except (KeyError, TypeError):
        return None
    return rooms, np.asarray(rows, dtype=float).reshape(len(rooms), -1)


def _rename_assertion(cmap, old: str, new: str) -> None:
    """Keep a file's assertion ids (re-create the observed variable under the new name)."""
    a = cmap.assertions[old]
    cmap.retract_assertion(old)
    cmap._add_assertion(dataclasses.replace(a, id=new))


def read_map(path, cls, *, ontology=None):
    """Read a semantic-map JSON file (see the module docstring) into a map of class ``cls``; users call
    :func:`semgraph.conceptual.load_map`."""
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except OSError as exc:
        raise MapFormatError(f"{p}: cannot read: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise MapFormatError(f"{p}: not a semantic-map JSON file (byte {exc.start} is not UTF-8 text)") from None
    return build_map(parse_map_json(text, p), cls, path=p, ontology=ontology)


def parse_map_json(text: str, path=None):
    """``json.loads`` of a map file with clear :class:`MapFormatError` messages (the line of a
    syntax error; absurdly deep nesting is refused instead of raising RecursionError). JSON only:
    loading a map never executes code."""
    where = f"{path}" if path is not None else "<map>"
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise MapFormatError(f"{where}:{exc.lineno}: invalid JSON: {exc.msg}") from exc
    except RecursionError:
        raise MapFormatError(f"{where}: JSON arrays/objects nested too deeply to read "
                             "(a semantic map needs at most a handful of levels)") from None


# ----------------------------------------------------------------------------- Spark-DSG export
_LAYER = {"objects": 2, "places": 3, "rooms": 4, "buildings": 5}


def _symbol(prefix: str, index: int) -> int:
    """Spark-DSG NodeSymbol: the category character in the top byte, the index below."""
    return (ord(prefix) << 56) | index


def _edge(source: int, target: int, weight: float = 1.0) -> dict:
    return {"source": source, "target": target,
            "info": {"type": "EdgeAttributes", "weight": float(weight), "weighted": weight != 1.0, "metadata": {}}}


def _xyz(position, fallback=(0.0, 0.0)) -> list[float]:
    p = list(position) if position is not None else list(fallback)
    return [float(v) for v in (p + [0.0])[:3]]


def to_spark_dsg(cmap) -> dict:
    """The map as a Spark-DSG (Hydra) scene graph in the JSON layout of ``spark_dsg`` 1.1
    (``DynamicSceneGraph.load`` reads it): layers 2 objects, 3 places, 4 rooms; edges with
    ``EdgeAttributes``; nodes with their positions (metres; a room at its stored position or the
    mean of its places', an object instance at its room's position) and attributes -- rooms carry
    ``semantic_class_probabilities`` over the ontology's categories and ``semantic_label`` the index
    of the MAP category; ``metadata`` keeps what Spark-DSG has no field for (place properties, room
    labels, the category names).

    Room-room edges are the map's connections; room-place edges its membership; place-place edges
    its place graph; object nodes are the detected instances of each object search.
    """
    cmap.infer()
    nodes, edges = [], []
    room_ids = {r: _symbol("R", i) for i, r in enumerate(cmap.rooms)}
    place_ids = {p: _symbol("p", i) for i, p in enumerate(cmap.places)}
    room_xy = {}
    for r, room in cmap.rooms.items():
        pts = [cmap.places[p].position for p in room.places if cmap.places[p].position is not None]
        room_xy[r] = room.position if room.position is not None else (
            tuple(np.mean(np.array([q[:2] for q in pts]), axis=0)) if pts else None)
    rooms = list(cmap.rooms)
    arrays = cmap._belief_arrays(rooms) if rooms else {"category": np.zeros((0, len(cmap.categories)))}
    for i, r in enumerate(rooms):
        probs = arrays["category"][i]
        nodes.append({"id": room_ids[r], "layer": _LAYER["rooms"], "partition": 0, "attributes": {
            "type": "RoomNodeAttributes", "name": r, "position": _xyz(room_xy[r]),
            "semantic_label": int(np.argmax(probs)),
            "semantic_class_probabilities": dict(zip(cmap.categories, map(float, probs))),
            "metadata": {"map_category": cmap.categories[int(np.argmax(probs))], "places": list(cmap.rooms[r].places),
                         **({"label": cmap.rooms[r].label} if cmap.rooms[r].label else {}),
                         **({"description": cmap.rooms[r].description} if cmap.rooms[r].description else {})}}})
    for p, nid in place_ids.items():
        pl = cmap.places[p]
        fallback = room_xy.get(pl.room) if pl.room is not None else None
        nodes.append({"id": nid, "layer": _LAYER["places"], "partition": 0, "attributes": {
            "type": "PlaceNodeAttributes", "name": p, "position": _xyz(pl.position, fallback or (0.0, 0.0)),
            "real_place": True,
            "metadata": {"room": pl.room, "position_known": pl.position is not None,
                         "properties": {k: dict(zip(cmap._prop_values[k], v.tolist()))
                                        for k, v in pl.properties.items()}}}})
        if pl.room is not None:
            edges.append(_edge(room_ids[pl.room], nid))
    for c in sorted(sorted(c) for c in cmap.connections):
        edges.append(_edge(room_ids[c[0]], room_ids[c[1]]))
    for e in sorted(sorted(e) for e in cmap.place_edges):
        if e[0] in place_ids and e[1] in place_ids:
            edges.append(_edge(place_ids[e[0]], place_ids[e[1]]))
    k = 0
    for (room, obj), o in cmap.object_observations.items():
        for _ in range(o.detected):
            nid = _symbol("O", k)
            k += 1
            nodes.append({"id": nid, "layer": _LAYER["objects"], "partition": 0, "attributes": {
                "type": "ObjectNodeAttributes", "name": obj, "semantic_label": cmap.objects.index(obj),
                "position": _xyz(room_xy.get(room)), "metadata": {"room": room, "position": "room centre"}}})
            edges.append(_edge(room_ids[room], nid))
    layers = [2, 3, 4, 5]
    return {"SPARK_DSG_header": {"project_name": "main", "version": {"major": 1, "minor": 1, "patch": 3}},
            "directed": False, "multigraph": False,
            "layer_keys": [{"layer": lid, "partition": 0} for lid in layers],
            "layer_names": {"OBJECTS": {"layer": 2, "partition": 0}, "PLACES": {"layer": 3, "partition": 0},
                            "ROOMS": {"layer": 4, "partition": 0}, "BUILDINGS": {"layer": 5, "partition": 0}},
            "nodes": nodes, "edges": edges,
            "metadata": {"generator": "semgraph", "ontology": cmap.ontology.name,
                         "semantic_labels": {"rooms": cmap.categories, "objects": cmap.objects}}}
