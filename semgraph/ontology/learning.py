"""Learn ontology tables from annotated maps, as Pronobis & Jensfelt (ICRA 2012, Sec. VI-B) did: count
co-occurrences of neighbouring room categories and of room categories with property values, add Laplace
smoothing, normalise.

(Length: the learning of every ontology table from annotated maps, one counting convention
throughout; the COLD / floor-plan category mappings it needs live here too.)

Inputs are :class:`AnnotatedMap` objects -- rooms with a category label, an optional outline polygon and
place counts, plus the room adjacency -- built from the shared data by :func:`annotated_maps_from_cold`
(COLD ground truth + topological maps) and :func:`annotated_map_from_floorplan` (floor-plan XML).

What is learned (``alpha`` = Laplace pseudo-count, default 1):

* **connectivity** -- ``N[a, b]`` = number of adjacent room pairs with categories ``a, b``, counted in both
  orientations (so a same-category pair adds 2 to ``N[a, a]``); a room without a category (a printer
  area, an elevator) is passed through: the rooms around it count as adjacent (:func:`category_edges`);
  ``phi_rc`` is the exponentiated PMI
  ``J[a, b] / (m[a] m[b])`` of the smoothed joint ``J = (N + alpha_c) / sum(N + alpha_c)`` (``alpha_c``
  = ``connectivity_alpha``, default 0.1, choose it with :func:`select_connectivity_alpha` by
  leave-one-floor-out): a normalised association that does not re-apply the category prior, with
  same-category pairs (``neutral_pairs``, default every category: a room mapped in pieces) not penalised (:func:`connectivity_table`).  ``"joint"`` keeps
  the former table ``J`` itself.
* **shape**, **size** -- from the room outline with the paper's rectangle rules (:func:`shape_of`,
  :func:`size_of`, on ``cv2.minAreaRect``); **doorway** -- per room category, doorway places adjacent to the
  room's places vs. the room's own places (COLD only).  Each row: ``(counts + alpha) / sum``; the
  ``default`` row is the same over the pooled counts of all categories; categories without any observation
  get no row (they use the default).
* **priors** -- room counts per category, ``(n + alpha) / sum``.

Output is an :class:`~semgraph.ontology.Ontology` that passes validation (``save_ontology`` writes it).
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import poisson

from semgraph.ontology.counts import DEFAULT_MAX_COUNT, detection_likelihood
from semgraph.ontology.loader import validate_ontology
from semgraph.ontology.schema import (
    Category,
    Connectivity,
    Detector,
    Ontology,
    PropertySpec,
    normalize_name,
)

__all__ = [
    "AnnotatedMap",
    "AnnotatedRoom",
    "COLD_TO_OFFICE",
    "COLD_UNCATEGORISED",
    "FLOORPLAN_TO_OFFICE",
    "UnmappedCategoryError",
    "cold_category",
    "CooccurrenceCounts",
    "annotated_map_from_floorplan",
    "annotated_maps_from_cold",
    "CONNECTIVITY_MODELS",
    "RoomObservation",
    "connectivity_heldout_loglik",
    "connectivity_table",
    "count_cooccurrences",
    "category_edges",
    "UNSCORED_ROOMS",
    "learn_appearance_objects",
    "DetectionRecord",
    "detector_log_likelihood",
    "fit_detector",
    "learn_detectors",
    "learned_detectors",
    "with_detectors",
    "with_prior_detectors",
    "COUNT_MODELS",
    "count_model_heldout_loglik",
    "select_count_model",
    "learn_connectivity",
    "learn_ontology",
    "rectangle_dims",
    "shape_of",
    "select_connectivity_alpha",
    "with_connectivity",
    "select_connectivity_alpha_across_buildings",
    "CROSS_BUILDING_ALPHA_GRID",
    "size_of",
]

SHAPE_VALUES = ("elongated", "rectangular", "square")
SIZE_VALUES = ("small", "medium", "large")
DOORWAY_VALUES = ("doorway", "no_doorway")

#: COLD room codes -> categories of ``semgraph/data/ontology/office.yaml``.  Every COLD code is either here or in
#: :data:`COLD_UNCATEGORISED` (with the reason); :func:`cold_category` fails on any other code.  Codes
#: mapped with a reason: ``MPO`` / ``LO`` (multi-person / large office) -> double office (COLD's own
#: ``categories/full.yaml`` puts them in one class, the office for more than one person); ``LMR`` / ``CF``
#: -> conference hall; ``TR`` (terminal room) and ``LAB`` (generic lab) -> computer lab; ``OF``
#: (office of unspecified kind) -> single office, the most frequent office kind in COLD; ``ST``
#: (stairs) -> hallway (``full.yaml`` groups stairs with corridors: a passage).
COLD_TO_OFFICE: dict[str, str] = {
    "CR": "hallway",
    "ST": "hallway",
    "AT": "anteroom",
    "BA": "bathroom",
    "KT": "kitchen",
    "MR": "meeting_room",
    "LMR": "conference_hall",
    "CF": "conference_hall",
    "1PO": "single_office",
    "OF": "single_office",
    "2PO": "double_office",
    "MPO": "double_office",
    "LO": "double_office",
    "PRO": "professors_office",
    "RL": "robot_lab",
    "TR": "computer_lab",
    "LAB": "computer_lab",
}

#: COLD codes deliberately given no room category of the office ontology, with the reason.  Such rooms
#: are mapped and simulated (the world model gives them looks and objects) but not scored; reports
#: count them per code.
COLD_UNCATEGORISED: dict[str, str] = {
    "DW": "doorway region: the model treats doorways as a place property (doorway / no doorway), not as rooms",
    "UN": "unknown: nodes without a room label",
    "OC": "occluded: nodes whose view is blocked",
    "EV": "elevator cabin (about 2 x 2 m): none of the paper's 11 room categories; not scored",
    "PT": "printer room: a service room outside the paper's 11 room categories; not scored",
    "PA": "printer area (a printer niche of a corridor): outside the paper's 11 room categories; not scored",
    "UT": "utility room: outside the paper's 11 room categories; not scored",
    "WS": "workshop: outside the paper's 11 room categories; not scored",
    "LR": "living room (a home mock-up of COLD Stockholm floor 7): outside the paper's 11 office categories; not scored",
}


class UnmappedCategoryError(ValueError):
    """A data-set room code that maps to no ontology category and is not documented as uncategorised."""


def cold_category(code: str, where: str = "", category_map: Mapping[str, str | None] | None = None) -> str | None:
    """Ontology category of a COLD room ``code`` (``category_map``, default :data:`COLD_TO_OFFICE`), ``None``
    for the codes of :data:`COLD_UNCATEGORISED`; raises :class:`UnmappedCategoryError` naming the code
    (and ``where``) for any other code."""
    cmap = COLD_TO_OFFICE if category_map is None else category_map
    if code in cmap:
        return cmap[code]
    if code in COLD_UNCATEGORISED:
        return None
    raise UnmappedCategoryError(
        f"{where + ': ' if where else ''}COLD room code {code!r} maps to no ontology category; add it to "
        f"semgraph.ontology.learning.COLD_TO_OFFICE (or to COLD_UNCATEGORISED with the reason). Known: "
        f"{', '.join(sorted(cmap))}; uncategorised: {', '.join(sorted(COLD_UNCATEGORISED))}")


#: Floor-plan labels -> categories of ``semgraph/data/ontology/office.yaml`` (labels not listed are dropped).
FLOORPLAN_TO_OFFICE: dict[str, str] = {
    "CORRIDOR": "hallway",
    "HALL": "hallway",
    "ENTRANCE": "anteroom",
    "LOBBY": "anteroom",
    "BATHROOM": "bathroom",
    "WASHROOM": "bathroom",
    "KITCHEN": "kitchen",
    "CAFETERIA": "kitchen",
    "CONFERENCE ROOM": "meeting_room",
    "CONFERENCE": "meeting_room",
    "CONFERENCE HALL": "conference_hall",
    "OFFICE": "single_office",
    "SHARED OFFICE": "double_office",
    "EXECUTIVE OFFICE": "professors_office",
    "LAB": "computer_lab",
}


# --------------------------------------------------------------------------------------------------
# geometry rules (paper, Sec. VII-A)


def rectangle_dims(polygon) -> tuple[float, float]:
    """``(short, long)`` edge lengths (polygon units, metres here) of the minimum-area rectangle
    (``cv2.minAreaRect``) fitted to an ``(N, 2)`` outline."""
    import cv2

    pts = np.asarray(polygon, dtype=np.float32).reshape(-1, 2)
    if len(pts) < 3:
        raise ValueError(f"an outline needs at least 3 points, got {len(pts)}")
    (_c, (w, h), _a) = cv2.minAreaRect(pts)
    return (float(min(w, h)), float(max(w, h)))


def shape_of(polygon) -> str:
    """Room shape from the fitted rectangle's length ratio r = short / long: ``elongated`` for r in (0, 0.4],
    ``rectangular`` for (0.4, 0.8), ``square`` for [0.8, 1] (rules of
    :func:`semgraph.properties.room_geometry.shape_label`)."""
    from semgraph.properties.room_geometry import shape_label

    short, long_ = rectangle_dims(polygon)
    if long_ <= 0.0 or short <= 0.0:
        raise ValueError("degenerate outline (zero-size rectangle)")
    return shape_label(min(1.0, short / long_))


def size_of(polygon) -> str:
    """Room size from the fitted rectangle's longest edge L (m): ``small`` for [0, 3), ``medium`` [3, 5),
    ``large`` [5, inf) (rules of :func:`semgraph.properties.room_geometry.size_label`)."""
    from semgraph.properties.room_geometry import size_label

    _short, long_ = rectangle_dims(polygon)
    if long_ <= 0.0:
        raise ValueError("degenerate outline (zero-size rectangle)")
    return size_label(long_)


# --------------------------------------------------------------------------------------------------
# annotated maps


@dataclass
class AnnotatedRoom:
    """A room of an annotated map: ``category`` (dataset label), optional ``polygon`` ``(N, 2)`` metres, and
    place counts (``n_places`` own places, ``n_doorway_places`` doorway places adjoining it; 0 when unknown)."""

    id: str
    category: str
    polygon: np.ndarray | None = None
    n_places: int = 0
    n_doorway_places: int = 0


@dataclass
class AnnotatedMap:
    """Rooms and their adjacency (``edges``: pairs of room ids, doorways already merged away)."""

    name: str
    rooms: dict[str, AnnotatedRoom]
    edges: set[frozenset] = field(default_factory=set)
    source: str = ""
    #: Readable names of the dataset labels (e.g. COLD ``"KT"`` -> ``"kitchen"``), used for native categories.
    label_names: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for e in self.edges:
            if len(e) != 2 or not all(r in self.rooms for r in e):
                raise ValueError(f"map {self.name}: edge {sorted(e)} must join two distinct rooms of the map")


def annotated_maps_from_cold(
    building: str = "Stockholm",
    floors: Sequence[str | int] | None = None,
    sequences: Iterable[str] | None = None,
) -> list[AnnotatedMap]:
    """One :class:`AnnotatedMap` per COLD ground-truth map (``floorN`` / ``seqN``).

    Rooms are the ground-truth rooms of ``labels.json`` (without doorway rooms; category = the COLD code of
    the room id, polygon = the outline).  Edges are the union, over the map's topological sequences, of
    :meth:`~semgraph.datasets.cold.ColdTopoMap.room_graph` with doorways merged and placeholders left out,
    so each adjacent pair counts once per floor.  Place counts are summed over the sequences
    (non-placeholder nodes).
    """
    from semgraph.datasets import cold

    keys = [cold.groundtruth_key(building, f) for f in floors] if floors else cold.list_groundtruth(building)
    seqs = list(sequences) if sequences is not None else cold.list_sequences(building)
    out = []
    for key in keys:
        gt = cold.load_groundtruth(building, key, load_image=False)
        rooms = {
            rid: AnnotatedRoom(rid, r.category, r.polygon)
            for rid, r in gt.rooms.items()
            if r.category != "DW"
        }
        edges: set[frozenset] = set()
        used = []
        for s in seqs:
            if cold.groundtruth_key(building, s) != key:
                continue
            m = cold.load_topomap(building, s)
            used.append(s)
            for a, b in m.room_graph(merge_doorways=True, include_placeholders=False).edges():
                if a in rooms and b in rooms:
                    edges.add(frozenset((a, b)))
            pg = m.graph
            for nid, node in m.nodes.items():
                if node.is_placeholder:
                    continue
                rid = m.node_room[nid]
                if node.category == "DW" or cold.parse_room_id(rid).category == "DW":
                    adj = {m.node_room[n] for n in pg.neighbors(nid) if not m.nodes[n].is_placeholder}
                    for r in adj:
                        if r in rooms:
                            rooms[r].n_doorway_places += 1
                elif rid in rooms:
                    rooms[rid].n_places += 1
        names = {r.category: cold.CODE_NAMES.get(r.category, r.category) for r in rooms.values()}
        out.append(
            AnnotatedMap(f"COLD {building} {key}", rooms, edges, f"cold/{building}/{key} + {len(used)} sequences", names)
        )
    return out


def annotated_map_from_floorplan(plan) -> AnnotatedMap:
    """:class:`AnnotatedMap` of a :class:`~semgraph.datasets.floorplans.FloorPlan`: every space is a room
    (category = its label, polygon unless degenerate), edges = portals."""
    rooms = {
        sid: AnnotatedRoom(sid, s.label, None if s.degenerate else s.polygon) for sid, s in plan.spaces.items()
    }
    edges = {frozenset((p.a, p.b)) for p in plan.portals if p.a != p.b}
    return AnnotatedMap(f"floorplan {plan.name}", rooms, edges, source=str(plan.path.name))


# --------------------------------------------------------------------------------------------------
# counting


@dataclass
class CooccurrenceCounts:
    """Raw counts in ``categories`` order: ``connectivity`` ``(n, n)`` (both orientations), ``properties``
    name -> ``(n, n_values)``, ``rooms`` ``(n,)``."""

    categories: list[str]
    connectivity: np.ndarray
    properties: dict[str, np.ndarray]
    rooms: np.ndarray
    property_values: dict[str, tuple[str, ...]]
    n_maps: int = 0
    n_skipped_polygons: int = 0


def _map_category(label: str, category_map: Mapping[str, str | None] | None) -> str | None:
    if category_map is None:
        return label
    return category_map.get(label)


#: how :func:`count_cooccurrences` treats the edges of rooms without a category (a printer area, an
#: elevator): ``"pass-through"`` -- the area is passed through, so the categorised rooms around it (around
#: a connected group of such areas) are adjacent to each other; ``"drop"`` -- its edges are dropped (the
#: rule before 2026-12-25, under which COLD Stockholm's anterooms, reached from the corridor through the
#: printer area, looked as if they only ever touched bathrooms)
UNSCORED_ROOMS = ("pass-through", "drop")


def category_edges(m: AnnotatedMap, categories: Mapping[str, str | None], *, unscored: str = "pass-through"
                   ) -> set[frozenset]:
    """Adjacent pairs of *categorised* rooms of map ``m`` (``categories``: room id -> category or None).

    With ``unscored="pass-through"`` (:data:`UNSCORED_ROOMS`), every connected group of uncategorised
    rooms joins the categorised rooms around it pairwise (each pair once per map, also when they are
    adjacent directly as well); with ``"drop"`` the edges of uncategorised rooms are left out.

    >>> rooms = {k: AnnotatedRoom(k, k.upper()) for k in ("at", "pt", "cr", "ba")}
    >>> m = AnnotatedMap("m", rooms, {frozenset(e) for e in [("ba", "at"), ("at", "pt"), ("pt", "cr")]})
    >>> cats = {"at": "anteroom", "pt": None, "cr": "hallway", "ba": "bathroom"}
    >>> sorted(sorted(e) for e in category_edges(m, cats))
    [['at', 'ba'], ['at', 'cr']]
    >>> sorted(sorted(e) for e in category_edges(m, cats, unscored="drop"))
    [['at', 'ba']]
    """
    if unscored not in UNSCORED_ROOMS:
        raise ValueError(f"unscored rooms must be one of {UNSCORED_ROOMS}, got {unscored!r}")
    scored = {r for r, c in categories.items() if c is not None}
    out = {frozenset(e) for e in m.edges if set(e) <= scored}
    if unscored == "drop":
        return out
    import itertools

    import networkx as nx

    g = nx.Graph(tuple(e) for e in m.edges)
    for group in nx.connected_components(g.subgraph(r for r in g if r not in scored)):
        around = sorted({n for r in group for n in g[r] if n in scored})
        out |= {frozenset(pair) for pair in itertools.combinations(around, 2)}
    return out


def count_cooccurrences(
    maps: Sequence[AnnotatedMap],
    category_map: Mapping[str, str | None] | None = None,
    categories: Sequence[str] | None = None,
    properties: Sequence[str] = ("shape", "size", "doorway"),
    *,
    unscored_rooms: str = "pass-through",
) -> CooccurrenceCounts:
    """Count category adjacency, category-property co-occurrences and rooms per category.

    ``category_map`` maps dataset labels to target categories (labels missing from it, or mapped to
    ``None``, are not counted); without it the labels are used as they are.  ``categories`` fixes the
    category list / order (labels outside it are not counted); by default it is the sorted set of mapped
    labels seen.  Adjacency: :func:`category_edges` with ``unscored_rooms`` (the edges of rooms not
    counted pass through them by default, :data:`UNSCORED_ROOMS`).
    """
    mapped = []
    for m in maps:
        mapped.append({rid: _map_category(r.category, category_map) for rid, r in m.rooms.items()})
    if categories is None:
        categories = sorted({c for mm in mapped for c in mm.values() if c is not None})
    cats = list(categories)
    pos = {c: i for i, c in enumerate(cats)}
    n = len(cats)
    values = {"shape": SHAPE_VALUES, "size": SIZE_VALUES, "doorway": DOORWAY_VALUES}
    for p in properties:
        if p not in values:
            raise ValueError(f"cannot learn property {p!r} from maps (learnable: {', '.join(values)})")
    conn = np.zeros((n, n))
    props = {p: np.zeros((n, len(values[p]))) for p in properties}
    rooms = np.zeros(n)
    skipped = 0
    for m, mm in zip(maps, mapped):
        for rid, room in m.rooms.items():
            c = mm[rid]
            if c is None or c not in pos:
                continue
            i = pos[c]
            rooms[i] += 1
            if room.polygon is not None and ("shape" in props or "size" in props):
                try:
                    if "shape" in props:
                        props["shape"][i, SHAPE_VALUES.index(shape_of(room.polygon))] += 1
                    if "size" in props:
                        props["size"][i, SIZE_VALUES.index(size_of(room.polygon))] += 1
                except ValueError:
                    skipped += 1
            if "doorway" in props:
                props["doorway"][i, 0] += room.n_doorway_places
                props["doorway"][i, 1] += room.n_places
        known = {rid: (c if c in pos else None) for rid, c in mm.items()}
        for e in category_edges(m, known, unscored=unscored_rooms):
            a, b = sorted(e)
            ca, cb = mm[a], mm[b]
            conn[pos[ca], pos[cb]] += 1
            conn[pos[cb], pos[ca]] += 1
    return CooccurrenceCounts(cats, conn, props, rooms, {p: values[p] for p in properties}, len(maps), skipped)


def _round(x: float, digits: int = 6) -> float:
    return float(f"{x:.{digits}g}")


def _normalised_row(counts: np.ndarray, alpha: float) -> np.ndarray:
    row = counts + alpha
    return row / row.sum()


def _row_dict(values: Sequence[str], probs: np.ndarray) -> dict[str, float]:
    """Rounded probabilities; the largest entry absorbs the rounding so the row sums to 1 within 1e-9."""
    r = [_round(float(p)) for p in probs]
    k = int(np.argmax(probs))
    r[k] = _round(1.0 - (sum(r) - r[k]), 9)
    return dict(zip(values, r))


CONNECTIVITY_MODELS = ("pmi", "joint")


#: ``neutral_pairs`` value: every same-category pair (a room mapped in pieces -- a corridor, an office cut by a
#: false door -- links pieces of one category, which must not push each other apart)
SAME_CATEGORY = "same-category"


def _neutral_indices(neutral_pairs, categories: Sequence[str]) -> list[int]:
    cats = list(categories)
    if isinstance(neutral_pairs, str):
        if neutral_pairs != SAME_CATEGORY:
            raise ValueError(f"neutral_pairs must be pairs of categories or {SAME_CATEGORY!r}, got {neutral_pairs!r}")
        return list(range(len(cats)))
    return sorted({cats.index(a) for a, b in neutral_pairs if a == b and a in cats})


def _neutral_text(neutral_pairs) -> str:
    if isinstance(neutral_pairs, str):
        return "every same-category pair"
    return ", ".join("-".join(p) for p in neutral_pairs) or "none"


def connectivity_table(counts: np.ndarray, *, model: str = "pmi", alpha: float = 0.1,
                       neutral: Sequence[int] = ()) -> np.ndarray:
    """``(n, n)`` symmetric phi_rc from symmetric adjacency counts ``N`` (both orientations).

    ``model="pmi"``: the exponentiated pointwise mutual information of the categories at the two ends
    of a room-adjacency edge, ``J[a, b] / (m[a] m[b])`` with ``J = (N + alpha) / sum(N + alpha)`` and
    ``m`` its marginals: 1 = "as often as chance", > 1 favoured, < 1 disfavoured.  It is a pure
    association -- the category prior is not in it, so a link does not apply the prior again.  Rows of
    categories never seen at an edge are 1 (no information), and the entries ``(i, i)`` of
    ``neutral`` categories are at least 1 (e.g. hallway-hallway: a corridor mapped in pieces must not
    push its pieces apart).  ``model="joint"``: the joint ``J`` itself (the previous definition).
    """
    N = np.asarray(counts, dtype=float)
    if N.ndim != 2 or N.shape[0] != N.shape[1] or np.any(N < 0) or not np.allclose(N, N.T):
        raise ValueError(f"adjacency counts must be a symmetric non-negative (n, n) matrix, got shape {N.shape}")
    if not alpha > 0:
        raise ValueError(f"connectivity pseudo-count must be > 0, got {alpha}")
    if model not in CONNECTIVITY_MODELS:
        raise ValueError(f"connectivity model must be one of {CONNECTIVITY_MODELS}, got {model!r}")
    J = (N + alpha) / (N + alpha).sum()
    if model == "joint":
        return J
    m = J.sum(axis=1)
    phi = J / np.outer(m, m)
    unseen = N.sum(axis=1) == 0
    phi[unseen, :] = 1.0
    phi[:, unseen] = 1.0
    for i in neutral:
        phi[i, i] = max(phi[i, i], 1.0)
    return phi


def learn_connectivity(counts: CooccurrenceCounts, *, model: str = "pmi", alpha: float = 0.1,
                       neutral_pairs: Sequence[tuple[str, str]] | str = SAME_CATEGORY) -> Connectivity:
    """The ontology's :class:`~semgraph.ontology.schema.Connectivity` from co-occurrence counts
    (:func:`connectivity_table`; every pair listed explicitly, ``default`` = the smallest entry)."""
    cats = counts.categories
    neutral = _neutral_indices(neutral_pairs, cats)
    phi = connectivity_table(counts.connectivity, model=model, alpha=alpha, neutral=neutral)
    given_c: dict[str, dict[str, float]] = {}
    for i, a in enumerate(cats):
        for j in range(i, len(cats)):
            given_c.setdefault(a, {})[cats[j]] = _round(phi[i, j])
    what = ("exp(PMI) of the categories at the two ends of a room-adjacency edge, J(a,b) / (m(a) m(b)) with "
            f"J = (count + {alpha:g}) / total; unseen categories 1; neutral pairs "
            f"{_neutral_text(neutral_pairs)} at least 1") if model == "pmi" else (
        f"joint distribution of the categories at the two ends of a room-adjacency edge: (count + {alpha:g}) / total")
    return Connectivity(default=_round(float(phi.min())), given_category=given_c, description=what)


def connectivity_heldout_loglik(train: CooccurrenceCounts, test: CooccurrenceCounts, prior: np.ndarray, *,
                                model: str = "pmi", alpha: float = 0.1, neutral: Sequence[int] = ()) -> float:
    """Mean log P(category of b | category of a) over the held-out adjacent pairs of ``test`` (both
    orientations), where the model's prediction for a neighbour is ``prior(b) phi(a, b)`` normalised --
    what the conceptual map infers for an unobserved room linked to a known one.  Both counts must use
    the same category order; ``prior``: ``(n,)`` category prior of the training maps."""
    phi = connectivity_table(train.connectivity, model=model, alpha=alpha, neutral=neutral)
    pred = np.asarray(prior, dtype=float)[None, :] * phi
    pred = pred / pred.sum(axis=1, keepdims=True)
    N = test.connectivity
    if N.sum() == 0:
        return float("nan")
    return float((N * np.log(np.maximum(pred, 1e-300))).sum() / N.sum())


def select_connectivity_alpha(
    maps: Sequence[AnnotatedMap],
    category_map: Mapping[str, str | None] | None = None,
    categories: Sequence[str] | None = None,
    *,
    model: str = "pmi",
    grid: Sequence[float] = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0),
    neutral_pairs: Sequence[tuple[str, str]] | str = SAME_CATEGORY,
    unscored_rooms: str = "pass-through",
) -> tuple[float, dict[float, float]]:
    """Pseudo-count of the connectivity chosen by leave-one-map-out (e.g. leave-one-floor-out) held-out
    log-likelihood (:func:`connectivity_heldout_loglik`); returns ``(best alpha, {alpha: mean score})``.
    Needs at least two maps.  ``unscored_rooms``: see :func:`count_cooccurrences`."""
    if len(maps) < 2:
        raise ValueError("leave-one-map-out selection needs at least two annotated maps")
    if categories is None:
        categories = count_cooccurrences(maps, category_map, None, ()).categories
    scores: dict[float, list[float]] = {float(a): [] for a in grid}
    for k in range(len(maps)):
        train = count_cooccurrences([m for i, m in enumerate(maps) if i != k], category_map, categories, (),
                                    unscored_rooms=unscored_rooms)
        test = count_cooccurrences([maps[k]], category_map, categories, (), unscored_rooms=unscored_rooms)
        neutral = _neutral_indices(neutral_pairs, train.categories)
        prior = (train.rooms + 1.0) / (train.rooms + 1.0).sum()
        for a in scores:
            v = connectivity_heldout_loglik(train, test, prior, model=model, alpha=a, neutral=neutral)
            if np.isfinite(v):
                scores[a].append(v)
    mean = {a: float(np.mean(v)) if v else float("-inf") for a, v in scores.items()}
    best = max(mean, key=lambda a: (mean[a], -a))
    return best, mean


#: pseudo-counts :func:`select_connectivity_alpha_across_buildings` tries (wider than the floors' grid: a
#: building unlike the training one needs a flatter table)
CROSS_BUILDING_ALPHA_GRID = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0)


def select_connectivity_alpha_across_buildings(
    maps: Sequence[AnnotatedMap],
    other_buildings: Sequence[AnnotatedMap],
    category_map: Mapping[str, str | None] | None,
    other_category_map: Mapping[str, str | None] | None,
    categories: Sequence[str],
    *,
    model: str = "pmi",
    grid: Sequence[float] = CROSS_BUILDING_ALPHA_GRID,
    neutral_pairs: Sequence[tuple[str, str]] | str = SAME_CATEGORY,
    unscored_rooms: str = "pass-through",
) -> tuple[float, dict[float, float]]:
    """Pseudo-count of the connectivity learned on ``maps`` (all of them: e.g. the training floors of one
    building) chosen by how well it predicts the neighbours' categories in *other buildings*
    (``other_buildings``: one annotated map per building, labels mapped by ``other_category_map``): the
    mean over those buildings of :func:`connectivity_heldout_loglik` (buildings without an adjacent
    categorised pair are skipped).  Leave-one-floor-out (:func:`select_connectivity_alpha`) rewards a
    table as sharp as the training building's own habits -- its floors repeat one another -- while a
    robot is deployed in a building it has not seen.  Returns ``(best alpha, {alpha: mean score})``; a
    tie keeps the smaller alpha.

    >>> rooms = {k: AnnotatedRoom(k, c) for k, c in [("c", "CR"), ("a", "OF"), ("b", "OF"), ("k", "KT")]}
    >>> home = AnnotatedMap("home", rooms, {frozenset(e) for e in [("c", "a"), ("c", "b"), ("c", "k")]})
    >>> away = AnnotatedMap("away", rooms, {frozenset(e) for e in [("c", "a"), ("a", "k"), ("b", "k")]})
    >>> cmap = {"CR": "hallway", "OF": "office", "KT": "kitchen"}
    >>> best, scores = select_connectivity_alpha_across_buildings([home], [away], cmap, cmap,
    ...                                                           ["hallway", "kitchen", "office"])
    >>> best > 0.01 and scores[best] > scores[0.01]     # office-kitchen was never seen at home
    True
    """
    if not maps:
        raise ValueError("no training maps to learn the connectivity from")
    if not other_buildings:
        raise ValueError("selection across buildings needs at least one map of another building")
    cats = list(categories)
    train = count_cooccurrences(maps, category_map, cats, (), unscored_rooms=unscored_rooms)
    neutral = _neutral_indices(neutral_pairs, cats)
    prior = (train.rooms + 1.0) / (train.rooms + 1.0).sum()
    tests = [count_cooccurrences([m], other_category_map, cats, (), unscored_rooms=unscored_rooms) for m in other_buildings]
    tests = [t for t in tests if t.connectivity.sum() > 0]
    if not tests:
        raise ValueError("no map of the other buildings has an adjacent pair of categorised rooms")
    mean = {float(a): float(np.mean([connectivity_heldout_loglik(train, t, prior, model=model, alpha=a, neutral=neutral)
                                     for t in tests])) for a in grid}
    best = max(mean, key=lambda a: (mean[a], -a))
    return best, mean


def learn_ontology(
    maps: Sequence[AnnotatedMap],
    category_map: Mapping[str, str | None] | None = None,
    categories: Sequence[str] | None = None,
    properties: Sequence[str] = ("shape", "size", "doorway"),
    alpha: float = 1.0,
    name: str = "learned",
    base: Ontology | None = None,
    category_synonyms: Mapping[str, Sequence[str]] | None = None,
    description: str | None = None,
    connectivity_model: str = "pmi",
    connectivity_alpha: float = 0.1,
    neutral_pairs: Sequence[tuple[str, str]] | str = SAME_CATEGORY,
    unscored_rooms: str = "pass-through",
) -> Ontology:
    """Learn an ontology from annotated maps (see the module docstring for the exact counting rules).

    ``base``: an ontology to start from -- its categories (order, taxonomy, synonyms), objects, assertion
    model and other properties are kept; the learned connectivity, priors and learned properties replace
    its own.  Without ``base`` the categories are the mapped labels (``normalize_name`` of them when no
    ``category_map`` is given) and the result has no objects.  ``alpha`` > 0 is the Laplace pseudo-count
    of the property tables and priors; the connectivity is :func:`learn_connectivity` with
    ``connectivity_model``, ``connectivity_alpha`` and ``neutral_pairs``, from the adjacencies of
    :func:`count_cooccurrences` with ``unscored_rooms``.
    """
    if alpha <= 0:
        raise ValueError(f"alpha (Laplace pseudo-count) must be > 0, got {alpha}")
    if not maps:
        raise ValueError("no annotated maps to learn from")
    if base is not None and categories is None:
        categories = base.category_names
    cmap = category_map
    if cmap is None and base is None:
        names = {lab: nm for m in maps for lab, nm in m.label_names.items()}
        labels = sorted({r.category for m in maps for r in m.rooms.values()})
        cmap = {lab: normalize_name(names.get(lab, lab)) for lab in labels}
    counts = count_cooccurrences(maps, cmap, categories, properties, unscored_rooms=unscored_rooms)
    cats = counts.categories
    if not cats:
        raise ValueError("no room of the maps maps to a category")
    if counts.rooms.sum() == 0:
        raise ValueError("no room of the maps has one of the requested categories")

    connectivity = learn_connectivity(counts, model=connectivity_model, alpha=connectivity_alpha,
                                      neutral_pairs=neutral_pairs)

    # properties
    learned_props: dict[str, PropertySpec] = {}
    for pname, tab in counts.properties.items():
        vals = list(counts.property_values[pname])
        default = _row_dict(vals, _normalised_row(tab.sum(axis=0), alpha))
        rows = {cats[i]: _row_dict(vals, _normalised_row(tab[i], alpha)) for i in range(len(cats)) if tab[i].sum() > 0}
        learned_props[pname] = PropertySpec(
            pname,
            vals,
            default,
            rows,
            description=f"learned: (count + {alpha:g}) / row total; default from the pooled counts",
        )

    priors = _normalised_row(counts.rooms, alpha)
    prior_vals = list(_row_dict(cats, priors).values())

    syn = {k: list(v) for k, v in (category_synonyms or {}).items()}
    if base is not None:
        categories_out = {}
        for (n, c), p in zip(base.categories.items(), prior_vals):
            categories_out[n] = Category(n, c.label, list(c.is_a), list(c.synonyms), p, c.description)
        properties_out = {**{k: v for k, v in base.properties.items()}, **learned_props}
    else:
        if cmap is not None:
            for lab, c in cmap.items():
                if c is not None and normalize_name(lab) != normalize_name(c):
                    syn.setdefault(c, []).append(lab)
        categories_out = {c: Category(c, synonyms=sorted(set(syn.get(c, [])) - {c}), prior=p) for c, p in zip(cats, prior_vals)}
        properties_out = learned_props

    provenance = {
        "learned_by": "semgraph.ontology.learning.learn_ontology",
        "date": _dt.date.today().isoformat(),
        "alpha": alpha,
        "maps": [m.source or m.name for m in maps],
        "rooms_per_category": {c: int(k) for c, k in zip(cats, counts.rooms)},
        "adjacent_pairs": int(counts.connectivity.sum() // 2),
        "connectivity": {"model": connectivity_model, "alpha": connectivity_alpha,
                         "neutral_pairs": _neutral_text(neutral_pairs), "unscored_rooms": unscored_rooms},
        "outlines_skipped": counts.n_skipped_polygons,
    }
    if base is not None:
        provenance["base"] = base.name
        provenance["base_provenance"] = base.provenance
    onto = Ontology(
        name=name,
        categories=categories_out,
        properties=properties_out,
        objects=dict(base.objects) if base is not None else {},
        connectivity=connectivity,
        assertions=base.assertions if base is not None else None,
        abstract_categories=dict(base.abstract_categories) if base is not None else {},
        object_defaults_rate=base.object_defaults_rate if base is not None else None,
        object_defaults_detector=base.object_defaults_detector if base is not None else None,
        provenance=provenance,
        description=description or f"learned from {len(maps)} annotated maps",
    )
    return validate_ontology(onto)


# --------------------------------------------------------------------------------------------------
# appearance and object tables from annotated rooms


#: object-count models of :func:`learn_appearance_objects`
COUNT_MODELS = ("poisson", "histogram")


@dataclass(frozen=True)
class RoomObservation:
    """What the annotation of one training room says: its ontology ``category``, its general
    ``appearance`` value (or ``None``) and its object ``counts`` ``{class: n}`` (classes left out: 0)."""

    category: str
    appearance: str | None
    counts: Mapping[str, int]


def learn_appearance_objects(base: Ontology, rooms: Sequence[RoomObservation], *, alpha: float = 2.0,
                             name: str | None = None, source: str = "", count_model: str = "poisson",
                             count_alpha: float | None = None) -> Ontology:
    """``base`` with P(appearance | category) and the object count models re-estimated from annotated rooms.

    Per category with ``n`` annotated rooms (conjugate updates, ``base`` acting as ``alpha`` pseudo-rooms):
    appearance row ``(counts + alpha * base_row) / (n + alpha)``; objects, by ``count_model``:

    * ``"poisson"``: rate ``lambda = (sum of counts + alpha * base_lambda) / (n + alpha)`` (a Gamma prior
      of mean ``base_lambda`` worth ``alpha`` rooms);
    * ``"histogram"``: an explicit count distribution ``P(k) = (rooms with k + alpha * base_pmf(k)) /
      (n + alpha)`` (a Dirichlet prior of mean ``base``'s count distribution worth ``alpha`` rooms), over
      k = 0 .. the larger of the largest count seen + 1 and the base's 99.9 % quantile (the base's mass
      beyond goes on the last k) -- it can say "one computer per person", which a Poisson cannot
      (its variance equals its mean); :func:`select_count_model` chooses between them on held-out rooms.

    ``count_alpha`` (default ``alpha``) is the prior weight of the object models.  Categories without
    annotated rooms keep ``base``'s values.  The detector models and everything else are kept.
    ``source`` is recorded in the provenance.
    """
    import copy
    import math

    from semgraph.ontology.schema import ObjectRate, ObjectSpec

    if alpha <= 0:
        raise ValueError(f"alpha (prior weight in rooms) must be > 0, got {alpha}")
    if count_model not in COUNT_MODELS:
        raise ValueError(f"count_model must be one of {COUNT_MODELS}, got {count_model!r}")
    a_obj = float(alpha if count_alpha is None else count_alpha)
    if a_obj <= 0:
        raise ValueError(f"count_alpha (prior weight in rooms) must be > 0, got {count_alpha}")
    cats = base.category_names
    n = np.zeros(len(cats))
    for r in rooms:
        n[base.category_index(r.category)] += 1
    onto = copy.deepcopy(base)
    if "appearance" in base.property_names:
        vals = base.property_values("appearance")
        table = np.asarray(base.property_table("appearance"), dtype=float)
        table = table / table.sum(axis=1, keepdims=True)
        counts = np.zeros_like(table)
        for r in rooms:
            if r.appearance is not None:
                counts[base.category_index(r.category), base.value_index("appearance", r.appearance)] += 1
        spec = onto.properties["appearance"]
        rows = dict(spec.given_category)
        for i, c in enumerate(cats):
            k = counts[i].sum()
            if k > 0:
                rows[c] = _row_dict(vals, (counts[i] + alpha * table[i]) / (k + alpha))
        onto.properties["appearance"] = PropertySpec("appearance", list(vals), dict(spec.default), rows,
                                                     description=f"(room looks + {alpha:g} x base row) / (n + {alpha:g}) "
                                                                 f"per category; base: {base.name}")
    for o in base.object_names:
        lam0 = np.asarray(base.object_rate(o), dtype=float)
        tot = np.zeros(len(cats))
        for r in rooms:
            tot[base.category_index(r.category)] += int(r.counts.get(o, 0))
        old = onto.objects[o]
        given = dict(old.given_category)
        for i, c in enumerate(cats):
            if n[i] == 0:
                continue
            prior = lam0[i] if math.isfinite(lam0[i]) else 10.0
            if count_model == "poisson":
                given[c] = ObjectRate(lam=_round((tot[i] + a_obj * prior) / (n[i] + a_obj)))
                continue
            seen = [int(r.counts.get(o, 0)) for r in rooms if r.category == c]
            base_pmf = base.object_count_distribution(o, c)
            base_rate = ObjectRate(lam=prior) if base_pmf is None else ObjectRate(counts=tuple(base_pmf))
            top = max(max(seen) + 1, len(base_pmf) - 1 if base_pmf is not None else int(poisson.ppf(0.999, prior)))
            pmf = a_obj * base_rate.count_pmf(top) + np.bincount(seen, minlength=top + 1)[:top + 1]
            pmf = pmf / pmf.sum()
            given[c] = ObjectRate(counts=tuple(_round(float(q), 8) for q in pmf))
        onto.objects[o] = ObjectSpec(old.name, old.default, given, old.detector, old.label, list(old.synonyms),
                                     old.description)
    onto.name = name or f"{base.name}_objects"
    onto.provenance = {**base.provenance, "appearance_objects": {
        "learned_by": "semgraph.ontology.learning.learn_appearance_objects", "alpha_rooms": alpha,
        "count_model": count_model, "count_alpha_rooms": a_obj,
        "source": source, "rooms_per_category": {c: int(k) for c, k in zip(cats, n) if k > 0}}}
    onto.clear_cache()
    return validate_ontology(onto)


def count_model_heldout_loglik(train: Sequence[RoomObservation], test: Sequence[RoomObservation], base: Ontology,
                               *, count_model: str, alpha: float = 2.0) -> float:
    """Mean log P(the object counts of a ``test`` room | its category) (nats per room, all object
    classes) under the count model of ``count_model`` learned on ``train`` from ``base``."""
    onto = learn_appearance_objects(base, train, count_alpha=alpha, count_model=count_model)
    tables: dict[str, np.ndarray] = {}
    total = 0.0
    for r in test:
        i = onto.category_index(r.category)
        for o in onto.object_names:
            k = int(r.counts.get(o, 0))
            T = tables.get(o)
            if T is None or T.shape[1] <= k + 1:
                T = tables[o] = onto.object_count_table(o, max(32, 2 * k + 2))
            total += float(np.log(max(T[i, k], 1e-300)))
    return total / max(len(test), 1)


def select_count_model(rooms_by_floor: Mapping[str, Sequence[RoomObservation]], base: Ontology, *,
                       alphas: Sequence[float] = (1.0, 2.0, 5.0, 10.0),
                       models: Sequence[str] = COUNT_MODELS) -> tuple[str, float, dict[str, float]]:
    """The count model (:data:`COUNT_MODELS`) and prior weight ``alpha`` (rooms) with the best
    leave-one-floor-out held-out log likelihood of the rooms' object counts
    (:func:`count_model_heldout_loglik`, averaged over the folds; on a tie the earlier candidate in
    ``models`` x ``alphas`` order).  Needs rooms of at least two floors.  Returns
    ``(model, alpha, scores)`` with ``scores["<model> alpha=<a>"]`` in nats per room."""
    floors = [f for f, rs in rooms_by_floor.items() if rs]
    if len(floors) < 2:
        raise ValueError(f"count-model selection needs rooms of at least two floors, got {floors}")
    scores: dict[str, float] = {}
    best: tuple[float, str, float] | None = None
    for model in models:
        if model not in COUNT_MODELS:
            raise ValueError(f"unknown count model {model!r}; known: {COUNT_MODELS}")
        for a in alphas:
            folds = [count_model_heldout_loglik([r for g in floors if g != f for r in rooms_by_floor[g]],
                                                rooms_by_floor[f], base, count_model=model, alpha=float(a))
                     for f in floors]
            v = float(np.mean(folds))
            scores[f"{model} alpha={a:g}"] = v
            if best is None or v > best[0] + 1e-9:
                best = (v, model, float(a))
    assert best is not None
    return best[1], best[2], scores


# --------------------------------------------------------------------------------------------------
# object detector models from searched training rooms


@dataclass(frozen=True)
class DetectionRecord:
    """One search of one training room for one object class: ``present`` instances of ``object_class``
    really in the room (the world's truth) and ``detected`` distinct instances the robot's object map put
    there (what the conceptual map receives as "``detected`` seen", :meth:`ConceptualMap.observe_objects`)."""

    object_class: str
    present: int
    detected: int


def detector_log_likelihood(pairs: Mapping[tuple[int, int], int], true_positive: float, true_negative: float,
                            max_count: int = DEFAULT_MAX_COUNT) -> float:
    """``sum count * log p(detected | present)`` over ``{(present, detected): count}`` under the detector
    model of :func:`~semgraph.ontology.counts.detection_likelihood` (nats; ``present`` above
    ``max_count`` is taken as ``max_count``)."""
    liks = {d: detection_likelihood(int(d), true_positive, true_negative, max_count) for d in {d for _, d in pairs}}
    return sum(k * float(np.log(max(liks[d][min(int(n), max_count)], 1e-300))) for (n, d), k in pairs.items())


def fit_detector(records: Iterable[DetectionRecord], prior: Detector, *, prior_weight: float = 2.0,
                 max_count: int = DEFAULT_MAX_COUNT) -> Detector:
    """The detector model (true-positive / true-negative probabilities) of one object class that best
    explains ``records``: the maximum a-posteriori estimate under the conceptual map's own observation
    model (:func:`~semgraph.ontology.counts.detection_likelihood`: each present instance found
    independently with ``true_positive``, false alarms with P(none) = ``true_negative``), with a Beta prior
    on each probability of mean ``prior``'s value worth ``prior_weight`` observations (pseudo-counts
    ``prior_weight * p`` and ``prior_weight * (1 - p)``; with no records the prior's values come back).
    Both probabilities stay within [0.01, 0.999]."""
    from collections import Counter

    from scipy.optimize import minimize

    if prior_weight < 0:
        raise ValueError(f"prior_weight (observations) must be >= 0, got {prior_weight}")
    pairs = Counter((int(r.present), int(r.detected)) for r in records)
    if any(n < 0 or d < 0 for n, d in pairs):
        raise ValueError("present and detected counts must be >= 0")
    lo, hi = 0.01, 0.999
    p0 = np.clip([prior.true_positive, prior.true_negative], lo, hi)
    if not pairs:
        return Detector(float(prior.true_positive), float(prior.true_negative))

    def loss(x: np.ndarray) -> float:
        tp, tn = float(x[0]), float(x[1])
        lp = prior_weight * float(np.sum(p0 * np.log([tp, tn]) + (1 - p0) * np.log([1 - tp, 1 - tn])))
        return -(detector_log_likelihood(pairs, tp, tn, max_count) + lp)

    res = minimize(loss, p0, method="L-BFGS-B", bounds=[(lo, hi), (lo, hi)])
    tp, tn = (float(v) for v in np.clip(res.x, lo, hi))
    return Detector(_round(tp, 4), _round(tn, 4))


def with_connectivity(onto: Ontology, connectivity: Connectivity, provenance: Mapping | None = None) -> Ontology:
    """A copy of ``onto`` with another room connectivity (e.g. learned with another pseudo-count, for a
    comparison); its provenance entry ``"connectivity"`` becomes ``provenance`` (None: unchanged)."""
    import copy

    out = copy.deepcopy(onto)
    out.connectivity = connectivity
    if provenance is not None:
        out.provenance = {**(onto.provenance or {}), "connectivity": dict(provenance)}
    out.clear_cache()
    return validate_ontology(out)


def with_detectors(onto: Ontology, detectors: Mapping[str, Detector], provenance: Mapping | None = None) -> Ontology:
    """A copy of ``onto`` whose object classes in ``detectors`` use those detector models; its provenance
    entry ``"detectors"`` becomes ``provenance`` (None: removed)."""
    import copy
    import dataclasses

    out = copy.deepcopy(onto)
    for o, det in detectors.items():
        out.objects[o] = dataclasses.replace(out.objects[o], detector=det)
    out.provenance = {k: v for k, v in (onto.provenance or {}).items() if k != "detectors"}
    if provenance is not None:
        out.provenance["detectors"] = dict(provenance)
    out.clear_cache()
    return validate_ontology(out)


def learn_detectors(base: Ontology, records: Sequence[DetectionRecord], *, prior_weight: float = 2.0,
                    name: str | None = None, source: str = "", max_count: int = DEFAULT_MAX_COUNT) -> Ontology:
    """``base`` with each object class's detector model re-estimated from searched training rooms
    (:func:`fit_detector`, ``base``'s detector of the class as the prior).  Classes without records
    keep theirs; everything else is kept.  The provenance records, per class, the searches, the
    instances present and detected and the prior and fitted probabilities; ``source`` says where the
    records come from (:func:`with_detectors` applies the same detectors to another ontology)."""
    by_class: dict[str, list[DetectionRecord]] = {}
    for r in records:
        by_class.setdefault(base.resolve_object(r.object_class), []).append(r)
    fitted, per_class = {}, {}
    for o, recs in sorted(by_class.items()):
        prior = base.detector(o)
        det = fitted[o] = fit_detector(recs, prior, prior_weight=prior_weight, max_count=max_count)
        per_class[o] = {"searches": len(recs), "present": int(sum(r.present for r in recs)),
                        "detected": int(sum(r.detected for r in recs)),
                        "searches_with_none_present": int(sum(r.present == 0 for r in recs)),
                        "prior": [prior.true_positive, prior.true_negative],
                        "fitted": [det.true_positive, det.true_negative]}
    onto = with_detectors(base, fitted, {
        "learned_by": "semgraph.ontology.learning.learn_detectors (MAP, Beta prior = the base detector)",
        "prior_weight_observations": prior_weight, "source": source, "per_class": per_class})
    onto.name = name or base.name
    return onto


def learned_detectors(onto: Ontology) -> dict[str, Detector]:
    """The detector models :func:`learn_detectors` fitted into ``onto`` (from its provenance; empty when none)."""
    learned = (onto.provenance or {}).get("detectors", {}).get("per_class", {})
    return {o: Detector(*map(float, e["fitted"])) for o, e in learned.items()}


def with_prior_detectors(onto: Ontology) -> Ontology:
    """``onto`` with the detector models it had before :func:`learn_detectors` (the priors its provenance
    records per class); ``onto`` itself when it holds no learned detectors.  For comparing the learned
    detectors with the base ontology's on the same maps."""
    learned = (onto.provenance or {}).get("detectors", {}).get("per_class", {})
    if not learned:
        return onto
    return with_detectors(onto, {o: Detector(*map(float, e["prior"])) for o, e in learned.items()})
