"""The whole evaluation (:func:`run_evaluation`): models, the batch of test sequences, aggregation and the
results files."""

from __future__ import annotations

import json
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from semgraph.atomicio import atomic_write_text
from semgraph.datasets import cold
from semgraph.evaluation import batch
from semgraph.evaluation.protocol.aggregation import aggregate
from semgraph.evaluation.protocol.models import load_or_train_models
from semgraph.evaluation.protocol.report import (
    _compact,
    _history,
    _round_floats,
    report_markdown,
)
from semgraph.evaluation.protocol.scoring import evaluate_sequence
from semgraph.evaluation.protocol.settings import (
    DEFAULT_WORLD_MODEL,
    MATCHED_TEST,
    PAPER_FLOOR6,
    TRAIN_BUILDING,
    ProtocolError,
    input_provenance,
    laser_floorplans_option,
    room_geometry_source,
)
from semgraph.evaluation.protocol.worlds import (
    default_train_floors,
    select_test_sequences,
)
from semgraph.mapper import MapperConfig
from semgraph.viz.summary import plot_summary


def _default_suite_jobs(models, out: Path, stem: str, *, quick: bool, seed: int, max_steps: int | None,
                        sequences, saarbrucken_per_map: int, matched_world: bool, figures: bool, indep: dict) -> list[dict]:
    """Jobs of the paper's suite: Stockholm floor 6 and Saarbrücken (independent world) and floor 6 again in
    the matched world (see :func:`run_evaluation`)."""
    floor6 = list(sequences) if sequences else select_test_sequences("Stockholm", floor="floor6")
    if quick:
        floor6 = floor6[:1] if sequences else ["floor6_cloudy_a1"]
        max_steps = max_steps or 150
        saarbrucken_per_map = 0
        matched_world = False
    known = set(select_test_sequences("Stockholm", floor="floor6"))
    bad = [s for s in floor6 if s not in known]
    if bad:
        raise ProtocolError(f"not Stockholm floor-6 sequences: {bad}; known: {sorted(known)}")
    jobs = [{"building": "Stockholm", "sequence": s, "models": models, "seed": seed, "max_steps": max_steps,
             "test": "Stockholm floor 6", **indep} for s in floor6]
    fig_seq = "floor6_cloudy_a1" if "floor6_cloudy_a1" in floor6 else floor6[0]
    if figures:
        for j in jobs:
            if j["sequence"] == fig_seq:
                j["figures_dir"] = str(out)
                j["figure_prefix"] = f"{stem}_{fig_seq}_"
    if saarbrucken_per_map:
        jobs += [{"building": "Saarbrucken", "sequence": s, "models": models, "seed": seed, "max_steps": max_steps,
                  "test": "Saarbrücken (trained on Stockholm)", **indep}
                 for s in select_test_sequences("Saarbrucken", floor=None, limit_per_map=saarbrucken_per_map)]
    if matched_world:
        jobs += [{"building": "Stockholm", "sequence": s, "models": models, "seed": seed, "max_steps": max_steps,
                  "world": "matched", "world_appearance": "typical", "test": MATCHED_TEST} for s in floor6]
    return jobs


