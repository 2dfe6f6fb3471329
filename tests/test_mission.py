"""Mission files: defaults, validation, overrides, one-line errors."""

from pathlib import Path

import pytest

from fp_flight.mission import Mission, MissionError, load_mission, mission_from_dict

MISSIONS = Path(__file__).resolve().parents[1] / "missions"


def test_defaults_match_the_paper_flights():
    m = Mission()
    assert m.limits.v_max == 1.0 and m.limits.a_max == 1.0
    assert m.success.coverage == 0.95
    assert (m.planner.lambda_fp, m.planner.lambda_m, m.planner.lambda_d) == (0.6, 0.6, 0.4)
    lo, hi = m.world.bounds()
    assert hi[0] - lo[0] == 50 and hi[2] - lo[2] == 2


def test_unknown_field_is_an_error_naming_it(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[team]\ncount = 2\ncolour = 'red'\n")
    with pytest.raises(MissionError) as e:
        load_mission(f)
    msg = str(e.value)
    assert "bad.toml" in msg and "team.colour" in msg and "unknown field" in msg
    assert "\n" not in msg


def test_broken_toml_and_missing_file(tmp_path):
    f = tmp_path / "broken.toml"
    f.write_text("[team\ncount = ")
    with pytest.raises(MissionError, match="not valid TOML"):
        load_mission(f)
    with pytest.raises(MissionError, match="no such mission file"):
        load_mission(tmp_path / "nope.toml")


def test_overrides_and_their_errors():
    m = mission_from_dict({}, overrides=["team.count=3", "radio.range=20", "planner.kind=froshe"])
    assert m.team.count == 3 and m.radio.range == 20 and m.planner.kind == "froshe"
    assert len(m.team.start_poses()) == 3
    with pytest.raises(MissionError, match="team.count"):
        mission_from_dict({}, overrides=["team.count=0"])
    with pytest.raises(MissionError, match="key=value"):
        mission_from_dict({}, overrides=["team.count"])


def test_starts_must_match_count():
    with pytest.raises(MissionError, match="team"):
        mission_from_dict({"team": {"count": 2, "starts": [{"x": 1, "y": 1}]}})


@pytest.mark.parametrize("path", sorted(MISSIONS.glob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_mission_loads(path):
    assert load_mission(path).name
