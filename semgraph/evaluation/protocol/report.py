"""The protocol's results file: markdown tables, compact JSON and the history of earlier figures."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from semgraph.evaluation.protocol.settings import PAPER_FLOOR6


def _pct(v) -> str:
    return "–" if v is None else f"{100 * v:.1f} %"


def _num(v, fmt="{:.3f}") -> str:
    return "–" if v is None else fmt.format(v)


def report_markdown(report: Mapping[str, Any]) -> str:
    """Markdown tables of a :func:`aggregate`-style report with ``"tests"`` ``{name: aggregate}``."""
    lines = ["# Paper evaluation protocol (Pronobis & Jensfelt, ICRA 2012) on COLD", "",
             "SIMULATION: real COLD maps, room outlines and recorded routes; simulated odometry, laser, appearance "
             "classifier, objects and detections. " + report.get("command_note", ""), ""]
    worlds = report.get("worlds") or {}
    if worlds:
        head = [n for n, w in worlds.items() if w == "independent"]
        up = [n for n, w in worlds.items() if w == "matched"]
        lines += ["**Headline: the independent world** (" + ", ".join(head) + "): room looks, objects and detector "
                  "rates come from a world-model file that is not the ontology under test, and the ontology is learned "
                  "from the training floors only."
                  + (" **Upper bound, not a result:** " + ", ".join(up) + " -- the matched world, drawn from the "
                     "ontology under test itself (typical appearance per category, its object rates and detector "
                     "model), so it partly measures the ontology agreeing with itself." if up else ""), ""]
    inputs = report.get("inputs") or {}
    if inputs:
        lines += ["| input | real or simulated, and from what |", "|---|---|"]
        lines += [f"| {k} | {v} |" for k, v in inputs.items()]
        lines.append("")
    m = report.get("models", {})
    if m:
        plans = m.get("laser_floorplans") or {}
        plans_text = plans.get("description") or plans.get("skipped")
        lines += [f"Knowledge and models: ontology `{m.get('ontology')}` ({m.get('ontology_source')}: learned tables "
                  f"from COLD {m.get('building')} {', '.join(m.get('floors', []))} on top of `office`), laser shape/size "
                  f"`{m.get('classifier')}` models on {m.get('train_scans')} simulated scans of {m.get('train_sequences')} "
                  f"training sequences ({m.get('n_beams')} beams, {m.get('max_range_m')} m)"
                  + (f"; {plans_text}" if plans_text else "") + ".", ""]
        det = m.get("detectors") or {}
        if det.get("model") == "learned":
            lines += ["Object-detector models (P(instance found | present), P(no false alarm) per room search): learned "
                      f"from the {det.get('source', 'training runs')} (MAP, the base ontology's CogX detector as a prior "
                      f"worth {det.get('prior_weight_observations', '?'):g} searches): " + "; ".join(
                          f"{o} {v['fitted'][0]:.2f} / {v['fitted'][1]:.2f} (CogX {v['prior'][0]:.2f} / {v['prior'][1]:.2f})"
                          for o, v in sorted(det.get("per_class", {}).items()))
                      + "; the ablation `base_detector` re-infers the same maps with the CogX detectors.", ""]
        elif det:
            lines += [f"Object-detector models: the base ontology's ({det.get('reason', '')}).", ""]
        geo = m.get("geometry_classes") or {}
        if geo:
            lines += ["Shape / size states of room outlines: " + "; ".join(
                f"{p} by {g.get('description', '')}" for p, g in geo.items()) + ".", ""]
    mapper = report.get("mapper") or {}
    if mapper.get("place_evidence"):
        lines += [f"Place readings linked per `{mapper['place_evidence']}` (`MapperConfig.place_evidence`; "
                  "`evidence_per_place` / `evidence_per_room` in the ablations score both links on the same maps).", ""]
    if "room_connectivity_factors" in mapper:
        on = mapper["room_connectivity_factors"]
        lines += [f"Room-room connectivity potentials phi_rc {'on' if on else 'off'} in the mapped maps "
                  "(`MapperConfig.room_connectivity_factors`, chosen on held-out training floors); the ablations "
                  "`with_connectivity` / `no_connectivity` re-infer the same maps with phi_rc on every connection / "
                  "without the connections.", ""]
    conn = m.get("connectivity") or {}
    if conn.get("variants"):
        parts = [f"`connectivity_{k}` (rooms without a category {v['unscored_rooms']}, alpha {v['alpha']:g} chosen on "
                 f"{v['alpha_by'].replace('-', ' ')})" for k, v in conn["variants"].items()]
        lines += [f"Connectivity of the map: phi_rc learned with alpha {conn.get('alpha', '?'):g} ({conn.get('selected_by', '?')}), "
                  f"rooms without a category {conn.get('unscored_rooms', 'drop')}; the ablations " + ", ".join(parts)
                  + " re-infer the same maps with the links on.", ""]
    if mapper.get("room_extent"):
        ext = m.get("room_extent") or {}
        lines += [f"Room extent: {' / '.join(mapper['room_extent'])} of each mapped room from its free space on the laser map, one "
                  f"factor per room and property (`MapperConfig.room_extent_models`, learned on {ext.get('rooms', '?')} mapped "
                  f"rooms of {ext.get('sequences', '?')} training runs), "
                  + ("fused with the room's pooled place readings into that one factor (the readings do not enter "
                     "on their own; the fused model is learned on cross-fitted runs of the training floors)"
                     if mapper.get("room_geometry") == "fused"
                     else "-- NOT used by the mapper here: the room's extent and pooled shape / size readings give ONE "
                          "factor on the room's category instead (`RoomCategoryModel`, learned on cross-fitted runs of "
                          "the training floors; no shape / size factors at all)"
                     if mapper.get("room_geometry") == "room_category"
                     else "-- NOT used by the mapper here: the room's extent gives ONE factor on the room's category "
                          "(`RoomCategoryModel`) next to the places' own shape / size readings"
                     if mapper.get("room_geometry") == "room_category_extent_and_places"
                     else "next to the places' own laser readings" if mapper.get("place_geometry_readings", True)
                     else "instead of the places' laser readings")
                  + " (chosen on held-out training floors); the ablations `no_room_extent` / `room_extent_only` / "
                  "`room_extent_and_places` / `fused_geometry` score places only / room extent only / both / the fused "
                  "factor on the same maps, `room_category_k*` / `room_category_extent_and_places_k*` the room "
                  "category models (k: pseudo-rooms of shrinkage).", ""]
    lines.append(f"Paper (floor 6): {PAPER_FLOOR6}.")
    lines += ["", "How rooms are scored: a *mapped room* (the pipeline's own segmentation, so the corridor comes out in "
              "several pieces) gets the category of the true room most of its places lie in; *true rooms* are judged "
              "by the mapped room holding most of their places. Ablations re-infer the final map of each run with one "
              "component removed, so every variant is scored on the same rooms.", "",
              "Caveats: COLD has no object or appearance labels, so the independent world's looks and object "
              "counts are a hand-set world model (see its provenance), and the ontology learns them from that world's "
              "training floors; the laser models see simulated scans of the ground-truth maps; the room segmentation "
              "comes from the simulated run (doorway detection on the laser), not from the COLD annotation.", ""]
    for name, agg in report["tests"].items():
        kind = worlds.get(name)
        tag = {"independent": " -- independent world (headline)", "matched": " -- UPPER BOUND (world drawn from the ontology under test)"}.get(kind, "")
        lines += [f"## {name}{tag}", "", f"{agg['sequences']} sequences, {agg['rooms_scored']} scored mapped rooms.", ""]
        if "A" in agg["parts"] or "B" in agg["parts"]:
            bits = [f"part {p}: {s['true_rooms_correct']} / {s['true_rooms']} true rooms correct over {s['sequences']} "
                    f"sequences, every true room correct in {s['sequences_all_true_rooms_correct']} of them"
                    for p, s in agg["parts"].items()]
            lines += ["**Against the paper** (which classified every room of part A and all but one of part B): "
                      + "; ".join(bits) + ".", ""]
        rl = agg.get("room_level") or {}
        if rl:
            ceil_note = ("Bayes ceiling = accuracy of the Bayes classifier that sees everything the simulated world "
                         "generated for the room (its true object counts, its appearance value, its outline's "
                         "shape/size), perfectly, under the ontology's model: a true ceiling in the matched world "
                         "(drawn from that model); in the independent world the ontology's own reference")
            lines += ["### Room categories at the end of each run", "",
                      "| measure | value | Bayes ceiling |", "|---|---|---|",
                      f"| mapped rooms right | {_pct(agg['variants']['full']['accuracy'])} | {_pct(rl['mapped_room_ceiling_accuracy'])} |",
                      f"| places right (category of their mapped room) | {_pct(rl['place_accuracy'])} | – |",
                      f"| visited true rooms right ({rl['visited_true_rooms']}; judged by the mapped room holding most of "
                      f"their places, unmapped = wrong) | {_pct(rl['visited_true_room_accuracy'])} | {_pct(rl['visited_ceiling_accuracy'])} |",
                      f"| mapped rooms per true room | {_num(rl['mapped_rooms_per_true_room'], '{:.2f}')} | – |",
                      f"| true rooms split in several mapped rooms / mapped rooms merging true rooms | "
                      f"{rl['over_segmented_true_rooms']} / {rl['under_segmented_mapped_rooms']} | – |", "",
                      ceil_note + ".", ""]
            for part, pr in rl["per_true_room"].items():
                cells = "; ".join(f"{tr} ({v['category']}) {v['correct']}/{v['runs']}" for tr, v in pr["rooms"].items())
                lines += [f"**Per true room over runs, part {part}** ({pr['right_in_at_least_80pc_of_runs']} of "
                          f"{pr['true_rooms']} rooms right in at least 80 % of the runs; Bayes ceiling "
                          f"{pr['ceiling_right_in_at_least_80pc_of_runs']}): {cells}.", ""]
        lines += ["### Ablations (final maps; all variants on the same rooms)", "",
                  "ECE if calibrated: the ECE a perfectly calibrated predictor with the same probabilities would show on "
                  "these rooms (consistency resampling, 2000 draws: median [90 % band]; p = share of draws at least as large "
                  "as the observed ECE) -- with few rooms per confidence bin an ECE near it is sampling noise.  "
                  "vs full: the log loss minus the full model's on the same rooms, ± its standard error from a "
                  "bootstrap over true rooms (2000 resamples; the runs revisit the same rooms, so the true rooms, not "
                  "the mapped rooms, are the independent samples); a difference within about 2 SE is not resolved "
                  "by this test set.", "",
                  "| variant | accuracy | class-averaged rate | ECE | ECE if calibrated | Brier | log loss | vs full (± SE) |",
                  "|---|---|---|---|---|---|---|---|"]
        for v, s in agg["variants"].items():
            band = s.get("ece_if_calibrated")
            cal = (f"{_num(band['median'])} [{_num(band['lo'])}, {_num(band['hi'])}], p = {band['p_value']:.3f}"
                   if band else "–")
            vs = s.get("log_loss_vs_full")
            vs_cell = "–" if not vs or v == "full" else f"{vs['difference']:+.3f} ± {vs['se']:.3f} ({vs['clusters']} true rooms)"
            lines.append(f"| {v} | {_pct(s['accuracy'])} | {_pct(s['class_averaged_rate'])} | {_num(s['ece'])} | {cal} | "
                         f"{_num(s['brier'])} | {_num(s['log_loss'])} | {vs_cell} |")
        lines += ["", "### Per-class rates (full chain graph)", "", "| category | rate |", "|---|---|"]
        for c, r in agg["variants"]["full"]["per_class_rates"].items():
            if r is not None:
                lines.append(f"| {c} | {_pct(r)} |")
        lines += ["", "### Per sequence (full chain graph)", "",
                  "| sequence | part | mapped rooms scored | accuracy | visited true rooms right (ceiling) | wrong visited true rooms | "
                  "mapped per true room | over- / under-segmented | places right | no connectivity | objects NB |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for p in agg["per_sequence"]:
            if "visited_true_rooms" in p:
                vis = (f"{p['visited_true_rooms_correct']} / {p['visited_true_rooms']} ({p['visited_ceiling_correct']})",
                       "; ".join(p["wrong_visited_true_rooms"]) or "–", _num(p["mapped_per_true"], "{:.2f}"),
                       f"{p['over_segmented']} / {p['under_segmented']}",
                       _pct(p["places_correct"] / p["places_scored"] if p["places_scored"] else None))
            else:
                vis = (f"{p['true_rooms_correct']} / {p['true_rooms']}", "; ".join(p["wrong_true_rooms"]) or "–", "–", "–", "–")
            lines.append(f"| {p['sequence']} | {p['part']} | {p['rooms_scored']} | {_pct(p['accuracy'])} | " + " | ".join(vis)
                         + f" | {_pct(p.get('accuracy_no_connectivity'))} | {_pct(p.get('accuracy_objects_naive_bayes'))} |")
        lines += ["", "| part | sequences | mapped-room accuracy | true rooms correct | sequences with every true room correct |",
                  "|---|---|---|---|---|"]
        for part, s in agg["parts"].items():
            lines.append(f"| {part} | {s['sequences']} | {_pct(s['mapped_room_accuracy'])} | {s['true_rooms_correct']} / "
                         f"{s['true_rooms']} | {s['sequences_all_true_rooms_correct']} / {s['sequences']} |")
        t = agg["accuracy_over_time"]
        lines += ["", "### Accuracy over time (mean over sequences; x = fraction of the run's inference events)", "",
                  "| " + " | ".join(f"{x:.1f}" for x in t["fraction_of_events"]) + " |",
                  "|" + "---|" * len(t["fraction_of_events"]),
                  "| " + " | ".join(_pct(v) for v in t["mean_accuracy"]) + " |"]
        o = agg["object_presence"]
        if o.get("n"):
            lines += ["", "### Object presence (room's object observations held out)", "",
                      f"{o['n']} (room, object) pairs, {o['n_present']} present. AUROC chain graph {_num(o['auroc_map'])} vs "
                      f"prior only {_num(o['auroc_prior'])}; Brier {_num(o['brier_map'])} vs {_num(o['brier_prior'])}.", "",
                      "| object | pairs | present | AUROC map | AUROC prior |", "|---|---|---|---|---|"]
            for obj, s in o["per_object"].items():
                lines.append(f"| {obj} | {s['n']} | {s['n_present']} | {_num(s['auroc_map'])} | {_num(s['auroc_prior'])} |")
        ph = agg["placeholders"]
        lines += ["", "### Placeholder prediction (map truncated where the robot enters a new room)", ""]
        if ph.get("with_placeholder"):
            lines += [f"{ph['with_placeholder']} of {ph['probes']} frontier crossings had a placeholder within 3 m of the "
                      "robot's position 1 m later.", "",
                      "| predictor | top-1 accuracy | mean P(true) | log loss | Brier |", "|---|---|---|---|---|",
                      f"| chain graph | {_pct(ph['accuracy_map'])} | {_num(ph['p_true_mean_map'])} | {_num(ph['log_loss_map'])} | {_num(ph['brier_map'])} |",
                      f"| prior only | {_pct(ph['accuracy_prior'])} | {_num(ph['p_true_mean_prior'])} | {_num(ph['log_loss_prior'])} | {_num(ph['brier_prior'])} |"]
            if "accuracy_map_any_room" in ph:
                lines.append(f"| chain graph, either hypothesised room (the former score) | {_pct(ph['accuracy_map_any_room'])} | "
                             f"{_num(ph['p_true_mean_map_any_room'])} | {_num(ph['log_loss_map_any_room'])} | {_num(ph['brier_map_any_room'])} |")
            lines += ["", "Chain graph: `ConceptualMap.placeholder_next_room` -- P(the first new room behind the placeholder "
                      "is of category c), the room the robot enters; the former score normalised "
                      "`placeholder_categories`, which also counts the room beyond it."]
        else:
            lines.append(f"no frontier crossing had a placeholder nearby ({ph.get('probes', 0)} probes).")
        s = agg["speed"]
        lines += ["", "### Speed", "",
                  f"Mean per run: {_num(s['steps_mean'], '{:.0f}')} steps, {_num(s['inference_events_mean'], '{:.0f}')} "
                  f"inference events, {_num(s['run_s_mean'], '{:.1f}')} s for the whole run (simulation + mapping). "
                  f"Inference event: mean {_num(s['inference_ms_mean'], '{:.2f}')} ms, median "
                  f"{_num(s['inference_ms_median'], '{:.2f}')} ms, p95 {_num(s['inference_ms_p95'], '{:.2f}')} ms, max "
                  f"{_num(s['inference_ms_max'], '{:.1f}')} ms. Peak resident memory of a worker process "
                  f"{_num(s['peak_rss_mb_max'], '{:.0f}')} MB.", ""]
    hist = report.get("history") or []
    if hist:
        lines += ["## History (earlier figures of this file and why they changed)", ""]
        for i, h in enumerate(reversed(hist)):
            lines.append(f"* **Earlier run {len(hist) - i}** (`{h.get('command')}`) -- superseded because: "
                         f"{h.get('superseded_because')}")
            for name, row in (h.get("headline") or {}).items():
                bits = ", ".join(f"{k} {_pct(v) if isinstance(v, float) and not k.startswith('ece') and k != 'mapped_rooms_per_true_room' else v}"
                                 for k, v in row.items())
                lines.append(f"  * {name}: {bits}")
        lines.append("")
    failed = report.get("failed_jobs") or []
    if failed:
        lines += ["## Failed jobs", ""] + [f"* {f['building']} {f['sequence']}: {f['error']}" for f in failed] + [""]
    t = report.get("timing_s")
    if t:
        env = report.get("environment", {})
        lines += [f"Timing: models {t['models']:.1f} s (cached after the first run), batch {t['batch']:.1f} s, total "
                  f"{t['total']:.1f} s with {env.get('workers')} worker(s); Python {env.get('python')}.", ""]
    return "\n".join(lines)


def _round_floats(obj, digits: int = 5):
    """``obj`` (JSON-ready) with every float rounded to ``digits`` decimals (keeps the files small)."""
    if isinstance(obj, float):
        return round(obj, digits) if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _round_floats(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_round_floats(v, digits) for v in obj]
    if isinstance(obj, np.generic):
        return _round_floats(obj.item(), digits)
    if isinstance(obj, np.ndarray):
        return _round_floats(obj.tolist(), digits)
    return obj


def _compact(result: dict) -> dict:
    """A per-sequence result for the JSON file: full-map probabilities (4 decimals) and each variant's
    probability of the true category (``p_true``) and its natural log (``log_p_true``, floored at ln 1e-300):
    the per-room scores of paired comparisons between files.  The file's floats are rounded to 5 decimals
    (:func:`_round_floats`), which turns a ``p_true`` below 5e-6 into 0 (a 34.5-nat loss under the metrics'
    1e-15 floor); readers of the scores take ``log_p_true``, which keeps them to 5 decimals in nats.
    No presence pairs."""
    out = {k: v for k, v in result.items() if k not in ("rooms", "object_presence")}
    classes = list(result.get("classes") or [])

    def p_true(row) -> dict:
        if row.get("true_category") not in classes:
            return {}
        i = classes.index(row["true_category"])
        return {v: float(f"{float(p[i]):.4g}") for v, p in row["proba"].items()}

    def log_p_true(row) -> dict:
        if row.get("true_category") not in classes:
            return {}
        i = classes.index(row["true_category"])
        return {v: float(np.log(max(float(p[i]) / max(float(np.sum(p)), 1e-300), 1e-300)))
                for v, p in row["proba"].items()}

    out["rooms"] = [{**{k: v for k, v in row.items() if k != "proba"},
                     "proba_full": [round(float(x), 4) for x in row["proba"]["full"]],
                     "p_true": p_true(row), "log_p_true": log_p_true(row)} for row in result["rooms"]]
    out["object_presence_pairs"] = len(result.get("object_presence", []))
    if "figures" in out:  # file names only: the folder moves with the results
        out["figures"] = [Path(f).name for f in out["figures"]]
    return out


def _headline(report: Mapping[str, Any]) -> dict:
    """The headline figures of a results file (per test set), for the history."""
    out = {}
    for name, agg in (report.get("tests") or {}).items():
        v = agg.get("variants", {})
        row = {k: v[k]["accuracy"] for k in ("full", "no_connectivity", "with_connectivity") if k in v}
        if "full" in v:
            row["ece"] = v["full"].get("ece")
            band = v["full"].get("ece_if_calibrated")
            if band:
                row["ece_if_calibrated_median"] = band["median"]
                row["ece_if_calibrated_hi"] = band["hi"]
        rl = agg.get("room_level") or {}
        for k in ("visited_true_room_accuracy", "visited_ceiling_accuracy", "mapped_rooms_per_true_room", "place_accuracy"):
            if rl.get(k) is not None:
                row[k] = rl[k]
        parts = agg.get("parts", {})
        for part, ps in parts.items():
            row[f"part_{part}_true_rooms_correct"] = f"{ps['true_rooms_correct']} / {ps['true_rooms']}"
        out[name] = row
    return out


def _history(previous_json: Path, note: str | None) -> list[dict]:
    """History of a results file: the previous file's own history plus its headline figures, with
    ``note`` saying why they were superseded.  An unreadable previous file is skipped."""
    try:
        prev = json.loads(previous_json.read_text())
    except (OSError, ValueError):
        return []
    if not isinstance(prev, dict) or "tests" not in prev:
        return []
    hist = [h for h in prev.get("history", []) if isinstance(h, dict)]
    hist.append({"command": prev.get("command"), "headline": _round_floats(_headline(prev)),
                 "superseded_because": note or "re-run (no reason given)"})
    return hist
