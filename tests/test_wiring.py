"""One wiring for every entry point: the log's metadata and /mission, the link's config."""

from __future__ import annotations

from pathlib import Path

from fp_flight.logging import LogReader, topics
from fp_flight.mission import mission_from_dict
from fp_flight.review.load import load_flight
from fp_flight.wiring import link_config, open_log

MISSION = {"name": "wired", "team": {"count": 2, "takeoff_altitude": 1.2},
           "limits": {"v_max": 0.7, "a_max": 0.4, "vz_max": 0.3, "min_separation": 2.0}}


def test_open_log_writes_metadata_and_mission_that_review_reads(tmp_path: Path) -> None:
    mission = mission_from_dict(MISSION)
    log = open_log(tmp_path / "w.mcap", mission, "fly", "name = 'wired'\n", drone=1)
    log.close()
    reader = LogReader(tmp_path / "w.mcap")
    msgs = [m.json() for m in reader.messages({topics.MISSION})]
    meta = reader.metadata["fp-flight"]  # known once the reader has passed it
    assert (meta["mode"], meta["drone"], meta["mission_name"]) == ("fly", "1", "wired")
    assert len(msgs) == 1 and msgs[0]["v_max"] == 0.7
    lim = load_flight(tmp_path / "w.mcap").limits
    assert lim.source == "/mission"
    assert (lim.v_max, lim.a_max, lim.min_separation) == (0.7, 0.4, 2.0)


def test_link_config_is_the_missions_drone() -> None:
    mission = mission_from_dict(MISSION)
    start = mission.team.start_poses()[1]
    cfg = link_config(mission, 1)
    assert cfg.start_enu == (start.x, start.y, start.z)
    assert cfg.start_yaw_deg == start.yaw
    assert cfg.takeoff_altitude == 1.2
    assert cfg.speed_limits == (0.7, 0.4, 0.3)
