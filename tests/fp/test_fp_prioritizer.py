"""FrontierPrioritizer: the paper's equations end to end, degenerate input, properties,
the fast setting against the paper setting, and the K-means ablation."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from threadpoolctl import threadpool_limits

from fp_flight.fp import FrontierPrioritizer, Priorities
from fp_flight.fp.equations import chosen_component, coherence, log_gaussian_diag


def blobs(rng, n, centres, sigma=(1.5, 1.5, 0.3)):
    lab = rng.integers(0, len(centres), n)
    return centres[lab] + rng.normal(0, sigma, (n, 3)), lab


CENTRES = np.array([[5.0, 5, 1.5], [40, 8, 1.0], [25, 40, 2.0], [45, 45, 1.5]])


def assert_distributions(pr: Priorities, n: int):
    for arr in (pr.info, pr.coherence):
        assert arr.shape == (n,)
        assert np.all(arr >= 0)
        assert arr.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(pr.joint, pr.info * pr.coherence)
    assert sorted(pr.order.tolist()) == list(range(n))
    assert np.all(np.diff(pr.joint[pr.order]) <= 0)


def test_result_follows_the_paper_equations():
    rng = np.random.default_rng(1)
    x, _ = blobs(rng, 300, CENTRES)
    g = rng.uniform(0, 50, 300)
    robot = np.array([38.0, 9.0, 1.2])
    pr = FrontierPrioritizer(seed=0).prioritize(x, g, robot)
    assert_distributions(pr, 300)
    assert pr.n_components == 4 == len(pr.weights) == len(pr.means)
    np.testing.assert_allclose(pr.info, g / g.sum())
    assert pr.component == chosen_component(robot, pr.weights, pr.means, pr.variances)
    np.testing.assert_allclose(
        pr.coherence, coherence(x, pr.means[pr.component], pr.variances[pr.component]))
    # k_c is the blob the robot is in
    assert np.linalg.norm(pr.means[pr.component] - CENTRES[1]) < 1.0
    # responsibilities: the paper's P(k | xi), rows sum to 1
    r = pr.responsibilities
    assert r.shape == (300, 4)
    np.testing.assert_allclose(r.sum(axis=1), 1.0)
    lp = log_gaussian_diag(x, pr.means, pr.variances) + np.log(pr.weights)
    np.testing.assert_allclose(r, np.exp(lp - lp.max(1, keepdims=True)) /
                               np.exp(lp - lp.max(1, keepdims=True)).sum(1, keepdims=True))
    assert pr.latency_ms > 0 and pr.best == pr.order[0]


def test_empty_and_single():
    fp = FrontierPrioritizer()
    pr = fp.prioritize(np.zeros((0, 3)), np.zeros(0), np.zeros(3))
    assert pr.joint.shape == (0,) and pr.order.shape == (0,)
    assert pr.component == -1 and pr.n_components == 0 and pr.best == -1
    assert pr.responsibilities.shape == (0, 0)
    pr = fp.prioritize([[1.0, 2.0, 3.0]], [5.0], [0.0, 0.0, 0.0])
    assert pr.joint.tolist() == [1.0] and pr.order.tolist() == [0]
    assert pr.n_components == 1 and pr.component == 0
    pr = fp.prioritize([[1.0, 2.0, 3.0]], [0.0], [0.0, 0.0, 0.0])
    assert pr.info.tolist() == [1.0]


def test_all_gains_zero_gives_uniform_info():
    rng = np.random.default_rng(2)
    x, _ = blobs(rng, 100, CENTRES)
    pr = FrontierPrioritizer().prioritize(x, np.zeros(100), CENTRES[0])
    assert_distributions(pr, 100)
    np.testing.assert_allclose(pr.info, 0.01)
    np.testing.assert_allclose(pr.joint, pr.coherence / 100)


@pytest.mark.parametrize("clustering", ["dpgmm", "kmeans"])
def test_duplicate_positions(clustering):
    fp = FrontierPrioritizer(clustering, n_clusters=3)
    same = np.tile([[3.0, 4.0, 1.5]], (20, 1))
    pr = fp.prioritize(same, np.arange(20.0), np.zeros(3))
    assert_distributions(pr, 20)
    np.testing.assert_allclose(pr.coherence, 1 / 20)
    assert pr.best == 19 and pr.n_components == 1
    # two distinct points, many copies each
    two = np.vstack([np.tile([[0.0, 0, 1]], (10, 1)), np.tile([[20.0, 0, 1]], (10, 1))])
    pr = fp.prioritize(two, np.ones(20), [19.0, 0, 1])
    assert_distributions(pr, 20)
    assert pr.coherence[10:].sum() > 0.99


@pytest.mark.parametrize("arg", ["positions", "gains", "robot_position"])
def test_nan_raises_value_error_naming_the_argument(arg):
    x = np.random.default_rng(0).normal(size=(10, 3))
    kw = {"positions": x, "gains": np.ones(10), "robot_position": np.zeros(3)}
    bad = np.array(kw[arg], dtype=float)
    bad.flat[0] = np.nan
    kw[arg] = bad
    with pytest.raises(ValueError, match=arg):
        FrontierPrioritizer().prioritize(**kw)


def test_bad_shapes_and_negative_gains():
    fp = FrontierPrioritizer()
    with pytest.raises(ValueError, match="positions"):
        fp.prioritize(np.zeros((4, 2)), np.ones(4), np.zeros(3))
    with pytest.raises(ValueError, match="gains"):
        fp.prioritize(np.zeros((4, 3)), np.ones(3), np.zeros(3))
    with pytest.raises(ValueError, match="gains"):
        fp.prioritize(np.zeros((4, 3)), -np.ones(4), np.zeros(3))
    with pytest.raises(ValueError, match="robot_position"):
        fp.prioritize(np.zeros((4, 3)), np.ones(4), np.zeros(2))
    with pytest.raises(ValueError, match="clustering"):
        FrontierPrioritizer("gmm")
    with pytest.raises(ValueError, match="n_clusters"):
        FrontierPrioritizer("kmeans")


def test_deterministic_for_a_seed_and_sequence():
    rng = np.random.default_rng(3)
    seq = [(blobs(rng, 150, CENTRES)[0], rng.uniform(0, 9, 150)) for _ in range(3)]
    runs = []
    for _ in range(2):
        fp = FrontierPrioritizer(seed=5)
        runs.append([fp.prioritize(x, g, CENTRES[2]) for x, g in seq])
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a.joint, b.joint)
        assert a.component == b.component and a.n_components == b.n_components


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), n=st.integers(2, 120), clustering=st.sampled_from(
    ["dpgmm", "kmeans"]))
def test_property_distributions_and_order_invariance(seed, n, clustering):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-20, 20, (n, 3)).round(1)  # rounding makes duplicates likely
    g = rng.exponential(5.0, n) * (rng.random(n) > 0.2)
    robot = rng.uniform(-20, 20, 3)
    a = FrontierPrioritizer(clustering, seed=1, n_clusters=4).prioritize(x, g, robot)
    assert_distributions(a, n)
    perm = rng.permutation(n)
    b = FrontierPrioritizer(clustering, seed=1, n_clusters=4).prioritize(x[perm], g[perm], robot)
    np.testing.assert_allclose(b.joint, a.joint[perm], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(b.coherence, a.coherence[perm], rtol=1e-9, atol=1e-15)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), which=st.integers(0, 3))
def test_property_robot_on_a_blob_chooses_that_blob(seed, which):
    rng = np.random.default_rng(seed)
    x, lab = blobs(rng, 200, CENTRES, sigma=(1.0, 1.0, 0.2))
    pr = FrontierPrioritizer(seed=seed).prioritize(x, rng.uniform(1, 2, 200), CENTRES[which])
    d = np.linalg.norm(CENTRES - pr.means[pr.component], axis=1)
    assert np.argmin(d) == which and d[which] < 2.0
    assert pr.coherence[lab == which].sum() > 0.95


def evolving_scenes(rng, trials=5, steps=4):
    """Sequences of viewpoint sets that change a little per step (as the map grows)."""
    for _ in range(trials):
        k = int(rng.integers(3, 7))
        c = rng.uniform(0, 50, (k, 3))
        c[:, 2] = rng.uniform(0.5, 2.5, k)
        x, _ = blobs(rng, int(rng.integers(150, 350)), c)
        g = rng.gamma(2.0, 50.0, len(x))
        robot = c[0] + rng.normal(0, 1, 3)
        seq = []
        for _ in range(steps):
            keep = rng.random(len(x)) > 0.1
            new, _ = blobs(rng, max(1, len(x) // 10), c)
            x = np.vstack([x[keep] + rng.normal(0, 0.05, (keep.sum(), 3)), new])
            g = np.concatenate([g[keep], rng.gamma(2.0, 50.0, len(new))])
            seq.append((x, g))
        yield robot, seq


def test_fast_setting_matches_the_paper_setting():
    """Fast (adaptive bound, warm starts, per-point tol) vs paper (N/2 bound, cold), same
    inputs. Tolerances: effective count within one in every case; the same best viewpoint
    in >= 80 % of cases; the median total-variation distance between the normalised joint
    priorities <= 0.05 (DP-GMM fits reach different local optima when two blobs touch,
    which moves k_c's mass; the paper setting itself does that across seeds)."""
    rng = np.random.default_rng(7)
    dk, same, tv = [], [], []
    with threadpool_limits(1):
        for robot, seq in evolving_scenes(rng):
            fast = FrontierPrioritizer(seed=0)
            for x, g in seq:
                pf = fast.prioritize(x, g, robot)
                pp = FrontierPrioritizer.paper(seed=0).prioritize(x, g, robot)
                dk.append(abs(pf.n_components - pp.n_components))
                same.append(pf.best == pp.best)
                tv.append(0.5 * np.abs(pf.joint / pf.joint.sum() - pp.joint / pp.joint.sum()).sum())
    assert max(dk) <= 1
    assert np.mean(same) >= 0.8
    assert np.median(tv) <= 0.05


def test_warm_start_still_finds_a_new_blob():
    """Blobs appear over time (2, 3, 4): the novelty check makes the fast setting refit cold
    instead of folding a new blob into an old component, so it keeps the paper's count."""
    rng = np.random.default_rng(3)
    with threadpool_limits(1):
        for _ in range(3):
            c = rng.uniform(0, 50, (4, 3))
            c[:, 2] = rng.uniform(0.5, 2.5, 4)
            fast = FrontierPrioritizer(seed=0)
            for k in (2, 2, 3, 3, 4, 4):
                x, _ = blobs(rng, 250, c[:k])
                g = rng.uniform(0, 10, 250)
                pf = fast.prioritize(x, g, c[0])
                pp = FrontierPrioritizer.paper().prioritize(x, g, c[0])
                assert abs(pf.n_components - pp.n_components) <= 1


def test_adaptive_bound_grows_past_its_start():
    """16 separated blobs, starting bound 6: the bound doubles until it is not binding and
    finds all 16. (The paper setting's N/2 = 400 bound converges to 6 merged components on
    this grid layout: a huge truncation is not a safer one for variational DP-GMM.)"""
    rng = np.random.default_rng(11)
    c = np.array([[x, y, 1.5] for x in (5.0, 20, 35, 50) for y in (5.0, 20, 35, 50)])
    x, _ = blobs(rng, 800, c, sigma=(1.0, 1.0, 0.2))
    fast = FrontierPrioritizer(initial_bound=6)
    pf = fast.prioritize(x, np.ones(800), c[0])
    assert abs(pf.n_components - 16) <= 1
    assert fast.max_components_seen == pf.n_components
    nearest = np.linalg.norm(c[:, None] - pf.means[None], axis=2).min(axis=1)
    assert np.all(nearest < 1.0)


def test_max_components_caps_the_bound():
    rng = np.random.default_rng(12)
    x, _ = blobs(rng, 300, CENTRES, sigma=(1.0, 1.0, 0.2))
    pr = FrontierPrioritizer(max_components=2).prioritize(x, np.ones(300), CENTRES[0])
    assert pr.n_components <= 2


def test_kmeans_ablation_hard_coherence():
    rng = np.random.default_rng(4)
    x, lab = blobs(rng, 200, CENTRES, sigma=(1.0, 1.0, 0.2))
    g = rng.uniform(0, 10, 200)
    pr = FrontierPrioritizer("kmeans", n_clusters=4, seed=0).prioritize(x, g, CENTRES[3])
    assert_distributions(pr, 200)
    inside = lab == 3
    # P(k_c | xi) = 1 inside the chosen cluster, 0 outside, normalised: 1 / |cluster|
    np.testing.assert_allclose(pr.coherence[inside], 1.0 / inside.sum())
    assert np.all(pr.coherence[~inside] == 0)
    assert pr.n_components == 4
    assert set(pr.order[: inside.sum()].tolist()) == set(np.flatnonzero(inside).tolist())
    r = pr.responsibilities
    assert r.shape == (200, 4) and np.all(r.sum(axis=1) == 1)
