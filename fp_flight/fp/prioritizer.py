"""Frontier Prioritization (the paper's Sec. II-B): DP-GMM soft clustering + joint priorities.

``FrontierPrioritizer.prioritize(positions, gains, robot_position)`` fits a scikit-learn
``BayesianGaussianMixture`` (Dirichlet-process prior, diagonal covariances) to the viewpoint
positions, picks k_c = argmax_k alpha_k N(robot | mu_k, S_k), and returns
P(I|xi), P(k_c|xi) and P(k_c, I|xi) (see :class:`Priorities`).

Settings:

* Paper setting (:meth:`FrontierPrioritizer.paper`): truncation bound N // 2, cold start
  every call, scikit-learn's defaults (k-means init, 100 EM iterations, tol 1e-3).
* Fast setting (the default): the same model and equations with (1) a truncation bound that
  adapts to the effective component count (starts at ``initial_bound``, doubles and refits
  while fewer than ``spare`` prior-only components remain, never above N // 2), (2) warm
  starts from the previous fit while the bound is unchanged and the previous fit explains
  the new viewpoints (else a cold fit: a warm one would not find a new blob), (3) one
  variational EM step per call from a warm start (``warm_max_iter`` = 1; the fit keeps
  converging across calls while the map changes slowly; measured on 60 evolving sets it
  agrees with the paper setting as closely as up to 30 steps do), (4) the (N, K)
  responsibilities for logging computed only when read.

Effective components: mixture weight >= ``min_weight`` and expected count N * alpha_k >=
``min_count`` (a component that only carries the Dirichlet prior has weight ~1/N). Only the
effective components enter k_c, the coherence and the reported means/weights: a prior-only
component (mean at the data mean, covariance at the prior) would otherwise win k_c whenever
the robot is far from every viewpoint and make the coherence meaningless.

K-means ablation (``clustering="kmeans"``): scikit-learn ``KMeans`` with K fixed
(``n_clusters``; the paper fixes it to the largest DP-GMM count seen, see
``max_components_seen``), k_c = the cluster whose centre is nearest the robot, and
P(k_c | xi) = 1 inside cluster k_c and 0 outside, normalised to sum to 1 (so 1 / |k_c|
inside), which leaves the ranking inside the cluster to P(I | xi) exactly as the paper's
binary coherence does.

Input positions are sorted lexicographically before fitting and the results mapped back, so
the answer does not depend on the order of the viewpoints, and it is deterministic for a seed
(and, with warm starts, for the same sequence of calls).
"""

from __future__ import annotations

import time
import warnings
from typing import Literal

import numpy as np
from scipy.spatial.distance import cdist
from sklearn.cluster import KMeans
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import BayesianGaussianMixture

from fp_flight.fp.equations import (
    chosen_component,
    coherence,
    info_probability,
    joint_probability,
)
from fp_flight.fp.priorities import Priorities

Clustering = Literal["dpgmm", "kmeans"]
_CHI2_3DOF_999 = 16.266  # scipy.stats.chi2.ppf(0.999, 3)


