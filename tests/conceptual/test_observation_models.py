"""The small pure functions behind the conceptual map's tables (semgraph.conceptual.observation_models)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import poisson

from semgraph.conceptual.observation_models import (
    DEFAULT_MAX_COUNT,
    count_assertion_likelihood,
    count_state_names,
    count_values,
    detection_likelihood,
    hypothesised_room_categories,
    placeholder_room_probability,
    placeholder_space_probability,
    poisson_count_table,
)


def test_poisson_count_table_rows_and_tail():
    t = poisson_count_table(np.array([0.0, 1.0, 3.0]), max_count=5)
    assert t.shape == (3, 6)
    np.testing.assert_allclose(t.sum(axis=1), 1.0)
    np.testing.assert_allclose(t[0], [1, 0, 0, 0, 0, 0])  # lambda = 0: never present
    np.testing.assert_allclose(t[1, :5], poisson.pmf(np.arange(5), 1.0))
    assert t[2, 5] == pytest.approx(poisson.sf(4, 3.0))  # "5 or more"
    with pytest.raises(ValueError, match=">= 0"):
        poisson_count_table(np.array([-1.0]))
    with pytest.raises(ValueError):
        poisson_count_table(np.array([np.nan]))


def test_count_states():
    assert count_state_names(3) == ["0", "1", "2", "3+"]
    np.testing.assert_array_equal(count_values(3), [0, 1, 2, 3])
    assert len(count_state_names()) == DEFAULT_MAX_COUNT + 1


def test_detection_likelihood_perfect_and_noisy_detector():
    # a perfect detector: d detections <=> exactly d objects
    np.testing.assert_allclose(detection_likelihood(2, 1.0, 1.0, 4), [0, 0, 1, 0, 0])
    np.testing.assert_allclose(detection_likelihood(0, 1.0, 1.0, 4), [1, 0, 0, 0, 0])
    # searched but not seen: p(0 det | n) = tn * (1 - tp)^n, decreasing in n
    lik0 = detection_likelihood(0, 0.8, 0.9, 5)
    np.testing.assert_allclose(lik0, 0.9 * 0.2 ** np.arange(6))
    # one detection: false alarm when n = 0, else a hit or a false alarm
    lik1 = detection_likelihood(1, 0.8, 0.9, 5)
    assert lik1[0] == pytest.approx(0.1 * 0.5)
    assert lik1[1] == pytest.approx(0.8 * 0.9 + 0.2 * 0.1 * 0.5)
    assert lik1[1] > lik1[0]
    # for every n the likelihoods over d = 0.. sum to 1 (a proper observation model)
    total = sum(detection_likelihood(d, 0.7, 0.8, 4) for d in range(60))
    np.testing.assert_allclose(total, 1.0, atol=1e-9)
    with pytest.raises(ValueError, match=">= 0"):
        detection_likelihood(-1, 0.8, 0.8)
    with pytest.raises(ValueError, match="true_positive"):
        detection_likelihood(1, 1.2, 0.8)
    with pytest.raises(ValueError, match="impossible"):
        detection_likelihood(3, 1.0, 1.0, 2)  # no false alarms, at most "2+" objects... 3 > n for n < 3


def test_count_assertion_likelihood():
    lik = count_assertion_likelihood(2, 0.8, 4)
    np.testing.assert_allclose(lik, [0.05, 0.05, 0.8, 0.05, 0.05])
    np.testing.assert_allclose(count_assertion_likelihood("2", 0.8, 4), lik)
    np.testing.assert_allclose(count_assertion_likelihood(9, 0.8, 4)[-1], 0.8)  # saturates in "4+"
    present = count_assertion_likelihood("present", 0.8, 4)
    np.testing.assert_allclose(present, [0.2, 0.8, 0.8, 0.8, 0.8])
    absent = count_assertion_likelihood("absent", 0.8, 4)
    np.testing.assert_allclose(absent, [0.8, 0.2, 0.2, 0.2, 0.2])
    # "present" must favour n >= 1 whatever the number of states
    for k in (1, 4, 16, 50):
        p = count_assertion_likelihood("yes", 0.8, k)
        assert p[1:].min() > p[0]
    with pytest.raises(ValueError, match="count, 'present' or 'absent'"):
        count_assertion_likelihood("many")
    with pytest.raises(ValueError, match=">= 0"):
        count_assertion_likelihood(-1)


def test_placeholder_probabilities():
    assert placeholder_space_probability(0.0) == 0.0
    assert placeholder_space_probability(5.0, 5.0) == pytest.approx(1 - math.exp(-1))
    assert placeholder_space_probability(1e6) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="associated space"):
        placeholder_space_probability(-1.0)
    with pytest.raises(ValueError, match="associated space"):
        placeholder_space_probability(float("inf"))
    with pytest.raises(ValueError, match="scale"):
        placeholder_space_probability(1.0, 0.0)
    assert placeholder_room_probability(0.0, 0.0) == 0.0
    assert placeholder_room_probability(1.0, 0.0) == 1.0
    assert placeholder_room_probability(0.0, 0.4) == pytest.approx(0.4)
    assert placeholder_room_probability(0.5, 0.4) == pytest.approx(0.4 * 0.5 + 0.5)
    with pytest.raises(ValueError, match="doorway"):
        placeholder_room_probability(-0.1, 0.5)
    with pytest.raises(ValueError, match="p\\(ph\\)"):
        placeholder_room_probability(0.5, 1.5)


@settings(max_examples=40, deadline=None)
@given(st.floats(0, 1), st.floats(0, 1))
def test_room_probability_is_a_probability_and_at_least_the_doorway(pd, pph):
    p = placeholder_room_probability(pd, pph)
    assert max(pd, pph) - 1e-12 <= p <= 1.0 + 1e-12


def brute_force_hypotheses(anchor, conn, prior):
    """Enumerate the extended model: anchor X ~ b, H1 | X ~ phi(X, H1) pi(H1), H2 | H1 likewise."""
    n = len(prior)
    one = np.zeros(n)
    two = np.zeros(n)
    z1 = z2 = 0.0
    for x in range(n):
        for h1 in range(n):
            w1 = anchor[x] * conn[x, h1] * prior[h1]
            one[h1] += w1
            z1 += w1
            for h2 in range(n):
                w2 = w1 * conn[h1, h2] * prior[h2]
                z2 += w2
                for c in {h1, h2}:
                    two[c] += w2
    return one / z1, two / z2


def test_hypothesised_room_categories_match_enumeration():
    rng = np.random.default_rng(3)
    n = 4
    anchor = rng.dirichlet(np.ones(n))
    conn = rng.uniform(0.1, 1, (n, n))
    conn = conn + conn.T
    prior = rng.dirichlet(np.ones(n))
    p_one, p_two = hypothesised_room_categories(anchor * 7.0, conn, prior)  # unnormalised anchor is fine
    b_one, b_two = brute_force_hypotheses(anchor, conn, prior)
    np.testing.assert_allclose(p_one, b_one, atol=1e-12)
    np.testing.assert_allclose(p_two, b_two, atol=1e-12)
    assert p_one.sum() == pytest.approx(1.0)
    assert 1.0 - 1e-12 <= p_two.sum() <= 2.0 + 1e-12


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 5), st.integers(0, 10_000))
def test_next_room_categories_is_the_h1_marginal_by_enumeration(n, seed):
    """Enumerate the extended model: room X ~ b, configuration (2) X - H1 with weight
    phi(x, h1) pi(h1), configuration (3) X - H1 - H2 with phi(x, h1) pi(h1) phi(h1, h2) pi(h2); each
    configuration normalised and weighted 1/2; the marginal of H1."""
    import itertools

    from semgraph.conceptual.observation_models import next_room_categories

    rng = np.random.default_rng(seed)
    b = rng.dirichlet(np.ones(n))
    phi = rng.uniform(0.1, 3.0, (n, n))
    phi = 0.5 * (phi + phi.T)
    pi = rng.dirichlet(np.ones(n))
    two = np.zeros(n)
    for x, h1 in itertools.product(range(n), repeat=2):
        two[h1] += b[x] * phi[x, h1] * pi[h1]
    three = np.zeros(n)
    for x, h1, h2 in itertools.product(range(n), repeat=3):
        three[h1] += b[x] * phi[x, h1] * pi[h1] * phi[h1, h2] * pi[h2]
    want = 0.5 * two / two.sum() + 0.5 * three / three.sum()
    got = next_room_categories(b, phi, pi)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    assert got.sum() == pytest.approx(1.0)


def test_conceptual_map_next_room_sums_to_one_and_follows_the_anchor():
    from semgraph.conceptual import ConceptualMap

    cmap = ConceptualMap("office")
    cmap.add_room("h")
    cmap.assert_category("h", "hallway")
    cmap.set_placeholder("ph", "h", 0.9, 4.0)
    cmap.infer()
    nxt = cmap.placeholder_next_room("ph")
    assert sum(nxt.values()) == pytest.approx(1.0) and set(nxt) == set(cmap.categories)
    C, pi = cmap._connectivity, cmap._prior
    b = cmap.category("h").probabilities
    w = (b @ C) * pi
    joint = w[:, None] * C * pi[None, :]
    want = 0.5 * w / w.sum() + 0.5 * joint.sum(axis=1) / joint.sum()
    np.testing.assert_allclose([nxt[c] for c in cmap.categories], want, atol=1e-12)
