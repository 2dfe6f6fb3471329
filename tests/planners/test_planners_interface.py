"""Every planner (greedy, FroShe-like, FAME-like, each +-FP) behind one interface."""

import numpy as np
import pytest

from fp_flight.mission import LimitsConfig, PlannerConfig
from fp_flight.planners import (
    FamePlanner,
    FroShePlanner,
    GreedyPlanner,
    PlanningContext,
    make_planner,
)

KINDS = [(k, fp) for k in ("greedy", "froshe", "fame") for fp in (False, True)]


def planner(kind: str, fp: bool):
    return make_planner(PlannerConfig(kind=kind, fp=fp), LimitsConfig(), seed=3)


@pytest.mark.parametrize(("kind", "fp"), KINDS)
def test_make_planner_kind_and_fp(kind, fp):
    p = planner(kind, fp)
    assert isinstance(p, {"greedy": GreedyPlanner, "froshe": FroShePlanner,
                          "fame": FamePlanner}[kind])
    assert p.fp is fp


@pytest.mark.parametrize(("kind", "fp"), KINDS)
def test_no_viewpoints_gives_none(kind, fp, ctx):
    assert planner(kind, fp).choose(ctx(np.zeros((0, 3)))) is None


@pytest.mark.parametrize(("kind", "fp"), KINDS)
def test_single_viewpoint(kind, fp, ctx):
    c = planner(kind, fp).choose(ctx([[3.0, 1.0, 1.2]]))
    assert c is not None and c.index == 0
    np.testing.assert_allclose(c.target, [3.0, 1.0, 1.2])
    assert c.scores.shape == (1,) and np.isfinite(c.scores[0])
    assert planner(kind, fp).choose(ctx([[3.0, 1.0, 1.2]], distances=[np.inf])) is None
    assert planner(kind, fp).choose(ctx([[3.0, 1.0, 1.2]], excluded=[True])) is None
    assert planner(kind, fp).choose(ctx([[3.0, 1.0, 1.2]], gains=[0.0])) is None


@pytest.mark.parametrize(("kind", "fp"), KINDS)
def test_unreachable_and_excluded_never_chosen(kind, fp, ctx):
    """The obvious best viewpoints are unreachable or excluded; the choice is a candidate."""
    rng = np.random.default_rng(7)
    p = planner(kind, fp)
    for _ in range(8):
        n = int(rng.integers(2, 25))
        pos = np.c_[rng.uniform(-15, 15, (n, 2)), np.full(n, 1.2)]
        gains = rng.uniform(0, 50, n)
        d = np.linalg.norm(pos[:, :2], axis=1) * rng.uniform(1, 1.5, n)
        best = np.argsort(d)[:2]  # nearest two: one unreachable, one excluded
        gains[best] = 1e3
        d[best[0]] = np.inf
        excl = np.zeros(n, bool)
        excl[best[1]] = True
        d[rng.uniform(size=n) < 0.2] = np.inf
        c = p.choose(ctx(pos, gains, distances=d, excluded=excl,
                         joint=gains / gains.sum() * rng.uniform(0, 1, n),
                         velocity=rng.normal(size=3)))
        cand = np.isfinite(d) & ~excl & (gains > 0)
        if not cand.any():
            assert c is None
            continue
        assert c is not None and cand[c.index]
        assert np.isfinite(c.scores[cand]).all() and np.isneginf(c.scores[~cand]).all()
        np.testing.assert_array_equal(c.target, pos[c.index])


@pytest.mark.parametrize(("kind", "fp"), KINDS)
def test_nan_inputs_are_dropped_not_fatal(kind, fp, ctx):
    pos = np.array([[1.0, 0, 1.2], [np.nan, 0, 1.2], [4.0, 0, 1.2], [6.0, 1, 1.2]])
    gains = np.array([np.nan, 9.0, 2.0, 1.0])
    d = np.array([1.0, 2.0, np.nan, 6.0])
    joint = np.array([0.1, np.nan, 0.2, 0.1])
    c = planner(kind, fp).choose(ctx(pos, gains, distances=d, joint=joint,
                                     velocity=[np.nan, 0, 0], current=[np.nan, 0, 0]))
    assert c is not None and c.index == 3  # 0 has no gain, 1 no position, 2 no distance
    assert not np.isnan(c.scores).any()


@pytest.mark.parametrize(("kind", "fp"), KINDS)
def test_shape_mismatch_is_a_clear_error(kind, fp, ctx):
    good = ctx([[1.0, 0, 1.2], [2.0, 0, 1.2]])
    bad = PlanningContext(drone_id=0, position=good.position, velocity=good.velocity,
                          viewpoints_positions=good.viewpoints_positions,
                          viewpoint_yaws=good.viewpoint_yaws, gains=np.ones(3),
                          distances=good.distances, priorities=good.priorities)
    with pytest.raises(ValueError, match="sizes"):
        planner(kind, fp).choose(bad)


@pytest.mark.parametrize("kind", ["greedy", "froshe", "fame"])
def test_fp_planner_needs_priorities(kind, ctx):
    c = ctx([[1.0, 0, 1.2]])
    no_fp = PlanningContext(drone_id=0, position=c.position, velocity=c.velocity,
                            viewpoints_positions=c.viewpoints_positions,
                            viewpoint_yaws=c.viewpoint_yaws, gains=c.gains,
                            distances=c.distances, priorities=None)
    with pytest.raises(ValueError, match="priorities"):
        planner(kind, True).choose(no_fp)
    assert planner(kind, False).choose(no_fp).index == 0


@pytest.mark.parametrize("clustering", ["dpgmm", "kmeans"])
@pytest.mark.parametrize("kind", ["greedy", "froshe", "fame"])
def test_takes_real_priorities_of_either_clustering(kind, clustering, ctx, make_row):
    """Priorities straight from FrontierPrioritizer (DP-GMM or the K-means ablation)."""
    from fp_flight.fp import FrontierPrioritizer

    pos = np.vstack([make_row(4, -2, n=6), make_row(-12, 5, n=6), make_row(3, 14, n=6)])
    gains = np.r_[np.full(6, 20.0), np.full(6, 80.0), np.full(6, 10.0)]
    own = np.array([0.0, 0, 1.2])
    pr = FrontierPrioritizer(clustering=clustering, max_components=3, seed=0).prioritize(
        pos, gains, own)
    c = ctx(pos, gains)
    c = PlanningContext(drone_id=0, position=own, velocity=c.velocity,
                        viewpoints_positions=pos, viewpoint_yaws=c.viewpoint_yaws, gains=gains,
                        distances=c.distances, priorities=pr)
    choice = planner(kind, True).choose(c)
    assert choice is not None and 0 <= choice.index < 18
    assert np.isfinite(choice.scores).all()


def test_near_any_builds_the_exclusion_mask():
    from fp_flight.planners import near_any

    pos = np.array([[0.0, 0, 1], [3.0, 0, 1], [10.0, 0, 1]])
    np.testing.assert_array_equal(near_any(pos, [[2.5, 0, 1], [np.nan, 0, 0]], 1.0),
                                  [False, True, False])
    assert not near_any(pos, np.zeros((0, 3)), 1.0).any()
    assert near_any(np.zeros((0, 3)), pos, 1.0).shape == (0,)
