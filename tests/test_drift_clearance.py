"""A drone flies where its map says it is, even when its odometry has drifted.

The emulated autopilot flies setpoints in its own frame (ground truth); the agent plans in
its LiDAR odometry's frame. Here the odometry is made to drift 0.5 m (a translation added to
every registered scan's pose and points, ramped in over the first 10 s). Flown as is, the map
frame setpoints put the drone 0.5 m away from where its map says it is, which comes straight
off the 0.5 m safety margin next to trunks (benchmarks/clearance.py: pose errors of 0.3-0.6 m
after 100 s in the 30 m forest). Converted into the autopilot's frame
(:class:`fp_flight.control.autopilot_frame.AutopilotFrame`), the drone tracks its map-frame
trajectory within the tracking lag (median horizontal error 0.08 m, against 0.21 m flown
unconverted, where the setpoints also sit up to 0.6 m off the drone after every replan).
"""

from dataclasses import replace
from pathlib import Path

import numpy as np

from emulator.clock import NS_PER_S
from emulator.harness.lockstep import Lockstep
from fp_flight.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
DRIFT = np.array([0.35, -0.35, 0.0])  # 0.49 m, map minus truth


def _drifting(register, clock):
    def wrapped(scan):
        res = register(scan)
        if not res.ok:
            return res
        b = DRIFT * min(clock.now_ns() / (10 * NS_PER_S), 1.0)
        pose = res.pose_world.copy()
        pose[:3, 3] += b
        return replace(res, pose_world=pose, points_world=res.points_world + b)
    return wrapped


def test_drifted_odometry_does_not_move_the_drone_off_its_map_frame_path(tmp_path):
    mission = load_mission(ROOT / "missions" / "ci_small.toml",
                           ["success.time_limit=45", "logging.scan_every=0"])
    ls = Lockstep(mission, tmp_path)
    agent = ls.drones[0].agent
    agent.odometry.register = _drifting(agent.odometry.register, ls.clock)
    errors = []
    try:
        while ls.step() is None:
            now = ls.clock.now_ns()
            traj = agent._trajectory
            if now > 20 * NS_PER_S and traj is not None and not traj.done(now):
                errors.append(np.linalg.norm(agent.position[:2]
                                             - traj.sample(now).position[:2]))
    finally:
        ls.close()
    assert len(errors) > 100  # it flew trajectories while drifted
    assert not ls.drones[0].vehicle.truth.crashed
    assert float(np.median(errors)) < 0.13  # 0.21 unconverted, 0.08 converted
