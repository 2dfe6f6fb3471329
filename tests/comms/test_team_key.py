"""Issue 16 item 3: the team key has no default. Links refuse a missing or short key;
``fp-flight fly`` reads it from a file only its user can read or from the environment
(one-line errors otherwise); a mission file cannot hold it; every emulator run draws its
own, which reaches neither the log nor the summary."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from comms_helpers import KEY

from fp_flight.clock import ManualClock
from fp_flight.comms import (
    ENV_TEAM_KEY,
    MIN_KEY_BYTES,
    TeamComms,
    comms_for_mission,
    team_key_from,
)
from fp_flight.errors import BadInput
from fp_flight.mission import Mission, MissionError, load_mission

ROOT = Path(__file__).resolve().parents[2]
CI_MISSION = ROOT / "missions" / "ci_small.toml"


@pytest.mark.parametrize("key", [None, b"", b"x" * (MIN_KEY_BYTES - 1)])
def test_links_refuse_a_missing_or_short_key(key):
    with pytest.raises(ValueError, match="team key"):
        TeamComms(0, key, ("127.0.0.1", 0), [], ManualClock(), 1e6)
    with pytest.raises(ValueError, match="team key"):
        comms_for_mission(Mission(), 0, key, ("127.0.0.1", 0), [], ManualClock(), None)
    with pytest.raises(TypeError):
        TeamComms(0, "a string is not a key", ("127.0.0.1", 0), [], ManualClock(), 1e6)


def _key_file(tmp_path: Path, data: bytes, mode: int = 0o600) -> str:
    path = tmp_path / "team.key"
    path.write_bytes(data)
    path.chmod(mode)
    return str(path)


def _one_line(err: pytest.ExceptionInfo) -> str:
    msg = str(err.value)
    assert "\n" not in msg and msg
    return msg


def test_loader_reads_a_file_only_its_user_can_read(tmp_path):
    key = b"0123456789abcdef0123456789abcdef"
    assert team_key_from(_key_file(tmp_path, key + b"\n"), {}) == key  # one newline dropped
    assert team_key_from(_key_file(tmp_path, key, 0o400), {}) == key
    env = {ENV_TEAM_KEY: "another key from the environment"}
    assert team_key_from(_key_file(tmp_path, key), env) == key  # the file named wins


@pytest.mark.skipif(os.name != "posix", reason="file modes are POSIX")
@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660, 0o620])
def test_loader_refuses_a_key_file_others_may_read_or_change(tmp_path, mode):
    path = _key_file(tmp_path, b"k" * 32, mode)
    with pytest.raises(BadInput) as err:
        team_key_from(path, {})
    msg = _one_line(err)
    assert path in msg and f"{mode:03o}" in msg and f"chmod 600 {path}" in msg


def test_loader_reads_the_environment_and_refuses_short_or_absent_keys(tmp_path):
    assert team_key_from(None, {ENV_TEAM_KEY: "correct horse battery staple"}) == \
        b"correct horse battery staple"
    with pytest.raises(BadInput) as err:
        team_key_from(None, {ENV_TEAM_KEY: "short"})
    assert ENV_TEAM_KEY in _one_line(err) and "5 bytes" in str(err.value)
    with pytest.raises(BadInput) as err:
        team_key_from(_key_file(tmp_path, b"short\n"), {})
    assert "--team-key-file" in _one_line(err) and f"at least {MIN_KEY_BYTES}" in str(err.value)
    with pytest.raises(BadInput) as err:
        team_key_from(None, {"HOME": "/root"})
    msg = _one_line(err)
    assert "--team-key-file" in msg and ENV_TEAM_KEY in msg


def test_loader_errors_name_the_file_in_one_line(tmp_path):
    for path, words in ((tmp_path / "missing.key", "No such file"), (tmp_path, "regular file")):
        with pytest.raises(BadInput) as err:
            team_key_from(str(path), {})
        assert str(path) in _one_line(err) and words in str(err.value)
    with pytest.raises(BadInput) as err:
        team_key_from(_key_file(tmp_path, b"k" * 5000), {})
    assert "5000 bytes" in _one_line(err)


def test_a_mission_cannot_hold_the_key(tmp_path):
    assert "team_key" not in Mission().radio.model_dump()
    path = tmp_path / "keyed.toml"
    path.write_text('[radio]\nteam_key = "fp-flight-demo-key"\n')
    for args in ((path,), (CI_MISSION, ["radio.team_key=secret"])):
        with pytest.raises(MissionError) as err:
            load_mission(*args)
        assert "team_key" in _one_line(err) and "--team-key-file" in str(err.value)


def test_lockstep_team_runs_draw_their_own_key_and_never_log_it(tmp_path):
    from emulator.harness.lockstep import Lockstep

    keys, files = [], []
    for name in ("k1", "k2"):
        run = Lockstep(load_mission(CI_MISSION, [f"name={name}", "team.count=2",
                                                 "world.size=[12, 12]",
                                                 "success.time_limit=2"]), tmp_path)
        links = [d.agent.comms for d in run.drones]
        team_keys = {c.endpoint._key for c in links}
        assert len(team_keys) == 1  # one key for the team
        keys.append(team_keys.pop())
        run.run()
        assert all(c.stats() for c in links)  # the team did talk
        files += [tmp_path / f"{name}.mcap", tmp_path / f"{name}.summary.json"]
    assert keys[0] != keys[1] and all(len(k) == 32 for k in keys)
    assert KEY not in keys
    for f in files:
        data = f.read_bytes()
        for k in keys:
            assert k not in data and k.hex().encode() not in data, f
        assert b"fp-flight-demo-key" not in data and b"team_key" not in data, f
