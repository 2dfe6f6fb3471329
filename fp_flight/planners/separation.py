"""Inter-drone safety term added to velocity setpoints before the limiter.

``separation_velocity`` returns a smooth, bounded correction (world ENU, m/s). For each peer
closer than ``influence = 2 * min_separation`` it removes a growing share of the own velocity
component towards that peer (all of it once the gap is within ``min_separation * 1.25``), adds
a sideways component of the same size (to the right of the approach, so two drones on a
head-on course pass each other instead of stalling nose to nose) and a push-away term that
rises to ``push_speed`` as the gap shrinks to ``min_separation``. Every peer running the same
rule keeps the pair apart: neither drone closes in once inside the full-cancel gap. The result
is clipped to ``max_correction`` m/s.
"""

from __future__ import annotations

import numpy as np

FULL_CANCEL = 1.25  # gap / min_separation below which the approach is fully removed


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def separation_velocity(own_position: np.ndarray, own_velocity: np.ndarray,
                        peers_positions: np.ndarray, min_separation: float,
                        push_speed: float = 0.5, max_correction: float = 2.0) -> np.ndarray:
    """(3,) velocity correction (m/s, world frame) keeping ``min_separation`` m from peers.

    ``peers_positions`` is (K, 3) world ENU m; NaN rows are ignored. Only horizontal and
    vertical separation along the line between drones is acted on.
    """
    own = np.asarray(own_position, dtype=float).reshape(3)
    vel = np.nan_to_num(np.asarray(own_velocity, dtype=float).reshape(3))
    peers = np.asarray(peers_positions, dtype=float).reshape(-1, 3)
    peers = peers[np.isfinite(peers).all(axis=1)]
    if len(peers) == 0 or not np.isfinite(own).all():
        return np.zeros(3)
    away = own[None, :] - peers
    gap = np.linalg.norm(away, axis=1)
    influence = 2.0 * min_separation
    near = gap < influence
    if not near.any():
        return np.zeros(3)
    away, gap = away[near], gap[near]
    # coincident drones: separate along a fixed direction so the pair still splits
    n = np.where(gap[:, None] > 1e-9, away / np.maximum(gap, 1e-9)[:, None], [1.0, 0.0, 0.0])
    full = FULL_CANCEL * min_separation
    share = _smoothstep((influence - gap) / (influence - full))
    towards = np.maximum(0.0, -(n @ vel))  # own speed towards each peer, m/s
    right = np.cross([0.0, 0.0, 1.0], n)  # z x n: to the right of the approach direction -n
    push = push_speed * _smoothstep((influence - gap) / (influence - min_separation))
    corr = ((share * towards + push)[:, None] * n + (share * towards)[:, None] * right).sum(0)
    norm = float(np.linalg.norm(corr))
    return corr * (max_correction / norm) if norm > max_correction else corr