def run_evaluation(
    out: str | Path,
    *,
    quick: bool = False,
    workers: int = 2,
    ray_address: str | None = None,
    seed: int = 0,
    max_steps: int | None = None,
    sequences: Sequence[str] | None = None,
    saarbrucken_per_map: int = 2,
    matched_world: bool = True,
    world_model: str = DEFAULT_WORLD_MODEL,
    ontology_source: str = "learned",
    figures: bool = True,
    progress: bool = True,
    train_building: str = TRAIN_BUILDING,
    train_floors: Sequence[str] | None = None,
    test_buildings: Sequence[str] | None = None,
    per_map: int | None = 2,
    size_classes: str = "selected",
    shape_classes: str = "selected",
    count_model: str = "selected",
    laser_stretch: float = 1.0,
    laser_floorplans: str | None = "auto",
    unscored_rooms: str = "pass-through",
    connectivity_alpha_by: str = "other-buildings",
    history_note: str | None = None,
) -> tuple[dict, dict[str, Path | None]]:
    """The whole protocol: models, batch of test sequences (:func:`semgraph.evaluation.run_batch`),
    aggregation, ``paper_eval.json`` / ``paper_eval.md`` and PNGs in ``out`` (``paper_eval_quick.*``
    with ``quick``: one floor-6 sequence truncated to 150 steps, 8 training places per sequence, no
    Saarbrücken, no matched-world set).  Test sets, all but the last in the *independent* world (room
    looks, objects and detector rates from the world model ``world_model``, the headline): Stockholm
    floor 6, Saarbrücken (``saarbrucken_per_map`` sequences per map, 0 skips), and -- with
    ``matched_world`` -- Stockholm floor 6 in the *matched* world (drawn from the ontology under test:
    an upper bound, not a result).  ``train_building`` / ``train_floors`` / ``test_buildings`` choose
    another split (any COLD-layout building under the data root; training maps default to the paper's
    floors for Stockholm and all maps elsewhere; test sequences are every sequence of a test building
    not on a training map, at most ``per_map`` per map); the files are then ``eval_<train>_to_<test>.*``.
    The headline figures of the results file this run replaces are kept in its ``history`` with
    ``history_note`` (why they changed).  ``laser_stretch`` and ``laser_floorplans`` (shape / size also
    trained on scans in maps drawn from the floor plans of that type): see
    :func:`~semgraph.evaluation.protocol.models.train_protocol_models` (1: off, the default); so is
    ``unscored_rooms`` (connectivity through rooms without a category: ``"pass-through"``, the default, or
    ``"drop"``) and ``connectivity_alpha_by`` (``"other-buildings"``, the default, or ``"training-floors"``).
    Returns ``(report, {"json": .., "md": .., "summary_png": .., ...})``."""


    t0 = time.perf_counter()
    out = Path(out)
    try:
        train_b = cold._building(train_building)
        test_bs = None if test_buildings is None else [cold._building(b) for b in test_buildings]
    except ValueError as exc:
        raise ProtocolError(str(exc)) from None
    floors = list(train_floors) if train_floors else default_train_floors(train_b)
    plans = laser_floorplans_option(laser_floorplans)  # a bad value fails before any training
    custom = test_bs is not None or train_b != TRAIN_BUILDING or train_floors is not None
    if custom and not test_bs:
        raise ProtocolError(f"training on {train_b} {floors}: name the test building(s) (--test BUILDING)")
    out.mkdir(parents=True, exist_ok=True)
    stem = "paper_eval_quick" if quick else "paper_eval"
    if custom:
        stem = (f"eval_{train_b}_to_{'_'.join(test_bs)}" + ("_quick" if quick else "")).lower()
    train_places = 8 if quick else 40
    models = load_or_train_models(building=train_b, floors=tuple(floors), ontology_source=ontology_source,
                                  max_places_per_sequence=train_places, world="independent", world_model=world_model,
                                  size_classes=size_classes, shape_classes=shape_classes, count_model=count_model,
                                  **({"laser_stretch": float(laser_stretch)} if laser_stretch != 1.0 else {}),
                                  **({"laser_floorplans": plans} if plans != "auto" else {}),
                                  **({"unscored_rooms": unscored_rooms} if unscored_rooms != "pass-through" else {}),
                                  **({"connectivity_alpha_by": connectivity_alpha_by}
                                     if connectivity_alpha_by != "other-buildings" else {}),
                                  room_extent_max_steps=150 if quick else None, workers=max(1, int(workers or 1)),
                                  progress=progress)
    t_models = time.perf_counter() - t0
    indep = {"world": "independent", "world_model": world_model}
    if custom:
        if quick:
            max_steps = max_steps or 150
        train_keys = {cold.groundtruth_key(train_b, f) for f in floors}
        jobs = []
        for b in test_bs:
            seqs = select_test_sequences(b, floor=None, limit_per_map=None if quick else per_map)
            if b == train_b:
                seqs = [q for q in seqs if cold.groundtruth_key(b, q) not in train_keys]
            if sequences:
                seqs = [q for q in seqs if q in set(sequences)]
            if quick:
                seqs = seqs[:1]
            if not seqs:
                raise ProtocolError(f"no {b} test sequences left (training maps {sorted(train_keys)} excluded)")
            name = f"{b} (trained on {train_b} {', '.join(sorted(train_keys))})"
            jobs += [{"building": b, "sequence": q, "models": models, "seed": seed, "max_steps": max_steps,
                      "test": name, **indep} for q in seqs]
        if figures and jobs:
            jobs[0]["figures_dir"] = str(out)
            jobs[0]["figure_prefix"] = f"{stem}_{jobs[0]['sequence']}_"
        matched_world = False
    else:
        jobs = _default_suite_jobs(models, out, stem, quick=quick, seed=seed, max_steps=max_steps, sequences=sequences,
                                   saarbrucken_per_map=saarbrucken_per_map, matched_world=matched_world,
                                   figures=figures, indep=indep)
        if quick:
            max_steps = max_steps or 150
    t1 = time.perf_counter()
    results = batch.run_batch(evaluate_sequence, jobs, workers=workers, ray_address=ray_address, progress=progress)
    t_batch = time.perf_counter() - t1
    failed = [{"sequence": r.job["sequence"], "building": r.job["building"], "error": r.error} for r in results if not r.ok]
    prior = np.asarray(models.ontology.category_prior(), dtype=float)
    tests: dict[str, dict] = {}
    per_test: dict[str, list[dict]] = {}
    for r in results:
        if r.ok:
            per_test.setdefault(r.job["test"], []).append(r.value)
    for name, vals in per_test.items():
        try:
            tests[name] = aggregate(vals, prior=prior)
        except ProtocolError as exc:
            failed.append({"sequence": name, "building": "", "error": str(exc)})
    if not tests:
        raise ProtocolError("every evaluation job failed: " + "; ".join(f"{f['sequence']}: {f['error']}" for f in failed))
    cmd = "semgraph eval" + (" --quick" if quick else "") + f" --workers {workers}" + (f" --ray {ray_address}" if ray_address else "")
    if not custom:  # the options that change which tests run (so the command reproduces the file)
        cmd += (f" --saarbrucken-per-map {saarbrucken_per_map}" if saarbrucken_per_map != 2 else "") + \
            ("" if matched_world or quick else " --no-matched-world") + \
            (f" --sequences {' '.join(sequences)}" if sequences else "")
    cmd += (f" --size-classes {size_classes}" if size_classes != "selected" else "") + \
        (f" --shape-classes {shape_classes}" if shape_classes != "selected" else "") + \
        (f" --count-model {count_model}" if count_model != "selected" else "") + \
        (f" --laser-stretch {laser_stretch:g}" if laser_stretch != 1.0 else "") + \
        (f" --laser-floorplans {plans}" if plans != "auto" else "") + \
        (f" --unscored-rooms {unscored_rooms}" if unscored_rooms != "pass-through" else "") + \
        (f" --connectivity-alpha {connectivity_alpha_by}" if connectivity_alpha_by != "other-buildings" else "") + \
        (f" --seed {seed}" if seed else "") + (f" --max-steps {max_steps}" if max_steps and not quick else "")
    if custom:
        cmd += f" --train {train_b}" + (f" --train-floors {' '.join(train_floors)}" if train_floors else "") + \
            f" --test {' '.join(test_bs)}"
    report = {
        "command": cmd,
        "command_note": f"Generated by `{cmd}` (equivalently `python benchmarks/paper_eval.py`).",
        "quick": quick,
        "seed": seed,
        "max_steps": max_steps,
        "paper_floor6": PAPER_FLOOR6,
        "inputs": input_provenance(world_model),
        "worlds": {name: ("matched" if name == MATCHED_TEST else "independent") for name in tests},
        "models": models.info,
        "mapper": {"place_evidence": MapperConfig().place_evidence,
                   "room_connectivity_factors": MapperConfig().room_connectivity_factors,
                   "room_extent": sorted(models.room_extent_models),
                   "place_geometry_readings": MapperConfig().place_geometry_readings,
                   "room_geometry": room_geometry_source(models)},
        "tests": tests,
        "failed_jobs": failed,
        "sequences": {f"{r.job['test']} / {r.job['sequence']}": _compact(r.value) for r in results if r.ok},
        "timing_s": {"models": t_models, "batch": t_batch, "total": time.perf_counter() - t0,
                     "per_job": {f"{r.job['test']} / {r.job['sequence']}": r.duration_s for r in results}},
        "environment": {"python": sys.version.split()[0], "platform": platform.platform(), "workers": workers,
                        "ray": ray_address},
    }
    paths: dict[str, Path | None] = {"json": out / f"{stem}.json", "md": out / f"{stem}.md"}
    report["history"] = _history(paths["json"], history_note)
    if figures:
        paths["summary_png"] = plot_summary(report, out / f"{stem}_summary.png")
        for r in results:
            if r.ok and r.value.get("figures"):
                for i, f in enumerate(r.value["figures"]):
                    paths[f"run_png_{i}"] = Path(f)
    md = report_markdown(report)
    atomic_write_text(paths["json"], json.dumps(_round_floats(report), indent=1))
    atomic_write_text(paths["md"], md)
    return report, paths
