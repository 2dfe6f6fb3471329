"""Fixtures of the comms tests: a team of links on 127.0.0.1."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest
from comms_helpers import BOUNDS, KEY

from fp_flight.clock import ManualClock
from fp_flight.comms import CommsConfig, TeamComms
from fp_flight.perception.voxel_map import VoxelMap


@pytest.fixture
def make_team() -> Iterator[Callable[..., tuple[ManualClock, list[TeamComms]]]]:
    """make_team(n, budget=..., config=..., peers=fn(i, addrs)) -> (clock, links with maps);
    links unicast to each other directly (no relay); closed at teardown."""
    made: list[TeamComms] = []

    def make(n: int = 3, budget: float = 1e6, config: CommsConfig | None = None,
             maps: bool = True) -> tuple[ManualClock, list[TeamComms]]:
        clock = ManualClock()
        team = [TeamComms(i, KEY, ("127.0.0.1", 0), [], clock, budget,
                          VoxelMap(0.2, BOUNDS, source_id=i) if maps else None, config)
                for i in range(n)]
        made.extend(team)
        for c in team:
            for o in team:
                if o is not c:
                    c.add_peer(o.address)
        return clock, team

    yield make
    for c in made:
        c.close()
