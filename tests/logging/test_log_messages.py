"""Message builders match their schemas; LogWriter.message takes schemas from the catalogue."""

from __future__ import annotations

from pathlib import Path

import jsonschema
import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fp_flight.logging import LogReader, LogWriter, messages, scene, topics
from fp_flight.logging.schemas import SCHEMAS


def _mav_roundtrip() -> mavlink2.MAVLink_message:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    raw = mavlink2.MAVLink_statustext_message(6, b"EKF2 IMU0 ready", 0, 0).pack(mav)
    raw += mavlink2.MAVLink_heartbeat_message(2, 12, 157, 6, 4, 3).pack(mav)
    parser = mavlink2.MAVLink(None)
    msgs = parser.parse_buffer(raw)
    assert msgs and len(msgs) == 2
    return msgs


def test_builders_validate_against_catalogue_schemas(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    status, heartbeat = _mav_roundtrip()
    cases = {
        topics.uav(0, "setpoint"): messages.setpoint(np.ones(3), [0, 1, 0], 0.3, True,
                                                     acceleration=(0, 0, 0)),
        topics.uav(0, "state"): messages.state((1, 2, 3), np.zeros(3), 0.0, "OFFBOARD",
                                               True, False, True),
        topics.uav(0, "map_stats"): messages.map_stats(10, 8, 2, 3, 0.4),
        topics.uav(0, "fp"): messages.fp_step(20, rng.random((3, 3)), [0.5, 0.3, 0.2], 1,
                                              12.5, 4, 0.33),
        topics.uav(0, "fp/responsibility"): messages.responsibility(
            rng.random((5, 3)), rng.dirichlet(np.ones(3), 5), rng.random((3, 3)), [.2, .3, .5]),
        topics.uav(0, "comms"): messages.comms_link("uav1", 10, 20, 1, 2, 0),
        topics.uav(0, "mavlink/rx"): messages.mavlink(status),
        topics.uav(0, "mavlink/tx"): messages.mavlink(heartbeat),
        topics.uav(0, "viewpoints"): {"deletions": [], "entities": [
            scene.spheres("priority", 5, rng.random((4, 3)), 0.3, scene.ramp(rng.random(4))),
            scene.text("label", 5, (0, 0, 1), "uav0"),
            scene.arrow("heading", 5, (0, 0, 1), (0, 0, 0, 1))]},
    }
    path = tmp_path / "m.mcap"
    with LogWriter(path, validate=True) as log:
        for topic, msg in cases.items():
            assert log.message(topic, 5, msg)
            schema = SCHEMAS[topics.schema_for(topic)]
            jsonschema.validate(msg, schema)
        with pytest.raises(ValueError, match="not in the topic catalogue"):
            log.message("/uav0/unknown_thing", 5, {})
    assert log.stats().invalid == 0
    got = {m.topic: m for m in LogReader(path).messages()}
    assert set(got) == set(cases)
    rx = got[topics.uav(0, "mavlink/rx")].json()
    assert rx["name"] == "STATUSTEXT" and rx["msgid"] == 253
    assert "EKF2" in str(rx["fields"]["text"])
    assert got[topics.uav(0, "mavlink/tx")].json()["fields"]["custom_mode"] == 6


def test_bytes_anywhere_in_a_message_are_logged_as_base64(tmp_path: Path) -> None:
    path = tmp_path / "b.mcap"
    with LogWriter(path) as log:
        log.write("/uav0/mavlink/rx", "fp_flight.Mavlink",
                  {"msgid": 1, "name": "X", "fields": {"blob": b"\x00\x01\xff"}}, 1)
    (m,) = list(LogReader(path).messages())
    assert m.json()["fields"]["blob"] == "AAH/"
