"""What a log says about its run: the ``fp-flight`` metadata record and ``/mission``."""

from __future__ import annotations

import platform
from datetime import UTC, datetime
from importlib import metadata as importlib_metadata
from typing import Any

from fp_flight.mission import Mission

_PACKAGES = ("fp-flight", "numpy", "scipy", "scikit-learn", "open3d-cpu", "kiss-icp",
             "pymavlink", "mavsdk", "mcap")


def package_versions() -> dict[str, str]:
    """Installed versions of the packages that shape a run (missing ones say so)."""
    out = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def run_metadata(mission: Mission, mission_text: str = "", seed: int | None = None,
                 flavor: str | None = None, **extra: Any) -> dict[str, str]:
    """The ``fp-flight`` metadata record: mission name and file text, seed, autopilot
    flavour, UTC start time (ISO 8601) and any ``extra`` key/values (stringified).
    ``LogWriter`` adds the package versions (``version.<name>``)."""
    meta = {
        "mission_name": mission.name,
        "mission": mission_text,
        "mission_source": mission.source or "",
        "seed": str(mission.seed if seed is None else seed),
        "flavor": flavor or mission.team.flavor,
        "team_size": str(mission.team.count),
        "start_time_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    meta.update({str(k): str(v) for k, v in extra.items()})
    return meta


def mission_message(mission: Mission) -> dict[str, Any]:
    """The ``/mission`` message (schema ``fp_flight.Mission``), logged once at start."""
    lo, hi = mission.world.bounds()
    return {
        "name": mission.name, "team_size": mission.team.count, "flavor": mission.team.flavor,
        "v_max": mission.limits.v_max, "a_max": mission.limits.a_max,
        "vz_max": mission.limits.vz_max, "min_separation": mission.limits.min_separation,
        "bounds_min": list(lo), "bounds_max": list(hi), "planner": mission.planner.kind,
        "fp": mission.planner.fp, "coverage_target": mission.success.coverage,
        "time_limit": mission.success.time_limit,
    }
