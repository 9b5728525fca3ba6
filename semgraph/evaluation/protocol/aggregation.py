"""Pooling per-sequence scores into the figures of a test set: per-variant metrics, per sequence and per
part of the floor, the paper's per-true-room record, accuracy over time, object presence,
placeholders and speed."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from semgraph.evaluation.metrics import auroc, paired_log_loss_difference, summarize
from semgraph.evaluation.protocol.settings import ABLATIONS, ProtocolError
from semgraph.ontology import load_ontology


def _part(sequence: str, building: str = "Stockholm") -> str:
    """Part of the floor a sequence covers: COLD Stockholm ``..._a1``/``_a2`` -> A, ``_b`` -> B, ``_c`` -> C;
    elsewhere the ground-truth map of the sequence (Saarbrücken ``seq3_cloudy1`` -> ``seq3``)."""
    if building != "Stockholm":
        return sequence.split("_")[0]
    tail = sequence.split("_")[-1]
    return tail[0].upper() if tail and tail[0].isalpha() else "?"


def _clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _presence_scores(pairs: list[dict]) -> dict:
    if not pairs:
        return {"n": 0}
    y = np.array([p["present"] for p in pairs])
    out = {"n": len(pairs), "n_present": int(y.sum()),
           "auroc_map": _clean(auroc(y, [p["p_map"] for p in pairs], single_class="nan")),
           "auroc_prior": _clean(auroc(y, [p["p_prior"] for p in pairs], single_class="nan")),
           "brier_map": float(np.mean((np.array([p["p_map"] for p in pairs]) - y) ** 2)),
           "brier_prior": float(np.mean((np.array([p["p_prior"] for p in pairs]) - y) ** 2)),
           "per_object": {}}
    for o in sorted({p["object"] for p in pairs}):
        sel = [p for p in pairs if p["object"] == o]
        yo = np.array([p["present"] for p in sel])
        out["per_object"][o] = {"n": len(sel), "n_present": int(yo.sum()),
                                "auroc_map": _clean(auroc(yo, [p["p_map"] for p in sel], single_class="nan")),
                                "auroc_prior": _clean(auroc(yo, [p["p_prior"] for p in sel], single_class="nan"))}
    return out


def _placeholder_scores(probes: list[dict], classes: list[str], prior: np.ndarray) -> dict:
    scored = [p for p in probes if p.get("categories") and p["true_category"] in classes]
    out = {"probes": len(probes), "with_placeholder": len(scored)}
    if not scored:
        return out
    P = np.array([[p["categories"][c] for c in classes] for p in scored])
    y = np.array([classes.index(p["true_category"]) for p in scored])
    Q = np.tile(prior / prior.sum(), (len(scored), 1))
    onehot = np.eye(len(classes))[y]
    preds = [("map", P), ("prior", Q)]
    if all(p.get("categories_any_room") for p in scored):  # the former score: a category in either hypothesised room
        preds.append(("map_any_room", np.array([[p["categories_any_room"][c] for c in classes] for p in scored])))
    for name, M in preds:
        out[f"accuracy_{name}"] = float((M.argmax(axis=1) == y).mean())
        out[f"p_true_mean_{name}"] = float(M[np.arange(len(y)), y].mean())
        out[f"log_loss_{name}"] = float(-np.log(np.maximum(M[np.arange(len(y)), y], 1e-15)).mean())
        out[f"brier_{name}"] = float(((M - onehot) ** 2).sum(axis=1).mean())
    return out


def _resample_curve(acc: list, n_points: int = 11) -> list[float | None]:
    a = np.array([np.nan if v is None else v for v in acc], dtype=float)
    if a.size == 0:
        return [None] * n_points
    idx = np.clip(np.round(np.linspace(0, a.size - 1, n_points)).astype(int), 0, a.size - 1)
    return [_clean(float(v)) for v in a[idx]]


def _sequence_room_level(r: dict) -> dict:
    """Per-sequence place / visited-true-room / ceiling / segmentation figures (empty when absent)."""
    if "visited_true_rooms" not in r:
        return {}
    v = r["visited_true_rooms"]
    seg = r["segmentation"]
    return {"places_scored": r["places_scored"], "places_correct": r["places_correct"],
            "visited_true_rooms": len(v), "visited_true_rooms_correct": int(sum(t["correct"] for t in v)),
            "visited_ceiling_correct": int(sum(t["ceiling_map"] == t["true_category"] for t in v)),
            "mapped_rooms_ceiling_correct": r["mapped_rooms_ceiling_correct"],
            "mapped_per_true": _clean(seg["mapped_per_true"]), "over_segmented": seg["over_segmented"],
            "extra_pieces": seg["extra_pieces"], "under_segmented": seg["under_segmented"],
            "wrong_visited_true_rooms": [f"{t['true_room']} ({t['true_category']} -> {t['map']})" for t in v
                                         if not t["correct"]]}


def _pooled_room_level(results: Sequence[dict], per_seq: Sequence[dict]) -> dict:
    """Pooled figures of :func:`_sequence_room_level` and the per-true-room record over runs (the
    paper's way: is each room of a part right in each run?)."""
    sel = [p for p in per_seq if "visited_true_rooms" in p]
    if not sel:
        return {}

    def frac(a, b):
        na, nb = sum(p[a] for p in sel), sum(p[b] for p in sel)
        return na / nb if nb else None

    mapped = sum(r["segmentation"]["mapped_rooms"] for r in results if "segmentation" in r)
    true = sum(r["segmentation"]["true_rooms"] for r in results if "segmentation" in r)
    per_room: dict[str, dict[str, dict]] = {}
    for r in results:
        part = _part(r["sequence"], r.get("building", "Stockholm"))
        for t in r.get("visited_true_rooms", []):
            rec = per_room.setdefault(part, {}).setdefault(t["true_room"], {"category": t["true_category"],
                                                                          "runs": 0, "correct": 0, "ceiling_correct": 0})
            rec["runs"] += 1
            rec["correct"] += int(t["correct"])
            rec["ceiling_correct"] += int(t["ceiling_map"] == t["true_category"])
    parts = {}
    for part, rooms in sorted(per_room.items()):
        parts[part] = {"true_rooms": len(rooms),
                       "right_in_at_least_80pc_of_runs": int(sum(v["correct"] >= 0.8 * v["runs"] for v in rooms.values())),
                       "ceiling_right_in_at_least_80pc_of_runs": int(sum(v["ceiling_correct"] >= 0.8 * v["runs"]
                                                                         for v in rooms.values())),
                       "rooms": dict(sorted(rooms.items()))}
    return {"place_accuracy": frac("places_correct", "places_scored"),
            "visited_true_room_accuracy": frac("visited_true_rooms_correct", "visited_true_rooms"),
            "visited_true_rooms": int(sum(p["visited_true_rooms"] for p in sel)),
            "visited_ceiling_accuracy": frac("visited_ceiling_correct", "visited_true_rooms"),
            "mapped_room_ceiling_accuracy": frac("mapped_rooms_ceiling_correct", "rooms_scored"),
            "mapped_rooms_per_true_room": (mapped / true) if true else None,
            "over_segmented_true_rooms": int(sum(p["over_segmented"] for p in sel)),
            "under_segmented_mapped_rooms": int(sum(p["under_segmented"] for p in sel)),
            "per_true_room": parts}


def aggregate(results: Sequence[dict], *, prior: np.ndarray | None = None) -> dict:
    """Pool per-sequence :func:`score_sequence` results: per-variant metrics (H9's
    :func:`~semgraph.evaluation.metrics.summarize` over all scored rooms, and ``log_loss_vs_full``: the
    log loss minus the full model's on the same rooms with its standard error from a bootstrap over true
    rooms, :func:`~semgraph.evaluation.metrics.paired_log_loss_difference`), per-sequence and per-part
    accuracy, true-room accuracy, accuracy over (normalised) time, object presence, placeholders, speed."""
    results = [r for r in results if r and r.get("rooms")]
    if not results:
        raise ProtocolError("no sequence produced a scored room")
    classes = results[0]["classes"]
    y = [row["true_category"] for r in results for row in r["rooms"]]
    variants = {}
    truth_idx = np.array([classes.index(c) for c in y])
    # the rooms of one true room (one map) over the runs are one cluster for the paired comparisons
    clusters = np.array([f"{r['sequence'].split('_')[0]}/{row['true_room']}" for r in results for row in r["rooms"]])
    p_true = {}
    for v in ABLATIONS:
        if not all(v in row["proba"] for r in results for row in r["rooms"]):
            continue
        P = np.array([row["proba"][v] for r in results for row in r["rooms"]], dtype=float)
        P = P / P.sum(axis=1, keepdims=True)
        s = summarize(P, y, classes)
        s.pop("reliability", None)
        variants[v] = s
        p_true[v] = P[np.arange(len(P)), truth_idx]
    if "full" in p_true:
        for v, s in variants.items():
            s["log_loss_vs_full"] = paired_log_loss_difference(p_true[v], p_true["full"], clusters)
    per_seq = []
    for r in results:
        cor = [int(np.argmax(row["proba"]["full"]) == classes.index(row["true_category"])) for row in r["rooms"]]
        tr = r["true_rooms"]
        per_seq.append({"sequence": r["sequence"], "part": _part(r["sequence"], r.get("building", "Stockholm")), "rooms_scored": len(cor),
                        "accuracy": float(np.mean(cor)),
                        "true_rooms": len(tr), "true_rooms_correct": sum(t["map"] == t["true_category"] for t in tr),
                        "wrong_true_rooms": [f"{t['true_room']} ({t['true_category']} -> {t['map']})"
                                             for t in tr if t["map"] != t["true_category"]],
                        "rooms_mapped": r["map_summary"]["rooms"], "true_rooms_visited": r["true_rooms_visited"],
                        **{f"accuracy_{v}": float(np.mean([int(np.argmax(row["proba"][v]) == classes.index(row["true_category"]))
                                                             for row in r["rooms"] if v in row["proba"]] or [np.nan]))
                           for v in ABLATIONS if v != "full"},
                        **_sequence_room_level(r)})
    parts = {}
    for part in sorted({p["part"] for p in per_seq}):
        sel = [p for p in per_seq if p["part"] == part]
        parts[part] = {"sequences": len(sel), "mapped_room_accuracy": float(np.mean([p["accuracy"] for p in sel])),
                       "true_rooms_correct": int(sum(p["true_rooms_correct"] for p in sel)),
                       "true_rooms": int(sum(p["true_rooms"] for p in sel)),
                       "sequences_all_true_rooms_correct": int(sum(p["true_rooms_correct"] == p["true_rooms"] for p in sel))}
    curves = [_resample_curve(r["accuracy_over_events"]["accuracy"]) for r in results if r.get("accuracy_over_events")]
    curve_mean = []
    for j in range(11):
        vals = [c[j] for c in curves if c[j] is not None]
        curve_mean.append(float(np.mean(vals)) if vals else None)
    pairs = [p for r in results for p in r["object_presence"]]
    probes = [p for r in results for p in r["placeholder_probes"]]
    if prior is None:
        prior = np.asarray(load_ontology("office").category_prior(), dtype=float)
    speeds = [r["speed"] for r in results]

    def mean_of(key):
        vals = [s[key] for s in speeds if s.get(key) is not None]
        return float(np.mean(vals)) if vals else None

    return {
        "classes": classes,
        "sequences": len(results),
        "rooms_scored": len(y),
        "room_level": _pooled_room_level(results, per_seq),
        "variants": variants,
        "per_sequence": per_seq,
        "parts": parts,
        "accuracy_over_time": {"fraction_of_events": np.linspace(0, 1, 11).round(2).tolist(), "mean_accuracy": curve_mean,
                               "n_sequences": len(curves)},
        "object_presence": _presence_scores(pairs),
        "placeholders": _placeholder_scores(probes, classes, np.asarray(prior, dtype=float)),
        "speed": {"inference_ms_mean": mean_of("inference_ms_mean"), "inference_ms_median": mean_of("inference_ms_median"),
                  "inference_ms_p95": mean_of("inference_ms_p95"),
                  "inference_ms_max": max((s["inference_ms_max"] or 0.0) for s in speeds),
                  "inference_events_mean": mean_of("inference_events"), "run_s_mean": mean_of("run_s"),
                  "steps_mean": mean_of("steps"), "peak_rss_mb_max": max(s["peak_rss_mb"] for s in speeds)},
    }
