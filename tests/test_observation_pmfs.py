"""The numpy Poisson / Binomial pmfs of the observation models (used instead of scipy.stats for a fast
start) agree with scipy.stats, an independent implementation."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from semgraph.conceptual import observation_models as om


@settings(max_examples=60, deadline=None)
@given(lam=st.one_of(st.just(0.0), st.floats(1e-12, 500.0)), max_count=st.integers(1, 60))
def test_poisson_count_table_matches_scipy(lam, max_count):
    from scipy.stats import poisson

    table = om.poisson_count_table(np.array([lam, 2.0]), max_count)
    n = np.arange(max_count)
    ref = np.concatenate([poisson.pmf(n, lam), [poisson.sf(max_count - 1, lam)]])
    ref /= ref.sum()
    assert table.shape == (2, max_count + 1)
    np.testing.assert_allclose(table[0], ref, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(table.sum(axis=1), 1.0)


@settings(max_examples=60, deadline=None)
@given(k=st.integers(0, 30), p=st.one_of(st.sampled_from([0.0, 1.0]), st.floats(1e-9, 1 - 1e-9)),
       n_max=st.integers(0, 40))
def test_binomial_pmf_matches_scipy(k, p, n_max):
    from scipy.stats import binom

    n = np.arange(n_max + 1)
    np.testing.assert_allclose(om._binom_pmf(k, n, p), binom.pmf(k, n, p), rtol=1e-8, atol=1e-13)
