"""Semantic navigation goals: "go to the kitchen" (Hwang et al. 2018, Sec. IV-B; Pronobis & Jensfelt 2012).

The target of a category
------------------------
A category name is resolved through the ontology: a concrete category, its label or a synonym
("kitchenette" -> kitchen) gives one category; an abstract class ("office") gives all its concrete
descendants, and the probability of the class is the **sum** over them.

Candidates are

* every explored room ``r`` with ``P_r = P(category(r) in S)`` from the conceptual map's posterior;
* every placeholder ``h`` (frontier of unexplored space) with ``P_h = P(h leads to a room of a
  category in S)``, the conceptual map's unexplored-space model (:func:`placeholder_probability`;
  for one category it equals :meth:`ConceptualMap.placeholder_categories`).

**Choice rule.**  Among the *reachable* candidates (a goal place in the graph and, when a start is
given, a path to it), let ``r*`` be the most probable room and ``h*`` the most probable placeholder.
The goal is ``h*`` when it exists and either ``P_h* > P_r*`` (exploring is more likely to reach the
category than any known room) or ``P_r* < min_probability`` (no explored room is likely enough, so
explore); otherwise it is ``r*`` -- also when ``r*`` is below ``min_probability`` but there is no
placeholder (then :attr:`NavigationGoal.confident` is False).  Ties go to the room.  All candidates
are returned ranked by probability (:attr:`NavigationGoal.alternatives`).

**Goal place and path.**  The goal place of a room is
:func:`~semgraph.navigation.place_graph.room_goal_place` (closest to the centroid of its places, or
the most central place); a placeholder is reached at its own graph node or, if the graph lacks it,
at the nearest place of its room.  The path is the shortest path over the place graph
(:func:`networkx.single_source_dijkstra`, edges weighted by Euclidean length in metres when
positions are known, by hops otherwise).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from semgraph.chaingraph.distribution import QueryError, did_you_mean
from semgraph.navigation import place_graph as pg

#: default ``min_probability`` of :func:`semantic_goal`
DEFAULT_MIN_PROBABILITY = 0.25

ROOM = "room"
PLACEHOLDER = "placeholder"


class NavigationError(ValueError):
    """A navigation goal cannot be formed (empty map, unknown start, ...)."""


class UnreachableGoalError(NavigationError):
    """No candidate goal can be reached over the place graph from the start."""


@dataclass(frozen=True)
class Candidate:
    """One possible target of a navigation query.

    Attributes:
        kind: ``"room"`` or ``"placeholder"``; ``id``: its id in the conceptual map.
        probability: P(the target is / leads to the asked category), in [0, 1].
        goal_place: graph node where the target is reached (``None``: none in the graph).
        path_length: length of the shortest path from the start (``None``: no start or unreachable),
            in ``length_unit`` ("m" or "hops").
        reachable: has a goal place and (with a start) a path to it.
    """

    kind: str
    id: str
    probability: float
    goal_place: Hashable | None
    path_length: float | None
    length_unit: str
    reachable: bool


@dataclass
class NavigationGoal:
    """The answer to "go to <category>".

    Attributes:
        query: the name asked for; ``categories``: the concrete categories it resolved to.
        kind, id, probability: the chosen target (see :class:`Candidate`).
        goal_place: graph node to drive to; ``goal_position``: its ``(x, y)`` in metres if known.
        start: start node (``None`` when no start was given); ``path``: node ids from start to goal
            place (``[]`` without a start); ``path_length`` in ``length_unit`` ("m" or "hops").
        confident: the chosen probability reaches ``min_probability``.
        reason: the choice rule that applied, in words.
        alternatives: every candidate ranked by probability (the chosen one included).
    """

    query: str
    categories: tuple[str, ...]
    kind: str
    id: str
    probability: float
    goal_place: Hashable
    goal_position: tuple[float, float] | None
    start: Hashable | None
    path: list = field(default_factory=list)
    path_length: float | None = None
    length_unit: str = "hops"
    confident: bool = True
    reason: str = ""
    alternatives: list[Candidate] = field(default_factory=list)

    def as_dict(self) -> dict:
        """JSON-ready dict (numpy scalars and tuples converted)."""
        d = asdict(self)
        d["categories"] = list(self.categories)
        d["goal_position"] = None if self.goal_position is None else list(self.goal_position)
        return _jsonable(d)

    def summary(self, n_alternatives: int = 5) -> str:
        """A few lines of text for people (the CLI prints this)."""
        cats = ", ".join(self.categories)
        lines = [f"goal for {self.query!r} ({cats}): {self.kind} {self.id} with P = {self.probability:.3f}"
                 + ("" if self.confident else " (below the confidence threshold)"),
                 f"  reason: {self.reason}",
                 f"  goal place: {self.goal_place}"
                 + ("" if self.goal_position is None else f" at ({self.goal_position[0]:.2f}, {self.goal_position[1]:.2f}) m")]
        if self.start is not None:
            lines.append(f"  path from {self.start}: {' -> '.join(str(n) for n in self.path)} "
                         f"({_fmt_length(self.path_length, self.length_unit)})")
        lines.append("  candidates:")
        for c in self.alternatives[:n_alternatives]:
            extra = "" if c.path_length is None else f", {_fmt_length(c.path_length, c.length_unit)}"
            flag = "" if c.reachable else ", unreachable"
            lines.append(f"    {c.kind:<11} {c.id:<12} P = {c.probability:.3f}{extra}{flag}")
        return "\n".join(lines)


def _fmt_length(value: float | None, unit: str) -> str:
    if value is None:
        return "-"
    return f"{value:.2f} m" if unit == "m" else f"{round(value)} hops"


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


# ----------------------------------------------------------------------------- probabilities
def resolve_categories(cmap, name: str) -> list[str]:
    """Concrete categories a name refers to (category, label, synonym -> one; abstract class -> its
    descendants).  :class:`QueryError` with close matches for an unknown name."""
    from semgraph.ontology import OntologyError

    onto = cmap.ontology
    try:
        cats = onto.resolve_category(str(name))
    except (OntologyError, KeyError):
        known = [*cmap.categories, *onto.abstract_categories]
        known += [s for c in onto.categories.values() for s in c.synonyms]
        raise did_you_mean("category", str(name), known) from None
    if not cats:
        raise QueryError(f"category {name!r} has no concrete categories in ontology {onto.name!r}")
    return list(cats)


def room_probability(cmap, room: str, categories: Sequence[str]) -> float:
    """P(the room's category is one of ``categories``) from the posterior."""
    dist = cmap.category(room)
    return float(sum(dist[c] for c in categories))


def placeholder_probability(cmap, ph: str, categories: Sequence[str]) -> float:
    """P(placeholder ``ph`` leads to a room whose category is in ``categories``).

    The conceptual map's model of unexplored space (three configurations: no new room with
    probability ``1 - p(r)``, one new room ``H1`` and two new rooms ``H1 - H2`` with ``p(r) / 2``
    each) evaluated for a *set* of categories: ``p(r)/2 * (P(H1 in S) + P(H1 in S or H2 in S))``,
    with the union taken exactly from the joint of ``(H1, H2)``.  For one category it equals
    ``cmap.placeholder_categories(ph)[category]``.
    """
    h = cmap.placeholders[ph]
    p_r = cmap.placeholder_room_probability(ph)
    b = np.asarray(cmap.category(h.room).probabilities, dtype=float)
    b = b / b.sum()
    conn = np.asarray(cmap.ontology.connectivity_matrix(), dtype=float)
    prior = np.asarray(cmap.ontology.category_prior(), dtype=float)
    in_s = np.zeros(len(cmap.categories), dtype=bool)
    in_s[[cmap.categories.index(c) for c in categories]] = True
    w1 = (b @ conn) * prior
    p_one = w1 / w1.sum()
    joint = w1[:, None] * conn * prior[None, :]
    joint = joint / joint.sum()
    p_two_any = 1.0 - float(joint[np.ix_(~in_s, ~in_s)].sum())
    return float(np.clip(0.5 * p_r * (p_one[in_s].sum() + p_two_any), 0.0, 1.0))


# ----------------------------------------------------------------------------- graph context
@dataclass
class _Context:
    graph: object
    pos: dict
    start: Hashable | None
    dist: dict
    paths: dict


def resolve_start(graph, cmap, start, pos: Mapping | None = None):
    """Graph node of a start given as a place / placeholder id, or a room id (its goal place)."""
    if start is None:
        return None
    node = pg.graph_node(graph, start)
    if node is not None:
        return node
    if cmap is not None and str(start) in cmap.rooms:
        node = pg.room_goal_place(graph, cmap, str(start), pos)
        if node is None:
            raise NavigationError(f"start room {start!r} has no place in the place graph")
        return node
    choices = [str(n) for n in graph.nodes] + (list(cmap.rooms) if cmap is not None else [])
    raise NavigationError(str(did_you_mean("start place", str(start), choices)))


def navigation_context(cmap, place_graph=None, start=None, positions: Mapping | None = None) -> _Context:
    """Graph (given or :func:`~semgraph.navigation.place_graph.build_place_graph`), positions, start
    node and shortest paths from it."""
    graph = pg.as_graph(place_graph) if place_graph is not None else pg.build_place_graph(cmap, positions)
    pos = pg.node_positions(graph, positions)
    node = resolve_start(graph, cmap, start, pos)
    dist, paths = pg.shortest_paths_from(graph, node, pos) if node is not None else ({}, {})
    return _Context(graph, pos, node, dist, paths)


def make_candidate(ctx: _Context, kind: str, ident: str, probability: float, goal) -> Candidate:
    """A :class:`Candidate` with reachability and path length from the context's start."""
    if goal is None:
        return Candidate(kind, ident, float(probability), None, None, "hops", False)
    if ctx.start is None:
        return Candidate(kind, ident, float(probability), goal, None, "hops", True)
    if goal not in ctx.paths:
        return Candidate(kind, ident, float(probability), goal, None, "hops", False)
    length, unit = pg.path_length(ctx.graph, ctx.paths[goal], ctx.pos)
    return Candidate(kind, ident, float(probability), goal, length, unit, True)


def rank(candidates: Sequence[Candidate]) -> list[Candidate]:
    """Candidates by decreasing probability; rooms before placeholders on ties, then by id."""
    return sorted(candidates, key=lambda c: (-c.probability, c.kind != ROOM, c.id))


# ----------------------------------------------------------------------------- the goal
def semantic_goal(
    cmap,
    category: str,
    place_graph=None,
    start: Hashable | None = None,
    positions: Mapping[Hashable, Sequence[float]] | None = None,
    min_probability: float = DEFAULT_MIN_PROBABILITY,
    include_placeholders: bool = True,
) -> NavigationGoal:
    """Where to go for "go to the <category>" (see the module docstring for the rule).

    Args:
        cmap: a :class:`~semgraph.conceptual.ConceptualMap` (inference runs if needed).
        category: category name, label, synonym or abstract class.
        place_graph: networkx graph of place ids (optional ``pos`` node attributes) or a
            :class:`~semgraph.topology.TopologicalMap`; default :func:`build_place_graph` of ``cmap``.
        start: start place id (or room id, meaning its goal place); without it no path is planned.
        positions: ``{node: (x, y)}`` in metres (override / add to the graph's ``pos``).
        min_probability: below it, an explored room is not "likely enough" and the best placeholder
            is preferred.
        include_placeholders: consider placeholders at all.

    Raises:
        QueryError: unknown category (with close matches).
        NavigationError: empty map, unknown start, ``min_probability`` outside [0, 1].
        UnreachableGoalError: no candidate has a goal place reachable from the start.
    """
    if not 0.0 <= float(min_probability) <= 1.0:
        raise NavigationError(f"min_probability must lie in [0, 1], got {min_probability!r}")
    if not cmap.rooms:
        raise NavigationError("the map has no rooms: nothing to navigate to")
    cats = resolve_categories(cmap, category)
    ctx = navigation_context(cmap, place_graph, start, positions)
    cands = [make_candidate(ctx, ROOM, r, room_probability(cmap, r, cats),
                            pg.room_goal_place(ctx.graph, cmap, r, ctx.pos)) for r in cmap.rooms]
    if include_placeholders:
        cands += [make_candidate(ctx, PLACEHOLDER, h, placeholder_probability(cmap, h, cats),
                                 pg.placeholder_anchor(ctx.graph, cmap, h, ctx.pos)) for h in cmap.placeholders]
    ranked = rank(cands)
    best_room = next((c for c in ranked if c.kind == ROOM and c.reachable), None)
    best_ph = next((c for c in ranked if c.kind == PLACEHOLDER and c.reachable), None)
    if best_room is None and best_ph is None:
        top = ranked[0]
        where = f" from {ctx.start!r}" if ctx.start is not None else ""
        raise UnreachableGoalError(
            f"no room or placeholder for {category!r} can be reached{where}: the most probable, "
            f"{top.kind} {top.id!r} (P = {top.probability:.3f}), "
            + ("has no place in the place graph" if top.goal_place is None else "is not connected to the start"))
    thr = float(min_probability)
    if best_ph is not None and (best_room is None or best_ph.probability > best_room.probability
                                or best_room.probability < thr):
        chosen = best_ph
        if best_room is None:
            reason = "no explored room can be reached; the most likely placeholder leads there"
        elif best_ph.probability > best_room.probability:
            reason = (f"placeholder {best_ph.id} is more likely to lead to it (P = {best_ph.probability:.3f}) "
                      f"than the best explored room {best_room.id} is to be it (P = {best_room.probability:.3f})")
        else:
            reason = (f"no explored room is likely enough (best {best_room.id}: P = {best_room.probability:.3f} "
                      f"< {thr:g}); exploring behind the most likely placeholder")
    else:
        chosen = best_room
        if best_ph is None:
            reason = "the most probable explored room" + ("" if include_placeholders and cmap.placeholders
                                                          else " (no placeholders considered)")
        else:
            reason = (f"the most probable explored room (P = {best_room.probability:.3f} >= {thr:g} and >= "
                      f"best placeholder {best_ph.id}: P = {best_ph.probability:.3f})")
    skipped = [c for c in ranked[: ranked.index(chosen)] if not c.reachable and c.kind == chosen.kind]
    if skipped:
        reason += "; more probable but unreachable: " + ", ".join(f"{c.id} ({c.probability:.3f})" for c in skipped)
    path = list(ctx.paths[chosen.goal_place]) if ctx.start is not None else []
    goal_pos = ctx.pos.get(chosen.goal_place)
    return NavigationGoal(
        query=str(category), categories=tuple(cats), kind=chosen.kind, id=chosen.id,
        probability=chosen.probability, goal_place=chosen.goal_place,
        goal_position=None if goal_pos is None else (float(goal_pos[0]), float(goal_pos[1])),
        start=ctx.start, path=path, path_length=chosen.path_length, length_unit=chosen.length_unit,
        confident=chosen.probability >= thr, reason=reason, alternatives=ranked)
