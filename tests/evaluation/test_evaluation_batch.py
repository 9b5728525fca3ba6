"""Tests of semgraph.evaluation.batch: process pool, serial, Ray (local instance) backends."""

from __future__ import annotations

import os
import random
import sys
import time

import numpy as np
import pytest

from semgraph.evaluation.batch import BatchError, JobResult, job_seed, parameter_grid, run_batch


# job functions must live at module level (picklable by reference)
def square_or_fail(job):
    if job.get("fail"):
        raise ValueError(f"bad job {job['x']}")
    return {"y": job["x"] ** 2, "np": float(np.random.random()), "py": random.random(), "pid": os.getpid()}


def draw_with_seed(job, seed):
    return float(np.random.default_rng(seed).random()) + job


def crash_worker(job):
    if job == 1:
        os._exit(3)  # simulates a segfaulting job
    time.sleep(0.05)
    return job


JOBS = [{"x": i, "fail": i == 3} for i in range(6)]


def _check_results(results: list[JobResult], base_seed: int = 0) -> None:
    assert [r.index for r in results] == list(range(len(JOBS)))
    assert [r.job for r in results] == JOBS
    for r in results:
        assert r.seed == job_seed(base_seed, r.index)
        if r.index == 3:
            assert not r.ok and r.value is None
            assert r.error == "ValueError: bad job 3"
            assert "raise ValueError" in r.traceback
        else:
            assert r.ok and r.error is None, r.error
            assert r.value["y"] == r.index**2
            # the worker seeded numpy's global generator and Python's random with the job seed
            assert r.value["np"] == np.random.RandomState(r.seed).random()
            assert r.value["py"] == random.Random(r.seed).random()
            assert r.duration_s >= 0 and r.worker


def test_process_pool_two_workers_order_errors_seeds():
    results = run_batch(square_or_fail, JOBS, workers=2, progress=False)
    _check_results(results)
    pids = {r.value["pid"] for r in results if r.ok}
    assert os.getpid() not in pids  # ran in worker processes


def test_serial_matches_pool_and_seeds_do_not_depend_on_workers():
    serial = run_batch(square_or_fail, JOBS, workers=1, progress=False)
    _check_results(serial)
    assert {r.value["pid"] for r in serial if r.ok} == {os.getpid()}
    pooled = run_batch(square_or_fail, JOBS, workers=2, progress=False, mp_context="spawn")
    assert [r.value["np"] if r.ok else None for r in serial] == [r.value["np"] if r.ok else None for r in pooled]
    other = run_batch(square_or_fail, JOBS, workers=1, progress=False, base_seed=5)
    _check_results(other, base_seed=5)
    assert other[0].value["np"] != serial[0].value["np"]


def test_pass_seed_and_raise_errors():
    res = run_batch(draw_with_seed, [10, 20], workers=2, pass_seed=True, progress=False)
    expected = [np.random.default_rng(job_seed(0, i)).random() + j for i, j in enumerate([10, 20])]
    assert [r.value for r in res] == expected
    with pytest.raises(BatchError, match=r"1 of 6 jobs failed:\n  job 3: ValueError: bad job 3"):
        run_batch(square_or_fail, JOBS, workers=1, progress=False, raise_errors=True)


def test_dead_worker_is_isolated_and_the_rest_completes():
    res = run_batch(crash_worker, [0, 1, 2, 3, 4], workers=2, progress=False)
    assert [r.index for r in res] == [0, 1, 2, 3, 4]
    assert not res[1].ok and "died while running this job (also when re-run alone)" in res[1].error
    assert "BrokenProcessPool" in res[1].error
    assert [r.value for r in res if r.index != 1] == [0, 2, 3, 4]
    assert all(r.ok for r in res if r.index != 1)


def test_argument_validation_and_helpers():
    with pytest.raises(BatchError, match="cannot be pickled.*module level"):
        run_batch(lambda j: j, [1, 2], workers=2, progress=False)
    assert [r.value for r in run_batch(lambda j: j + 1, [1, 2], workers=1, progress=False)] == [2, 3]
    with pytest.raises(BatchError, match="workers must be a positive int"):
        run_batch(square_or_fail, JOBS, workers=0)
    with pytest.raises(BatchError, match="callable"):
        run_batch(42, JOBS)
    assert run_batch(square_or_fail, [], workers=2) == []
    assert job_seed(0, 1) == job_seed(0, 1) != job_seed(0, 2)
    assert job_seed(1, 1) != job_seed(0, 1)
    grid = parameter_grid(["f4", "f6"], alpha=[0.5, 1.0], mode=["full"])
    assert grid[1] == {"map": "f4", "alpha": 1.0, "mode": "full"} and len(grid) == 4
    with pytest.raises(BatchError, match="parameter 'alpha' must be a sequence"):
        parameter_grid(["f4"], alpha=0.5)


def test_missing_ray_gives_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` raise ImportError
    with pytest.raises(BatchError, match=r"Ray is not installed.*semgraph\[ray\]"):
        run_batch(square_or_fail, JOBS, ray_address="local", progress=False)


@pytest.mark.slow  # starts a local Ray instance: ~7 s alone, ~10 s on a loaded machine
def test_ray_local_instance():
    ray = pytest.importorskip("ray", reason="Ray is an optional extra (pip install 'semgraph[ray]')")
    from ray import cloudpickle

    # Ray workers do not have tests/ on sys.path: ship this module's functions by value
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        results = run_batch(square_or_fail, JOBS, workers=2, ray_address="local", progress=False)
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert not ray.is_initialized()  # the instance started for the batch is shut down
    _check_results(results)
    serial = run_batch(square_or_fail, JOBS, workers=1, progress=False)
    assert [r.value["np"] if r.ok else None for r in results] == [r.value["np"] if r.ok else None for r in serial]
