"""Greedy single-target selection, with and without Frontier Prioritization.

Scores every candidate viewpoint and returns the best one:

- standard: ``lambda_m * I / I_max - lambda_d * d / d_max`` (information gain against
  routed distance, the FroShe-style trade-off applied to single viewpoints);
- with FP: ``lambda_fp * P / P_max - lambda_d * d / d_max`` where ``P = P(k_c, I | xi)``.

The paper's weights (lambda_fp, lambda_m, lambda_d) = (0.6, 0.6, 0.4). The priority is
normalised by its maximum because it sums to one over all viewpoints: with hundreds of
viewpoints the raw values are ~1/N and the distance term would decide alone.

``d`` is the routed distance (metres) from the drone; unreachable viewpoints
(``d = inf``) are never chosen. A hysteresis keeps the current target unless another
scores better by ``switch_margin``, so the drone does not dither between equals.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fp_flight.planners.context import Choice, PlanningContext


@dataclass(frozen=True)
class GreedyWeights:
    """Weights of the score; ``switch_margin`` is the score advantage needed to switch."""

    lambda_fp: float = 0.6
    lambda_m: float = 0.6
    lambda_d: float = 0.4
    switch_margin: float = 0.1


def greedy_scores(
    distances: np.ndarray,
    gains: np.ndarray | None = None,
    priorities: np.ndarray | None = None,
    weights: GreedyWeights = GreedyWeights(),
) -> np.ndarray:
    """Score of every viewpoint (higher is better; ``-inf`` when unreachable).

    Give ``priorities`` (P(k_c, I | xi)) for the FP form, else ``gains`` for the standard one.
    """
    d = np.asarray(distances, dtype=float)
    reachable = np.isfinite(d)
    scores = np.full(d.shape, -np.inf)
    if not reachable.any():
        return scores
    d_max = max(float(d[reachable].max()), 1e-9)
    if priorities is not None:
        value, weight = np.asarray(priorities, dtype=float), weights.lambda_fp
    elif gains is not None:
        value, weight = np.asarray(gains, dtype=float), weights.lambda_m
    else:
        raise ValueError("greedy_scores needs gains or priorities")
    v_max = float(value[reachable].max())
    norm = value / v_max if v_max > 0 else np.zeros_like(value)
    scores[reachable] = weight * norm[reachable] - weights.lambda_d * d[reachable] / d_max
    return scores


def choose_target(
    scores: np.ndarray,
    positions: np.ndarray,
    current: np.ndarray | None = None,
    weights: GreedyWeights = GreedyWeights(),
    same_radius: float = 0.5,
) -> int | None:
    """Index of the viewpoint to fly to, or ``None`` when none is reachable.

    ``current`` is the present target position (world frame, m); a candidate within
    ``same_radius`` of it counts as the same target and gets the hysteresis bonus.
    """
    if scores.size == 0 or not np.isfinite(scores).any():
        return None
    best = int(np.argmax(scores))
    if current is None:
        return best
    near = np.linalg.norm(positions - np.asarray(current)[None, :], axis=1) < same_radius
    near &= np.isfinite(scores)
    if near.any():
        keep = int(np.flatnonzero(near)[np.argmax(scores[near])])
        if scores[best] < scores[keep] + weights.switch_margin:
            return keep
    return best


class GreedyPlanner:
    """``greedy_scores`` + ``choose_target`` behind the planner interface (``choose``)."""

    def __init__(self, fp: bool, weights: GreedyWeights = GreedyWeights(),
                 same_radius: float = 0.5) -> None:
        self.fp = fp
        self.weights = weights
        self.same_radius = same_radius

    def choose(self, ctx: PlanningContext) -> Choice | None:
        """Best single viewpoint by the greedy score, or None when there is no candidate."""
        ctx = ctx.checked()
        if ctx.n == 0:
            return None
        joint = ctx.joint() if self.fp else None
        if self.fp and joint is None:
            raise ValueError("greedy planner with FP needs ctx.priorities")
        d = np.where(ctx.candidates(), ctx.distances, np.inf)
        scores = greedy_scores(d, gains=ctx.gains, priorities=joint, weights=self.weights)
        best = choose_target(scores, ctx.viewpoints_positions, ctx.current_target,
                             self.weights, self.same_radius)
        if best is None:
            return None
        return Choice(index=best, target=ctx.viewpoints_positions[best].copy(),
                      yaw=float(ctx.viewpoint_yaws[best]), scores=scores,
                      reason=f"greedy{'+fp' if self.fp else ''} score {scores[best]:.3f}",
                      order=(best,))
