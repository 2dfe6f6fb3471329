"""The paper's equations (Sec. II-B) as small vectorised functions on numpy arrays.

All positions are world-frame (ENU) metres; covariances are diagonal (variances in m^2),
as in the paper's scikit-learn setting (``covariance_type="diag"``).
"""

from __future__ import annotations

import numpy as np
from scipy.special import logsumexp, softmax


def binary_entropy(p: np.ndarray | float) -> np.ndarray:
    """Shannon entropy in bits of a binary cell with occupancy probability ``p``.

    H(p) = -p log2 p - (1 - p) log2(1 - p); 0 log 0 is 0. H(0.5) = 1 bit (an unknown cell),
    H(0) = H(1) = 0 (a known cell).
    """
    p = np.clip(np.asarray(p, dtype=float), 0.0, 1.0)
    q = 1.0 - p
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -(np.where(p > 0, p * np.log2(p), 0.0) + np.where(q > 0, q * np.log2(q), 0.0))
    return h


def info_probability(gains: np.ndarray) -> np.ndarray:
    """P(I | xi) = I(xi) / sum I over the viewpoints; uniform when every gain is zero."""
    gains = np.asarray(gains, dtype=float)
    if gains.size == 0:
        return gains.copy()
    top = gains.max()
    if top <= 0.0:
        return np.full(gains.shape, 1.0 / gains.size)
    scaled = gains / top  # the sum of huge gains must not overflow
    return scaled / scaled.sum()


def log_gaussian_diag(x: np.ndarray, means: np.ndarray, variances: np.ndarray) -> np.ndarray:
    """log N(x | mu_k, diag(var_k)) for points (N, d) and components (K, d) -> (N, K)."""
    x = np.asarray(x, dtype=float)
    means = np.atleast_2d(means)
    variances = np.atleast_2d(variances)
    inv = 1.0 / variances
    # sum_d (x - mu)^2 / var, expanded to stay (N, K) without an (N, K, d) temporary
    maha = (x**2) @ inv.T - 2.0 * x @ (means * inv).T + np.sum(means**2 * inv, axis=1)
    log_det = np.sum(np.log(2.0 * np.pi * variances), axis=1)
    return -0.5 * (np.maximum(maha, 0.0) + log_det)


def responsibilities(
    x: np.ndarray, weights: np.ndarray, means: np.ndarray, variances: np.ndarray
) -> np.ndarray:
    """P(k | xi) = alpha_k N(xi | mu_k, S_k) / sum_j alpha_j N(xi | mu_j, S_j) -> (N, K)."""
    with np.errstate(divide="ignore"):
        log_w = np.log(np.asarray(weights, dtype=float))
    return softmax(log_gaussian_diag(x, means, variances) + log_w, axis=1)


def chosen_component(
    robot: np.ndarray, weights: np.ndarray, means: np.ndarray, variances: np.ndarray
) -> int:
    """Mixture allocation k_c = argmax_k alpha_k N(robot | mu_k, S_k)."""
    with np.errstate(divide="ignore"):
        score = np.log(np.asarray(weights, dtype=float)) + log_gaussian_diag(
            np.asarray(robot, dtype=float).reshape(1, -1), means, variances
        )[0]
    return int(np.argmax(score))


def coherence(x: np.ndarray, mean: np.ndarray, variance: np.ndarray) -> np.ndarray:
    """Cluster coherence P(k_c | xi) = N(xi | mu_kc, S_kc) / sum over viewpoints of the same."""
    if len(x) == 0:
        return np.zeros(0)
    log_p = log_gaussian_diag(x, mean, variance)[:, 0]
    return np.exp(log_p - logsumexp(log_p))


def joint_probability(info: np.ndarray, coh: np.ndarray) -> np.ndarray:
    """P(k_c, I | xi) = P(I | xi) * P(k_c | xi) (conditionally independent, as in the paper)."""
    return np.asarray(info) * np.asarray(coh)
