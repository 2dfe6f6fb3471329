"""Building a drone's team link from the mission and filling its status from the agent."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from fp_flight.clock import Clock
from fp_flight.comms.config import CommsConfig
from fp_flight.comms.endpoint import Address
from fp_flight.comms.payloads import PeerStatus
from fp_flight.comms.team import TeamComms
from fp_flight.mission import Mission
from fp_flight.perception.voxel_map import VoxelMap


def comms_for_mission(
    mission: Mission,
    drone_id: int,
    team_key: bytes,
    listen: Address,
    peers: Sequence[Address] | Mapping[int, Address],
    clock: Clock,
    map: VoxelMap | None,
    config: CommsConfig | None = None,
) -> TeamComms:
    """A :class:`TeamComms` keyed with ``team_key`` (no default: at least 16 bytes, from
    :func:`~fp_flight.comms.keys.team_key_from` or a harness's random per-run key) with the
    mission's per-drone budget (``radio.bandwidth`` bytes/s)."""
    return TeamComms(drone_id, team_key, listen, peers, clock, mission.radio.bandwidth, map,
                     config)


def agent_status(position: np.ndarray, velocity: np.ndarray, yaw_deg: float, phase: str,
                 target: np.ndarray | None, exploring_done: bool) -> PeerStatus:
    """The status a drone tells its peers (world ENU m, m/s, degrees)."""
    return PeerStatus(position=np.asarray(position, float),
                      velocity=np.asarray(velocity, float), yaw_deg=float(yaw_deg),
                      phase=str(phase),
                      target=None if target is None else np.asarray(target, float),
                      exploring_done=bool(exploring_done))
