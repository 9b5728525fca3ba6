"""Explanations: how much each source of evidence moves a room's category posterior."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EvidenceRow:
    """One source of evidence about a room's category.

    ``likelihood`` is normalised over the categories (the message the source sends to the room's
    category variable); ``llr`` is ``log L(MAP category) - log L(runner-up)`` in nats: positive when
    the source supports the winner over the runner-up.
    """

    source: str
    kind: str
    likelihood: dict[str, float]
    llr: float

    def strongest(self) -> tuple[str, float]:
        c = max(self.likelihood, key=self.likelihood.get)
        return c, self.likelihood[c]


@dataclass(frozen=True)
class Explanation:
    room: str
    map_category: str
    runner_up: str
    posterior: dict[str, float]
    rows: tuple[EvidenceRow, ...]

    def table(self) -> str:
        """A plain-text table, sources ordered by |LLR|."""
        lines = [f"room {self.room}: {self.map_category} ({self.posterior[self.map_category]:.3f}) "
                 f"vs {self.runner_up} ({self.posterior[self.runner_up]:.3f})",
                 f"{'source':40s} {'kind':12s} {'LLR':>8s}  favours"]
        for row in sorted(self.rows, key=lambda r: -abs(r.llr)):
            c, p = row.strongest()
            lines.append(f"{row.source[:40]:40s} {row.kind:12s} {row.llr:8.3f}  {c} ({p:.2f})")
        return "\n".join(lines)

    def as_dict(self) -> dict:
        return {"room": self.room, "map": self.map_category, "runner_up": self.runner_up,
                "posterior": self.posterior,
                "sources": [{"source": r.source, "kind": r.kind, "llr": r.llr, "likelihood": r.likelihood}
                            for r in self.rows]}


def explain(cmap, room: str) -> Explanation:
    cmap._room(room)
    post = cmap.category(room)
    order = np.argsort(-post.probabilities, kind="stable")
    best, second = int(order[0]), int(order[1]) if len(order) > 1 else int(order[0])
    cats = cmap.categories
    cat_var = cmap.category_var(room)
    engine = cmap.engine
    rows: list[EvidenceRow] = []

    def add(source: str, kind: str, msg: np.ndarray) -> None:
        msg = np.asarray(msg, dtype=float)
        msg = msg / msg.sum()
        with np.errstate(divide="ignore"):
            llr = float(np.log(msg[best]) - np.log(msg[second])) if best != second else 0.0
        rows.append(EvidenceRow(source, kind, dict(zip(cats, msg.tolist())), llr))

    fids = cmap._room_factors[room]
    add("category prior", "prior", engine.message(fids[0], cat_var))
    if cmap.rooms[room].category_evidence is not None:  # a unary likelihood: its message is itself
        add("room category evidence (laser room model)", "room", cmap.rooms[room].category_evidence)
    n_props = len(cmap.properties)
    by_room = getattr(cmap, "place_evidence", "place") == "room"
    if by_room:  # the places read the room's property: one row per property, through its room-level factor
        for i, prop in enumerate(cmap.properties):
            n = sum(prop in cmap.places[p].properties for p in cmap.rooms[room].places)
            measured = prop in cmap.rooms[room].geometry
            asserted = any(a.room == room and a.kind == "property" and a.target == prop for a in cmap.assertions.values())
            if n or measured or asserted:
                what = [f"{n} place{'s' if n != 1 else ''}"] if n else []
                what += ["room geometry"] * measured + ["asserted"] * asserted
                add(f"{prop} of the room ({', '.join(what)})", "property", engine.message(fids[1 + i], cat_var))
    else:
        for place in cmap.rooms[room].places:
            for prop in cmap.places[place].properties:
                fid = cmap._place_factors.get((place, prop))
                if fid is not None:
                    add(f"{prop} of {place}", "property", engine.message(fid, cat_var))
    for i, obj in enumerate(cmap.objects):
        fid = fids[1 + n_props + i]
        obs = cmap.object_observations.get((room, obj))
        asserted = any(a.room == room and a.kind == "object" and a.target == obj for a in cmap.assertions.values())
        if obs is not None or asserted:
            what = f"{obj}: {obs.detected} seen" if obs is not None else f"{obj} (asserted)"
            add(what, "object", engine.message(fid, cat_var))
    for i, prop in enumerate(cmap.properties if not by_room else ()):
        if any(a.room == room and a.kind == "property" and a.target == prop for a in cmap.assertions.values()):
            add(f"room {prop} (asserted)", "property", engine.message(fids[1 + i], cat_var))
    for aid, a in cmap.assertions.items():
        if a.room == room and a.kind == "category":
            fid, _ = cmap._assert_factors[aid]
            add(f"{aid}: '{a.value}'", "assertion", engine.message(fid, cat_var))
    for n in cmap.neighbours(room):
        fid = cmap._conn_factors.get(frozenset((room, n)))
        if fid is not None:  # (no factor: connections are topology only, connectivity_factors=False)
            add(f"neighbour {n}", "connectivity", engine.message(fid, cat_var))
    return Explanation(room, cats[best], cats[second], post.as_dict(), tuple(rows))
