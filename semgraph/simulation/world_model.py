"""SIMULATION: a world model -- what the simulated parts of a building are like, independent of any ontology.

A world model file (YAML, ``format: semgraph-world-1``; the shipped one is
``semgraph/data/worlds/office_world.yaml``, with its provenance) gives, per room type (the room code
of the data set, e.g. COLD ``1PO``):

* ``looks`` -- P(the room's general appearance), one draw per room (a given room keeps its look; the
  per-frame classifier then reports it with ``classifier.appearance_rate``);
* ``objects`` -- per object class an explicit count distribution ``{count: probability}``;

plus ``classifier`` (the per-frame confusion of the simulated appearance classifier, rows = the
room's look; its mean diagonal is the recognition rate), ``detector`` (per-class probability that the simulated detector fires on a visible object in a
frame) and ``not_rooms`` (codes such as doorways that hold no look and no objects, with the reason).

:func:`apply_world_model` gives every room of a :class:`~semgraph.simulation.world.World` its look and
objects from the model; a room code the model does not know raises :class:`WorldModelError` naming
it.  Nothing is read from the ontology, so a conceptual map evaluated in such a world is not graded
against its own tables (the *matched world*, drawn from the ontology, is the other option of
:func:`~semgraph.simulation.builders.world_from_cold`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from semgraph.simulation.world import SimulationError

__all__ = ["RoomType", "WorldModel", "WorldModelError", "apply_world_model", "load_world_model", "world_model_path"]

FORMAT = "semgraph-world-1"
_DATA = Path(__file__).resolve().parent.parent / "data" / "worlds"


class WorldModelError(SimulationError):
    """Bad world-model file or a room code the model does not know (the message names file and key)."""


@dataclass(frozen=True)
class RoomType:
    """One room type: ``looks`` appearance -> probability; ``objects`` class -> ``(K,)`` pmf over counts 0..K-1."""

    code: str
    name: str
    looks: dict[str, float]
    objects: dict[str, np.ndarray]

    def mean_count(self, object_class: str) -> float:
        pmf = self.objects.get(object_class)
        return 0.0 if pmf is None else float(np.dot(np.arange(len(pmf)), pmf))


@dataclass
class WorldModel:
    """A loaded world model (see the module docstring).  ``appearance_rate`` is the per-frame
    recognition rate of the simulated appearance classifier (a parameter)."""

    name: str
    appearances: list[str]
    objects: list[str]
    detector: dict[str, float]
    appearance_rate: float
    room_types: dict[str, RoomType]
    not_rooms: dict[str, str] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    path: str = ""
    #: Where :attr:`appearance_rate` comes from (it is a parameter, not a measurement).
    classifier_source: str = ""
    #: ``(K, K)`` per-frame confusion of the simulated appearance classifier, rows = the room's true look,
    #: columns = reported appearance, both in :attr:`appearances` order (``None``: uniform errors at
    #: :attr:`appearance_rate`).
    classifier_confusion: np.ndarray | None = None

    def confusion_for(self, classes) -> np.ndarray | None:
        """:attr:`classifier_confusion` re-ordered to ``classes`` (the same names in another order)."""
        if self.classifier_confusion is None:
            return None
        classes = [str(c) for c in classes]
        if sorted(classes) != sorted(self.appearances):
            raise WorldModelError(f"world model {self.name!r}: appearance classes {classes} differ from its "
                                  f"appearances {self.appearances}")
        idx = [self.appearances.index(c) for c in classes]
        return self.classifier_confusion[np.ix_(idx, idx)]

    def room_type(self, code: str, where: str = "") -> RoomType | None:
        """The room type of ``code``; ``None`` for a code listed under ``not_rooms``; raises
        :class:`WorldModelError` naming the code (and ``where``) when the model does not know it."""
        if code in self.not_rooms:
            return None
        try:
            return self.room_types[code]
        except KeyError:
            raise WorldModelError(f"{where + ': ' if where else ''}room code {code!r} is not in world model "
                                  f"{self.name!r} ({self.path}); known room types: {', '.join(sorted(self.room_types))}; "
                                  f"not rooms: {', '.join(sorted(self.not_rooms))}") from None

    def sample_look(self, code: str, rng: np.random.Generator, where: str = "") -> str | None:
        rt = self.room_type(code, where)
        if rt is None:
            return None
        vals = list(rt.looks)
        p = np.array([rt.looks[v] for v in vals], dtype=float)
        return vals[int(rng.choice(len(vals), p=p / p.sum()))]

    def sample_counts(self, code: str, rng: np.random.Generator, where: str = "") -> dict[str, int]:
        """Object class -> count for one room of type ``code`` (classes in :attr:`objects` order)."""
        rt = self.room_type(code, where)
        out = {}
        for o in self.objects:
            pmf = None if rt is None else rt.objects.get(o)
            out[o] = 0 if pmf is None else int(rng.choice(len(pmf), p=pmf))
        return out

    def describe(self) -> str:
        """One line for results files: what this world model is and where it comes from."""
        how = self.provenance.get("author", "")
        return (f"world model `{self.name}` ({Path(self.path).name if self.path else 'in memory'}; hand-set by {how}; "
                f"not derived from the ontology under test)")


def world_model_path(name: str) -> Path:
    """Path of a shipped world model (``semgraph/data/worlds/<name>.yaml``)."""
    return _DATA / f"{name}.yaml"


def _prob_map(raw, where: str, path: str, keys_as_int: bool = False) -> dict:
    if not isinstance(raw, dict) or not raw:
        raise WorldModelError(f"{path}: {where} must be a non-empty mapping of probabilities")
    out = {}
    for k, v in raw.items():
        try:
            key = int(k) if keys_as_int else str(k)
            val = float(v)
        except (TypeError, ValueError):
            raise WorldModelError(f"{path}: {where}.{k}: expected a number, got {v!r}") from None
        if keys_as_int and key < 0:
            raise WorldModelError(f"{path}: {where}.{k}: counts must be >= 0")
        if not (math.isfinite(val) and 0.0 <= val <= 1.0):
            raise WorldModelError(f"{path}: {where}.{k}: probability {v!r} outside [0, 1]")
        out[key] = val
    total = sum(out.values())
    if abs(total - 1.0) > 1e-6:
        raise WorldModelError(f"{path}: {where}: probabilities sum to {total:.6g}, not 1")
    return out


def load_world_model(name_or_path: str | Path = "office_world") -> WorldModel:
    """Load and validate a world model: a shipped name (``"office_world"``) or a YAML path.  Errors name
    the file and the key."""
    import yaml

    p = Path(name_or_path)
    if p.suffix not in (".yaml", ".yml"):
        p = world_model_path(str(name_or_path))
    path = str(p)
    try:
        data = yaml.safe_load(p.read_text())
    except FileNotFoundError:
        shipped = sorted(q.stem for q in _DATA.glob("*.yaml"))
        raise WorldModelError(f"world model {name_or_path!r} not found ({path}); shipped: {', '.join(shipped)}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise WorldModelError(f"{path}{f':{mark.line + 1}' if mark else ''}: invalid YAML: "
                              f"{getattr(exc, 'problem', exc)}") from None
    if not isinstance(data, dict):
        raise WorldModelError(f"{path}: expected a mapping at the top level")
    if data.get("format") != FORMAT:
        raise WorldModelError(f"{path}: format must be {FORMAT!r}, got {data.get('format')!r}")
    for key in ("name", "appearances", "objects", "room_types", "classifier", "provenance"):
        if key not in data:
            raise WorldModelError(f"{path}: missing key {key!r}")
    apps = [str(a) for a in data["appearances"] or []]
    objs = [str(o) for o in data["objects"] or []]
    if len(set(apps)) != len(apps) or len(apps) < 2:
        raise WorldModelError(f"{path}: appearances must be >= 2 distinct names")
    if len(set(objs)) != len(objs):
        raise WorldModelError(f"{path}: objects must be distinct names")
    clf = data["classifier"]
    try:
        rate = float(clf["appearance_rate"])
    except (TypeError, KeyError, ValueError):
        raise WorldModelError(f"{path}: classifier.appearance_rate must be a number") from None
    if not 0.0 < rate <= 1.0:
        raise WorldModelError(f"{path}: classifier.appearance_rate must lie in (0, 1], got {rate}")
    confusion = None
    if clf.get("confusion") is not None:
        raw = clf["confusion"]
        if not isinstance(raw, dict) or sorted(map(str, raw)) != sorted(apps):
            raise WorldModelError(f"{path}: classifier.confusion needs one row per appearance {apps}")
        confusion = np.zeros((len(apps), len(apps)))
        for a, row in raw.items():
            r = _prob_map(row, f"classifier.confusion.{a}", path)
            bad = [b for b in r if b not in apps]
            if bad:
                raise WorldModelError(f"{path}: classifier.confusion.{a}: {bad} not among the appearances {apps}")
            for b, v in r.items():
                confusion[apps.index(str(a)), apps.index(b)] = v
        diag = float(np.mean(np.diag(confusion)))
        if abs(diag - rate) > 0.005:
            raise WorldModelError(f"{path}: classifier.confusion has mean diagonal {diag:.4f}, but appearance_rate "
                                  f"is {rate:g}")
    det_raw = data.get("detector") or {}
    if not isinstance(det_raw, dict):
        raise WorldModelError(f"{path}: detector must map object classes to probabilities")
    detector = {}
    for o, v in det_raw.items():
        if str(o) not in objs:
            raise WorldModelError(f"{path}: detector.{o}: not one of the objects {objs}")
        try:
            detector[str(o)] = float(v)
        except (TypeError, ValueError):
            raise WorldModelError(f"{path}: detector.{o}: expected a number, got {v!r}") from None
        if not 0.0 <= detector[str(o)] <= 1.0:
            raise WorldModelError(f"{path}: detector.{o}: probability {v!r} outside [0, 1]")
    missing = [o for o in objs if o not in detector]
    if missing:
        raise WorldModelError(f"{path}: detector has no rate for {missing}")
    not_rooms = {str(k): str(v) for k, v in (data.get("not_rooms") or {}).items()}
    rts_raw = data["room_types"]
    if not isinstance(rts_raw, dict) or not rts_raw:
        raise WorldModelError(f"{path}: room_types must be a non-empty mapping")
    room_types = {}
    for code, entry in rts_raw.items():
        code = str(code)
        where = f"room_types.{code}"
        if code in not_rooms:
            raise WorldModelError(f"{path}: {where}: the code is also listed under not_rooms")
        if not isinstance(entry, dict) or "looks" not in entry:
            raise WorldModelError(f"{path}: {where}: needs 'looks' (and 'objects')")
        looks = _prob_map(entry["looks"], f"{where}.looks", path)
        bad = [a for a in looks if a not in apps]
        if bad:
            raise WorldModelError(f"{path}: {where}.looks: {bad} not among the appearances {apps}")
        objects = {}
        for o, pmf in (entry.get("objects") or {}).items():
            if str(o) not in objs:
                raise WorldModelError(f"{path}: {where}.objects.{o}: not one of the objects {objs}")
            m = _prob_map(pmf, f"{where}.objects.{o}", path, keys_as_int=True)
            arr = np.zeros(max(m) + 1)
            for k, v in m.items():
                arr[k] = v
            objects[str(o)] = arr / arr.sum()
        room_types[code] = RoomType(code, str(entry.get("name", code)), looks, objects)
    return WorldModel(str(data["name"]), apps, objs, detector, rate, room_types, not_rooms,
                      dict(data.get("provenance") or {}), str(data.get("description", "")).strip(), path,
                      str(clf.get("source", "")), confusion)


def apply_world_model(world, model: WorldModel, seed: int | None = 0, *, place_objects: bool = True,
                      min_clearance: float = 0.25):
    """``world`` with every room's look and objects drawn from ``model`` (rooms in sorted id order; looks
    first, then objects, from one generator seeded with ``seed``).  Sets ``world.world_model`` and
    ``world.detection_rates``.  Raises :class:`WorldModelError` naming the first unknown room code."""
    from semgraph.simulation.placement import place_object_counts

    rng = np.random.default_rng(seed)
    for rid in sorted(world.rooms):  # validate every code before drawing anything
        model.room_type(world.rooms[rid].code, f"{world.name} room {rid}")
    onto = world.ontology
    if onto is not None and "appearance" in onto.property_names:
        vals = list(onto.property_values("appearance"))
        if sorted(vals) != sorted(model.appearances):
            raise WorldModelError(f"world model {model.name!r} appearances {model.appearances} differ from ontology "
                                  f"{onto.name!r} appearance values {vals}")
    rooms = {}
    for rid in sorted(world.rooms):
        r = world.rooms[rid]
        rooms[rid] = dataclasses.replace(r, appearance=model.sample_look(r.code, rng))
    world.rooms = {rid: rooms[rid] for rid in world.rooms}

    def counts_for(room):
        return model.sample_counts(room.code, rng) if model.room_type(room.code) is not None else {}

    world.objects = place_object_counts(world, counts_for, rng, min_clearance=min_clearance) if place_objects else ()
    world.world_model = model
    world.detection_rates = dict(model.detector)
    return world
