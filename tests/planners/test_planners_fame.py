"""FAME-like: costs, roles, collaboration, FP attraction, and the ATSP order."""

import itertools

import numpy as np
import pytest

from fp_flight.planners import FamePlanner, FameWeights, PeerInfo, solve_open_atsp
from fp_flight.planners.atsp import path_cost
from fp_flight.planners.fame import islands


def brute_force(cost: np.ndarray) -> tuple[float, list[int]]:
    return min((path_cost(cost, list(p)), list(p))
               for p in itertools.permutations(range(1, len(cost))))


@pytest.mark.parametrize("seed", range(4))
def test_atsp_optimal_on_small_cases(seed):
    rng = np.random.default_rng(seed)
    cost = rng.uniform(0, 5, (7, 7))
    cost[2, 5] = 0.01  # asymmetric shortcut
    order = solve_open_atsp(cost)
    assert sorted(order) == list(range(1, 7))
    best, best_order = brute_force(cost)
    assert path_cost(cost, order) == pytest.approx(best, abs=1e-2)
    assert order[0] == best_order[0]


def test_atsp_trivial_sizes():
    assert solve_open_atsp(np.zeros((1, 1))) == []
    assert solve_open_atsp(np.zeros((2, 2))) == [1]
    assert sorted(solve_open_atsp(np.full((4, 4), np.nan))) == [1, 2, 3]


@pytest.mark.parametrize("fp", [False, True])
def test_first_stop_of_planner_is_brute_force_optimal(fp, ctx):
    rng = np.random.default_rng(5)
    pos = np.c_[rng.uniform(-8, 8, (9, 2)), np.full(9, 1.2)]
    c = ctx(pos, rng.uniform(1, 5, 9), velocity=[1.0, 0, 0],
            joint=rng.uniform(0, 0.05, 9),
            peers=[PeerInfo(1, np.array([6.0, 6, 1.2]), target=np.array([4.0, 2, 1.2]))])
    p = FamePlanner(fp, FameWeights(top=5))
    choice = p.choose(c)
    assert len(choice.order) == 5 and len(set(choice.order)) == 5
    assert choice.order[0] == choice.index
    cc = c.checked()
    cand = np.flatnonzero(cc.candidates())
    costs = p.costs(cc, cand)
    total = costs.total
    top = np.argsort(total, kind="stable")[:5]
    first = total[top] - total[top].min()
    _, best_order = brute_force(p.tsp_costs(cc, cand[top], first, costs.d_max))
    assert choice.index == cand[top[best_order[0] - 1]]
    assert set(choice.order) == set(cand[top].tolist())


@pytest.mark.parametrize("fp", [False, True])
def test_nearest_row_ahead(fp, ctx, make_row):
    pos = np.vstack([make_row(8, -1.5), make_row(3, -1.5)])
    c = FamePlanner(fp).choose(ctx(pos, velocity=[1.0, 0, 0]))
    assert c.index >= 4 and c.role == "explorer", c.reason


@pytest.mark.parametrize("fp", [False, True])
def test_repulsion_from_a_peers_target(fp, ctx, make_row):
    left, right = make_row(-1.5, 5, dx=1, dy=0), make_row(-1.5, -5, dx=1, dy=0)
    pos = np.vstack([left, right])
    peer = PeerInfo(1, np.array([-30.0, 0, 1.2]), target=left[1])
    free = FamePlanner(fp).choose(ctx(pos))
    c = FamePlanner(fp).choose(ctx(pos, peers=[peer]))
    assert c.index >= 4, c.reason
    flipped = PeerInfo(1, np.array([-30.0, 0, 1.2]), target=right[1])
    assert FamePlanner(fp).choose(ctx(pos, peers=[flipped])).index < 4
    dead = PeerInfo(1, np.array([-30.0, 0, 1.2]), target=right[1], alive=False)
    assert FamePlanner(fp).choose(ctx(pos, peers=[dead])).index == free.index


def test_voronoi_attraction_without_fp(ctx, make_row):
    """Two equal rows 5 m either side; a peer near the left row owns it (its Voronoi cell)."""
    left, right = make_row(-5, -1.5), make_row(5, -1.5)
    pos = np.vstack([left, right])
    peer = PeerInfo(1, np.array([-7.0, 0, 1.2]))
    c = FamePlanner(False, FameWeights(kappa_r=0.0)).choose(ctx(pos, peers=[peer]))
    assert c.index >= 4
    total = FamePlanner(False, FameWeights(kappa_r=0.0)).costs(
        ctx(pos, peers=[peer]).checked(), np.arange(8)).total
    assert total[:4].min() > total[4:].max()


def test_fp_priority_steers_to_own_cluster(ctx, make_row):
    """Right row a bit nearer; P(k_c, I | xi) is ten times higher on the left row."""
    left, right = make_row(-5, -1.5), make_row(4, -1.5)
    pos = np.vstack([left, right])
    joint = np.r_[np.full(4, 0.1), np.full(4, 0.01)]
    assert FamePlanner(False).choose(ctx(pos, joint=joint)).index >= 4
    assert FamePlanner(True).choose(ctx(pos, joint=joint)).index < 4


def test_collector_for_an_island_behind(ctx, make_row):
    ahead = make_row(8, -2, n=5)
    island = np.array([[-3.0, 0.5, 1.2], [-3.5, 0.0, 1.2]])
    c = FamePlanner(False).choose(ctx(np.vstack([ahead, island]), velocity=[1.0, 0, 0]))
    assert c.role == "collector" and c.index >= 5, c.reason
    far = island - [12.0, 0, 0]  # beyond the collect radius: keep exploring ahead
    c = FamePlanner(False).choose(ctx(np.vstack([ahead, far]), velocity=[1.0, 0, 0]))
    assert c.role == "explorer" and c.index < 5, c.reason
    only = FamePlanner(True).choose(ctx(far, velocity=[1.0, 0, 0]))
    assert only.role == "collector"


def test_islands_rule():
    pts = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [10, 0, 0], [11, 0, 0.0]])
    np.testing.assert_array_equal(islands(pts, 1.5, 3), [0, 0, 0, 0, 1, 1])
    assert islands(np.zeros((0, 3)), 1.5, 3).shape == (0,)


def test_current_target_kept_between_near_equals(ctx, make_row):
    a, b = make_row(4, -1.5), make_row(-4.3, -1.5)
    pos = np.vstack([a, b])
    p = FamePlanner(False)
    assert p.choose(ctx(pos)).index < 4
    assert p.choose(ctx(pos, current=b[1])).index >= 4
