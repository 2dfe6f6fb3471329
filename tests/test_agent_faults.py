"""The agent under faults of its own: a perception/planning thread that dies, and a flight
handed back after a pilot (or a link loss) took it: whole lockstep runs of the real agent
against the emulated PX4 over real MAVLink bytes."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from emulator.harness.lockstep import Lockstep
from fp_flight.logging import LogReader
from fp_flight.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
CI_MISSION = ROOT / "missions" / "ci_small.toml"
S = 1_000_000_000


def _fly_until_exploring(run: Lockstep, pace: bool = False) -> None:
    drone, wall0 = run.drones[0], time.monotonic()
    while not (drone.agent.link.phase == "READY" and run.clock.now_ns() > 8 * S
               and np.linalg.norm(drone.vehicle.truth.velocity_enu[:2]) > 0.5):
        assert run.step() is None
        if pace:
            time.sleep(max(0.0, wall0 + run.clock.now_ns() / S - time.monotonic()))
        assert run.clock.now_ns() < 40 * S, "the drone never explored at speed"


def test_a_dead_planning_thread_is_logged_and_the_drone_lands(tmp_path: Path) -> None:
    mission = load_mission(CI_MISSION, ["name=worker", "success.time_limit=60"])
    run = Lockstep(mission, tmp_path)
    drone = run.drones[0]
    agent, link = drone.agent, drone.agent.link
    agent.background = True  # perception and planning on the worker thread, as in fly
    _fly_until_exploring(run, pace=True)

    def broken(*_a, **_k):
        raise RuntimeError("planner bug")

    agent.planning.run = broken
    agent._next_plan_ns = 0  # plan now
    wall0, t0 = time.monotonic(), run.clock.now_ns()
    while link.phase != "DONE":
        assert run.step() is None
        time.sleep(max(0.0, wall0 + (run.clock.now_ns() - t0) / S - time.monotonic()))
        assert run.clock.now_ns() - t0 < 20 * S, link.phase
    agent.close()
    assert agent.status.worker_error == "RuntimeError: planner bug"
    truth = drone.vehicle.truth
    assert truth.landed and not truth.armed and not truth.crashed
    run.close()
    events = [m.json()["message"] for m in LogReader(run.log_path).messages({"/uav0/events"})]
    assert any("perception/planning stopped, landing" in e and "planner bug" in e
               for e in events), events


def test_after_a_link_loss_the_old_trajectory_is_not_flown_again(tmp_path: Path) -> None:
    # ArduCopter's GUIDED holds through the outage and the link takes up again (PX4 goes to
    # its offboard-loss failsafe, which the link leaves to the pilot)
    mission = load_mission(CI_MISSION, ["name=back", "success.time_limit=60",
                                        "team.flavor=ardupilot"])
    run = Lockstep(mission, tmp_path)
    drone = run.drones[0]
    agent, link = drone.agent, drone.agent.link
    _fly_until_exploring(run)
    old = agent._trajectory
    assert old is not None
    run.linked[0] = False  # the cable falls out: the autopilot holds
    for _ in range(100):
        run.step()
    assert link.phase == "LINK_LOST"
    run.linked[0] = True
    while link.phase != "READY":
        run.step()
        assert run.clock.now_ns() < 60 * S, link.phase
    run.step()
    assert agent._trajectory is not old  # replanned from where the drone is, not resumed
    run.close()