def check_inputs(
    positions: np.ndarray, gains: np.ndarray, robot_position: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validated float copies of (positions (N, 3), gains (N,), robot_position (3,));
    ValueError naming the argument for a wrong shape, NaN/inf, or a negative gain."""
    pos = np.asarray(positions, dtype=float)
    if pos.size == 0:
        pos = pos.reshape(0, 3)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {pos.shape}")
    g = np.asarray(gains, dtype=float).reshape(-1)
    if g.shape[0] != pos.shape[0]:
        raise ValueError(f"gains must have shape ({pos.shape[0]},), got {np.shape(gains)}")
    r = np.asarray(robot_position, dtype=float).reshape(-1)
    if r.shape != (3,):
        raise ValueError(f"robot_position must have shape (3,), got {np.shape(robot_position)}")
    for name, arr in (("positions", pos), ("gains", g), ("robot_position", r)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or inf")
    if np.any(g < 0):
        raise ValueError("gains must be >= 0")
    return pos, g, r


def _empty(n: int, pos: np.ndarray, latency_ms: float) -> Priorities:
    z = np.zeros((0, 3))
    return Priorities(
        joint=np.zeros(n), info=np.zeros(n), coherence=np.zeros(n), component=-1,
        n_components=0, order=np.zeros(0, dtype=np.intp), means=z, variances=z,
        weights=np.zeros(0), labels=None, positions=pos.copy(),
        latency_ms=latency_ms,
    )


class FrontierPrioritizer:
    """Ranks viewpoints by P(k_c, I | xi) for one drone; keeps the previous fit for warm starts.

    Args:
        clustering: ``"dpgmm"`` (the paper's method) or ``"kmeans"`` (its hard ablation).
        max_components: the truncation bound; None = the paper's N // 2. For ``"kmeans"``
            it is K when ``n_clusters`` is not given.
        seed: random state of every fit.
        warm_start: start EM from the previous fit when the bound is unchanged.
        adaptive_bound: adapt the truncation bound to the effective count (fast setting).
        initial_bound: first adaptive bound (capped by ``max_components`` / N // 2).
        spare: the adaptive bound keeps at least this many prior-only components beyond the
            effective count (the usual check that a truncated DP is not binding); when fewer
            are left it doubles and refits cold; when it exceeds 2 (k_eff + spare) it shrinks
            to k_eff + 2 spare for the next call.
        max_iter: EM iterations of a cold fit; ``warm_max_iter``: at most, of a warm one.
        tol: EM convergence tolerance on the lower bound (scikit-learn's ``tol``; it is on the
            total lower bound, so it tightens with N).
        tol_per_point: per-viewpoint tolerance of warm fits: they stop when the lower bound
            changes by less than max(tol, tol_per_point * N) (cold fits use ``tol``: stopping
            them early leaves blobs split between two components).
        init_params: scikit-learn init of cold fits (``"kmeans"``, as in the paper setting:
            ``"k-means++"`` alone is cheaper but often converges to merged blobs).
        min_weight, min_count: effective-component thresholds (see module docstring).
        novelty_fraction: warm starts are skipped when more than this fraction of the
            viewpoints lies outside every previous component (see ``_novel``).
        n_clusters: K of the K-means ablation (the largest DP-GMM count seen in the
            corresponding DP-GMM runs; see ``max_components_seen``).
    """

    def __init__(
        self,
        clustering: Clustering = "dpgmm",
        max_components: int | None = None,
        seed: int = 0,
        warm_start: bool = True,
        *,
        adaptive_bound: bool = True,
        initial_bound: int = 10,
        spare: int = 3,
        max_iter: int = 100,
        warm_max_iter: int = 1,
        tol: float = 1e-3,
        tol_per_point: float = 1e-4,
        init_params: str = "kmeans",
        min_weight: float = 0.01,
        min_count: float = 3.0,
        novelty_fraction: float = 0.02,
        n_clusters: int | None = None,
    ) -> None:
        if clustering not in ("dpgmm", "kmeans"):
            raise ValueError(f"clustering must be 'dpgmm' or 'kmeans', got {clustering!r}")
        if max_components is not None and max_components < 1:
            raise ValueError(f"max_components must be >= 1, got {max_components}")
        if clustering == "kmeans" and (n_clusters or max_components) is None:
            raise ValueError(
                "kmeans needs n_clusters (or max_components, e.g. planner.max_components): K is "
                "fixed, in the paper to the largest DP-GMM count seen in the matching DP-GMM "
                "runs (FrontierPrioritizer.max_components_seen)")
        self.clustering = clustering
        self.max_components = max_components
        self.seed = seed
        self.warm_start = warm_start
        self.adaptive_bound = adaptive_bound
        self.initial_bound = initial_bound
        self.spare = spare
        self.max_iter = max_iter
        self.warm_max_iter = warm_max_iter
        self.tol = tol
        self.tol_per_point = tol_per_point
        self.init_params = init_params
        self.min_weight = min_weight
        self.min_count = min_count
        self.novelty_fraction = novelty_fraction
        self.n_clusters = n_clusters if n_clusters is not None else max_components
        self.max_components_seen = 0
        self._model: BayesianGaussianMixture | None = None
        self._bound: int = initial_bound
        self._previous: tuple[np.ndarray, np.ndarray] | None = None
        self.last_fit_iterations = 0
        self.cold_fits = 0

    @classmethod
    def paper(cls, seed: int = 0, max_components: int | None = None) -> FrontierPrioritizer:
        """The paper's setting: bound N // 2, cold k-means-initialised fit on every call."""
        return cls(
            "dpgmm", max_components, seed, warm_start=False, adaptive_bound=False,
            init_params="kmeans", max_iter=100,
        )

    def reset(self) -> None:
        """Forget the previous fit (the next call starts cold)."""
        self._model = None
        self._previous = None
        self._bound = self.initial_bound

    def prioritize(
        self, positions: np.ndarray, gains: np.ndarray, robot_position: np.ndarray
    ) -> Priorities:
        """Priorities of N viewpoints at ``positions`` (N, 3) with ``gains`` (N,) >= 0 (bits)
        for a robot at ``robot_position`` (3,); all world frame (ENU), metres."""
        t0 = time.perf_counter()
        pos, g, robot = check_inputs(positions, gains, robot_position)
        n = pos.shape[0]
        if n == 0:
            return _empty(0, pos, (time.perf_counter() - t0) * 1e3)
        perm = np.lexsort(pos.T[::-1])
        x = pos[perm]
        n_unique = 1 + int(np.count_nonzero(np.any(np.diff(x, axis=0) != 0, axis=1)))
        if n_unique == 1:
            weights, means, variances = np.ones(1), x[:1].copy(), np.ones((1, 3))
        elif self.clustering == "kmeans":
            weights, means, variances = self._fit_kmeans(x, n_unique)
        else:
            weights, means, variances = self._fit_dpgmm(x, n_unique)
        self.max_components_seen = max(self.max_components_seen, len(weights))

        info = info_probability(g)
        k_c = chosen_component(robot, weights, means, variances)
        inv = np.empty_like(perm)
        inv[perm] = np.arange(n)
        labels = None
        if self.clustering == "kmeans":
            labels = np.argmin(cdist(pos, means, "sqeuclidean"), axis=1)  # nearest centre
            member = labels == k_c
            coh = member / int(member.sum())
        else:
            coh = coherence(x, means[k_c], variances[k_c])[inv]
        joint = joint_probability(info, coh)
        order = np.argsort(-joint, kind="stable")
        return Priorities(
            joint=joint, info=info, coherence=coh, component=k_c, n_components=len(weights),
            order=order, means=means, variances=variances, weights=weights,
            labels=labels, positions=pos.copy(),
            latency_ms=(time.perf_counter() - t0) * 1e3,
        )

    def _fit_kmeans(
        self, x: np.ndarray, n_unique: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        assert self.n_clusters is not None
        k = min(self.n_clusters, n_unique)
        km = KMeans(n_clusters=k, n_init=1, random_state=self.seed).fit(x)
        counts = np.bincount(km.labels_, minlength=k).astype(float)
        keep = counts > 0
        # equal unit variances: argmax_k alpha_k N(.) with alpha uniform is the nearest centre
        means = km.cluster_centers_[keep]
        return np.full(len(means), 1.0 / len(means)), means, np.ones_like(means)

    def _fit_dpgmm(
        self, x: np.ndarray, n_unique: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = len(x)
        cap = self.max_components if self.max_components is not None else max(1, n // 2)
        cap = min(cap, n_unique)
        bound = min(self._bound, cap) if self.adaptive_bound else cap
        while True:
            model = self._model
            warm = (
                self.warm_start and model is not None and model.n_components == bound
                and not self._novel(x)
            )
            if not warm:
                self.cold_fits += 1
                model = BayesianGaussianMixture(
                    n_components=bound,
                    covariance_type="diag",
                    weight_concentration_prior_type="dirichlet_process",
                    max_iter=self.max_iter,
                    tol=self.tol,
                    init_params=self.init_params,
                    random_state=self.seed,
                    warm_start=self.warm_start,
                )
            assert model is not None
            model.max_iter = self.warm_max_iter if warm else self.max_iter
            model.tol = max(self.tol, self.tol_per_point * n) if warm else self.tol
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                model.fit(x)
            self.last_fit_iterations = int(model.n_iter_)
            w = model.weights_
            eff = (w >= self.min_weight) & (w * n >= self.min_count)
            if not eff.any():
                eff = w == w.max()
            k_eff = int(eff.sum())
            if self.adaptive_bound and bound - k_eff < self.spare and bound < cap:
                bound = min(cap, 2 * bound)  # truncation may bind: refit with a larger one
                self._model = None
                continue
            break
        self._model = model if self.warm_start else None
        if self.adaptive_bound:
            if bound > 2 * (k_eff + self.spare):
                bound = k_eff + 2 * self.spare  # far too loose: shrink (next fit is cold)
            self._bound = max(self.initial_bound, bound)
        weights = w[eff] / w[eff].sum()
        self._previous = (model.means_[eff], model.covariances_[eff])
        return weights, model.means_[eff], model.covariances_[eff]

    def _novel(self, x: np.ndarray) -> bool:
        """True when the previous fit does not explain the new viewpoints: more than
        ``novelty_fraction`` of them (and at least ``min_count``) lie outside the 99.9 %
        ellipsoid (squared Mahalanobis distance > 16.27, chi^2 with 3 dof) of every previous
        effective component. A warm start would fold such a new blob into an old component,
        so the fit starts cold instead."""
        if self._previous is None:
            return True
        means, variances = self._previous
        inv = 1.0 / variances
        maha = (x**2) @ inv.T - 2.0 * x @ (means * inv).T + np.sum(means**2 * inv, axis=1)
        outside = int(np.count_nonzero(maha.min(axis=1) > _CHI2_3DOF_999))
        return outside >= max(self.min_count, self.novelty_fraction * len(x))
