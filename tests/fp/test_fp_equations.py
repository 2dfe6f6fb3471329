"""The paper's equations on small hand-made inputs, checked against hand values and scipy."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from fp_flight.fp.equations import (
    binary_entropy,
    chosen_component,
    coherence,
    info_probability,
    joint_probability,
    log_gaussian_diag,
    responsibilities,
)


def test_binary_entropy_bits():
    assert binary_entropy(0.5) == pytest.approx(1.0)
    assert binary_entropy(0.0) == 0.0 and binary_entropy(1.0) == 0.0
    # -0.25 log2 0.25 - 0.75 log2 0.75
    assert binary_entropy(0.25) == pytest.approx(0.5 + 0.75 * np.log2(4 / 3))


def test_info_probability_is_gain_over_total():
    np.testing.assert_allclose(info_probability(np.array([1.0, 3.0, 0.0])), [0.25, 0.75, 0.0])
    np.testing.assert_allclose(info_probability(np.zeros(4)), [0.25] * 4)
    assert info_probability(np.zeros(0)).shape == (0,)
    np.testing.assert_allclose(info_probability(np.array([1e308, 1e308])), [0.5, 0.5])


def test_log_gaussian_diag_matches_scipy():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(7, 3)) * 3
    means = rng.normal(size=(2, 3))
    var = rng.uniform(0.2, 4.0, (2, 3))
    got = log_gaussian_diag(x, means, var)
    for k in range(2):
        ref = multivariate_normal(means[k], np.diag(var[k])).logpdf(x)
        np.testing.assert_allclose(got[:, k], ref, rtol=1e-10)


def test_responsibilities_by_hand():
    # two unit-variance 1-D-like components at x = 0 and x = 2, weights 0.25 / 0.75;
    # the point x = 1 is equidistant, so P(k | x) = alpha_k
    means = np.array([[0.0, 0, 0], [2.0, 0, 0]])
    var = np.ones((2, 3))
    r = responsibilities(np.array([[1.0, 0, 0]]), np.array([0.25, 0.75]), means, var)
    np.testing.assert_allclose(r, [[0.25, 0.75]])
    # x = 0: ratio alpha_0 e^0 : alpha_1 e^-2
    r0 = responsibilities(np.zeros((1, 3)), np.array([0.25, 0.75]), means, var)[0]
    a, b = 0.25, 0.75 * np.exp(-2.0)
    np.testing.assert_allclose(r0, [a / (a + b), b / (a + b)])


def test_chosen_component_uses_weights_and_density():
    means = np.array([[0.0, 0, 0], [2.0, 0, 0]])
    var = np.ones((2, 3))
    # halfway between: the heavier component wins
    assert chosen_component(np.array([1.0, 0, 0]), np.array([0.3, 0.7]), means, var) == 1
    assert chosen_component(np.array([1.0, 0, 0]), np.array([0.7, 0.3]), means, var) == 0
    # on top of component 0, even with a smaller weight: 0.2 e^0 > 0.8 e^-2
    assert chosen_component(np.zeros(3), np.array([0.2, 0.8]), means, var) == 0


def test_coherence_is_normalised_density():
    x = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.0, 2.0, 0]])
    mean, var = np.zeros(3), np.array([1.0, 4.0, 1.0])
    dens = multivariate_normal(mean, np.diag(var)).pdf(x)
    np.testing.assert_allclose(coherence(x, mean, var), dens / dens.sum())
    assert coherence(np.zeros((0, 3)), mean, var).shape == (0,)


def test_coherence_far_away_does_not_underflow():
    x = np.array([[1e4, 0, 0], [1e4 + 1, 0, 0]])
    c = coherence(x, np.zeros(3), np.full(3, 0.01))
    assert np.all(np.isfinite(c)) and c.sum() == pytest.approx(1.0)
    assert c[0] == pytest.approx(1.0)


def test_joint_is_product():
    np.testing.assert_allclose(
        joint_probability(np.array([0.5, 0.5]), np.array([0.9, 0.1])), [0.45, 0.05])
