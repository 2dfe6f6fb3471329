"""AgentLog.map_snapshot: the map stats and the voxel grid come from one dense crop and
agree with the map's own known / occupied centres over the mission bounds."""

from types import SimpleNamespace

import numpy as np

from fp_flight.agent_log import AgentLog
from fp_flight.mission import Mission
from fp_flight.perception import FREE, OCCUPIED, VoxelMap


class Recorder:
    def __init__(self):
        self.messages, self.grids = {}, []

    def message(self, topic, t, body):
        self.messages[topic] = body

    def voxel_grid(self, topic, t, grid, origin, voxel):
        self.grids.append((topic, grid, np.asarray(origin), voxel))


def test_map_snapshot_counts_and_grid_match_the_map():
    mission = Mission()
    lo, hi = (np.asarray(b, float) for b in mission.world.bounds())
    m = VoxelMap(mission.map.voxel)
    rng = np.random.default_rng(4)
    o = (lo + hi) / 2
    o[2] = 1.2
    d = rng.normal(size=(4000, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    m.integrate(o, o + d * rng.uniform(1, 12, (4000, 1)), 8.0)  # part of it out of bounds
    rec = Recorder()
    log = AgentLog(rec, 0, mission, SimpleNamespace(now_ns=lambda: 0), np.eye(4))
    log.map_snapshot(5, m, n_frontiers=7)
    stats = rec.messages["/uav0/map_stats"]
    known, occ = len(m.known_centers(lo, hi)), len(m.occupied_centers(lo, hi))
    assert known > 1000 and occ > 0
    assert (stats["known"], stats["occupied"], stats["free"]) == (known, occ, known - occ)
    assert stats["frontiers"] == 7
    (topic, grid, origin, voxel), = rec.grids
    corner, states = m.dense(lo, hi)
    expect = np.select([states == FREE, states == OCCUPIED], [1, 2], 0).astype(np.uint8)
    assert topic == "/uav0/map_grid" and grid.dtype == np.uint8
    np.testing.assert_array_equal(grid, expect.transpose(2, 1, 0))
    np.testing.assert_allclose(origin, corner)
