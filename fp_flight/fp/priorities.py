"""The result of one frontier prioritization: P(I|xi), P(k_c|xi), P(k_c, I|xi) per viewpoint."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from fp_flight.fp.equations import responsibilities as _responsibilities


@dataclass(frozen=True)
class Priorities:
    """Priorities of N viewpoints (Sec. II-B of the paper), indices refer to the input order.

    Attributes:
        joint: (N,) P(k_c, I | xi) = P(I | xi) * P(k_c | xi), the product of two distributions
            that each sum to 1 (so ``joint`` itself does not sum to 1, as in the paper).
        info: (N,) P(I | xi) = I / sum I; uniform when every gain is zero. Sums to 1.
        coherence: (N,) P(k_c | xi) = N(xi | mu_kc, Sigma_kc) / sum over viewpoints. Sums to 1.
            K-means ablation: 1 / |cluster k_c| inside the chosen cluster, 0 outside.
        component: k_c, index into ``means`` / ``weights`` (-1 when N = 0).
        n_components: effective number of mixture components (see ``FrontierPrioritizer``).
        order: (N,) viewpoint indices, best (highest joint) first; ties keep input order.
        means: (K, 3) world-frame (ENU, m) means of the effective components.
        variances: (K, 3) diagonal covariances of the effective components, m^2 (ones for
            the K-means ablation, whose k_c is the nearest centre).
        weights: (K,) mixture weights alpha_k of the effective components (renormalised).
        labels: (N,) hard cluster of each viewpoint for the K-means ablation, else None.
        positions: (N, 3) the viewpoint positions this result refers to (a copy).
        latency_ms: wall time of the ``prioritize`` call, ms (perf counter, not mission time).
    """

    joint: np.ndarray
    info: np.ndarray
    coherence: np.ndarray
    component: int
    n_components: int
    order: np.ndarray
    means: np.ndarray
    variances: np.ndarray
    weights: np.ndarray
    labels: np.ndarray | None
    positions: np.ndarray
    latency_ms: float = 0.0

    @cached_property
    def responsibilities(self) -> np.ndarray:
        """(N, K) P(k | xi), the paper's GMM equation over the effective components (one-hot
        for the K-means ablation); computed on first read (it is for logging, not ranking)."""
        if self.labels is not None:
            return np.eye(len(self.weights))[self.labels]
        if len(self.weights) == 0:
            return np.zeros((len(self.positions), 0))
        return _responsibilities(self.positions, self.weights, self.means, self.variances)

    @property
    def best(self) -> int:
        """Index of the best viewpoint, -1 when there is none."""
        return int(self.order[0]) if self.order.size else -1
