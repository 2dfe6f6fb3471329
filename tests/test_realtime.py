"""Real-time missions and the emulator's world/LiDAR service.

- ``ObservedVolume``: rays mark the ground-truth voxels they cross (origin -> end or
  range), bad rays are dropped and counted.
- ``LidarService`` on a fleet: sweeps at the sensor rate over real UDP into the agent's
  ``UdpScanSource``, world-frame points on the returns, collision checks installed.
- ``fp-emulator run --realtime`` (subprocess): the server in-process, the agent as its own
  ``fp-flight fly`` process, the summary and all logs written, the agent landed at the end.
"""

from __future__ import annotations

import base64
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from emulator.autopilot.fleet import Fleet
from emulator.autopilot.vehicle import Vehicle
from emulator.clock import SimClock
from emulator.lidar_service import Home, LidarService, WorldSetup
from emulator.observed_volume import ObservedVolume, team_coverage
from emulator.sensors import LidarConfig
from emulator.world import make_world
from fp_flight.logging import LogReader
from fp_flight.perception.scan_source import UdpScanSource

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def world():
    return make_world("forest", density="sparse", size=(12.0, 12.0), seed=0)


@pytest.fixture(scope="module")
def truth(world):
    return world.ground_truth(0.2)


def _free_spot(world, z: float = 1.0) -> np.ndarray:
    for x in np.arange(1.0, 11.0, 0.25):
        p = np.array([x, 6.0, z])
        if not world.collides(p, 2.5):
            return p
    raise AssertionError("no clear spot")


def test_observed_volume_marks_voxels_along_rays(truth, world) -> None:
    vol = ObservedVolume(truth, max_range=2.0)
    o = _free_spot(world)
    vol.add_rays(o, (o + [1.0, 0.0, 0.0])[None])
    seen = vol.centers()
    # the voxels of the segment along +x, no more
    assert len(seen) == 6  # 1 m at 0.2 m voxels (start voxel + 5)
    assert np.allclose(seen[:, 1:], np.floor(o[1:] / 0.2) * 0.2 + 0.1)
    before = vol.coverage()
    # a ray far beyond range stops at max_range; NaN rays are dropped and counted
    vol.add_rays(np.array([o, o]), np.array([o + [0.0, 50.0, 0.0], [np.nan, 0.0, 0.0]]))
    assert vol.dropped == 1 and vol.rays == 2
    ys = vol.centers()[:, 1]
    assert ys.max() == pytest.approx(np.floor((o[1] + 2.0) / 0.2) * 0.2 + 0.1)
    assert vol.coverage() > before
    other = ObservedVolume(truth, max_range=2.0)
    other.add_rays(o, (o + [0.0, 0.0, 0.4])[None])
    assert team_coverage([vol, other]) > max(vol.coverage(), other.coverage())


def test_lidar_service_streams_sweeps_and_installs_collisions(world) -> None:
    o = _free_spot(world, 1.0)  # home on a 1 m platform: from z = 0 the rays see nothing
    source = UdpScanSource(("127.0.0.1", 0))
    setup = WorldSetup(world, [Home(*o)], LidarConfig(points=2000, no_return=True),
                       scan_base_port=source.port)
    clock = SimClock()
    vehicles = [Vehicle(c, clock) for c in setup.vehicle_configs("px4")]
    fleet = Fleet(vehicles, clock)
    seen: list[tuple[int, np.ndarray, np.ndarray]] = []
    service = LidarService(setup, vehicles, clock,
                           [lambda i, t, org, pts: seen.append((t, org, pts))])
    service.attach(fleet)
    try:
        for _ in range(50):  # 1 s at 50 Hz
            clock.advance(20_000_000)
            fleet.step(0.02)
        deadline = time.monotonic() + 5.0
        scans = []
        while len(scans) < 10 and time.monotonic() < deadline:
            scans += source.poll()
            time.sleep(0.02)
    finally:
        service.close()
        source.close()
    assert service.sweeps == 10 and service.errors == 0  # 10 Hz on the emulator clock
    assert len(scans) == 10 and len(seen) == 10
    assert [s.stamp_ns for s in scans] == [t for t, _, _ in seen]
    assert scans[1].stamp_ns - scans[0].stamp_ns == 100_000_000
    # the world-frame points lie on surfaces within range (or are no-return points)
    _, org, pts = seen[-1]
    r = np.linalg.norm(pts - org, axis=1)
    ret = pts[r <= 10.0]
    dist = world.scene.compute_distance(np.asarray(ret, np.float32)).numpy()
    assert len(ret) > 100 and np.median(dist) < 0.05
    # collision checks are wired to the world: a trunk centre collides, the start does not
    trunk = np.array([*world.trunks[0, :2], 1.0])
    assert world.collides(trunk, setup.drone_radius)
    assert vehicles[0]._collision is not None
    assert vehicles[0]._collision(trunk) and not vehicles[0]._collision(o)


def _small_forest(tmp_path: Path, name: str, sections: str) -> Path:
    """``tmp_path/<name>.toml``: a 12 m sparse forest mission with these TOML sections."""
    mission = tmp_path / f"{name}.toml"
    mission.write_text(f'name = "{name}"\n[world]\nkind = "forest"\ndensity = "sparse"\n'
                       f"size = [12.0, 12.0]\n{sections}")
    return mission


def _run_realtime(mission: Path, out: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "emulator.cli", "run", str(mission), "--realtime", "--quiet",
         "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=140)


@pytest.mark.timeout(150)
def test_run_realtime_completes_and_writes_summary_and_logs(tmp_path: Path) -> None:
    mission = _small_forest(tmp_path, "rt", """\
[sensor]
points = 4000
[success]
coverage = 0.85
time_limit = 60.0
""")
    out = tmp_path / "out"
    res = _run_realtime(mission, out)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "SUCCESS" in res.stdout
    s = json.loads((out / "rt.summary.json").read_text())
    assert s["success"] and s["reason"] == "coverage reached"
    assert s["coverage"] >= 0.85 and 0 < s["time_to_target_s"] <= 60.0
    assert s["collisions"] == 0 and s["path_length_m"][0] > 0.5
    assert 0 < s["max_speed_cmd"] <= 1.0 + 1e-6
    curve = np.array(s["coverage_curve"])
    assert np.all(np.diff(curve[:, 1]) >= 0)  # observed voxels are never forgotten
    truth = LogReader(out / "rt-truth.mcap")
    topics = [m.topic for m in truth.messages()]
    assert not truth.truncated
    assert "/truth/coverage" in topics and "/truth/uav0/pose" in topics
    agent = LogReader(out / "rt-uav0.mcap")
    states = [m.json() for m in agent.messages({"/uav0/state"})]
    assert any(st["mode"] == "OFFBOARD" for st in states)
    assert states[-1]["landed"] and not states[-1]["armed"]  # SIGTERM -> landed
    # the emulator's coverage (voxels the rays crossed) agrees with the agent's own map
    cov = {round(m.log_time_ns / 1e9): m.json()["team"]
           for m in LogReader(out / "rt-truth.mcap").messages({"/truth/coverage"})}
    grids = [m for m in LogReader(out / "rt-uav0.mcap").messages({"/uav0/map_grid"})
             if round(m.log_time_ns / 1e9) in cov]
    assert grids
    from emulator.harness.setup import build_world
    from fp_flight.mission import load_mission

    truth_grid = build_world(load_mission(mission)).ground_truth(0.2)
    g = grids[-1].json()
    cells = np.frombuffer(base64.b64decode(g["data"]), np.uint8)
    ny, nx = g["row_count"], g["column_count"]
    known = np.argwhere(cells.reshape(-1, ny, nx) > 0)[:, ::-1]  # x, y, z cell indices
    corner = np.array([g["pose"]["position"][c] for c in "xyz"])
    map_cov = truth_grid.coverage(corner + (known + 0.5) * 0.2)
    t = round(grids[-1].log_time_ns / 1e9)  # the agent's clock: within ~0.5 s of ours
    near = [cov[k] for k in (t - 1, t, t + 1) if k in cov]
    assert min(near) - 0.03 <= map_cov <= max(near) + 0.03, (map_cov, near)


def test_serve_world_without_mission_forest_and_mesh(tmp_path: Path) -> None:
    import argparse

    import open3d as o3d

    from emulator.lidar_service import cli_world_setup

    args = argparse.Namespace(world=None, forest="sparse", vehicles=2, seed=0,
                              scan_base_port=7500)
    setup = cli_world_setup(args)
    xyz = np.array([[s.x, s.y, 1.0] for s in setup.starts])
    assert not np.any(setup.world.collides(xyz, 0.5))
    assert np.linalg.norm(xyz[1] - xyz[0]) >= 2.0 - 1e-9
    assert [setup.scan_port(i) for i in range(2)] == [7500, 7501]
    floor = o3d.geometry.TriangleMesh.create_box(8.0, 6.0, 0.1).translate((0.0, 0.0, -0.1))
    pillar = o3d.geometry.TriangleMesh.create_box(0.5, 0.5, 3.0).translate((4.0, 3.0, 0.0))
    path = tmp_path / "room.ply"
    o3d.io.write_triangle_mesh(str(path), floor + pillar)
    args.world, args.forest, args.vehicles = str(path), None, 1
    setup = cli_world_setup(args)
    assert np.allclose(setup.world.lo, [0.0, 0.0, -0.1])  # the mesh's bounding box
    assert np.allclose(setup.world.hi, [8.0, 6.0, 3.0])
    assert (setup.starts[0].x, setup.starts[0].y) == (1.0, 1.0)


@pytest.mark.timeout(60)
def test_serve_bad_world_or_mission_exits_2_with_one_line(tmp_path: Path) -> None:
    mission = tmp_path / "m.toml"
    mission.write_text("[team]\ncount = 1\n")
    cases = [
        (["--world", str(tmp_path / "missing.ply")], "missing.ply"),
        (["--mission", str(tmp_path / "missing.toml")], "missing.toml"),
        (["--mission", str(mission), "--vehicles", "3"], "team.count"),
        (["--forest", "sparse", "--scan-base-port", "70000"], "--scan-base-port"),
    ]
    for args, names in cases:
        res = subprocess.run([sys.executable, "-m", "emulator.cli", "serve", *args,
                              "--duration", "1"], cwd=ROOT, capture_output=True, text=True,
                             timeout=30)
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2, (args, res.stderr)
        assert len(lines) == 1 and names in lines[0], (args, res.stderr)


def test_serve_mission_with_mesh_world_takes_the_mesh_bounds(tmp_path: Path) -> None:
    import argparse

    import open3d as o3d

    from emulator.harness.setup import mission_world_setup

    mesh = o3d.geometry.TriangleMesh.create_box(8.0, 6.0, 0.1).translate((0.0, 0.0, -0.1))
    path = tmp_path / "floor.ply"
    o3d.io.write_triangle_mesh(str(path), mesh)
    mission = tmp_path / "m.toml"
    mission.write_text("[team]\ncount = 2\nflavor = 'ardupilot'\n[sensor]\npoints = 500\n")
    args = argparse.Namespace(forest=None, world=str(path), vehicles=None, flavor=None,
                              scan_base_port=7600)
    setup = mission_world_setup(str(mission), args)
    assert (args.vehicles, args.flavor) == (2, "ardupilot")
    assert np.allclose(setup.world.lo, [0.0, 0.0, -0.1])
    assert np.allclose(setup.world.hi, [8.0, 6.0, 0.0])
    assert setup.sensor.points == 500 and len(setup.starts) == 2
    assert [(s.x, s.y) for s in setup.starts] == [(1.0, 1.0), (1.0, 3.0)]


@pytest.mark.timeout(60)
def test_realtime_watch_ends_on_collision_and_time_limit(tmp_path: Path) -> None:
    from emulator.harness.coverage import TruthCoverage
    from emulator.harness.progress import Progress
    from emulator.harness.realtime import _Agent, _Emulator, _stop_agents, _watch
    from emulator.harness.setup import setup_mission
    from emulator.ports import free_port_base
    from fp_flight.logging import LogWriter
    from fp_flight.mission import mission_from_dict

    mission = mission_from_dict({  # home on a 1 m platform, where the LiDAR sees
        "world": {"size": [12.0, 12.0]}, "team": {"starts": [{"x": 1.0, "y": 1.0, "z": 1.0}]},
        "sensor": {"points": 500}, "success": {"time_limit": 2.0}})
    setup = setup_mission(mission, free_port_base(1, 1, socket.SOCK_DGRAM)).emulator
    truth_grid = setup.world.ground_truth(mission.map.voxel)
    idle = [sys.executable, "-c", "import time; time.sleep(60)"]
    for crash in (False, True):
        truth = TruthCoverage(mission, truth_grid, 1)
        emu = _Emulator(setup, "px4", free_port_base(1, 1, socket.SOCK_DGRAM), 0, truth)
        agents = [_Agent(0, subprocess.Popen(idle), tmp_path / "none.mcap", tmp_path / "c")]
        log = LogWriter(tmp_path / f"truth-{crash}.mcap")
        emu.start()
        if crash:
            emu.vehicles[0].crash("test: hit a tree")
        try:
            out = _watch(mission, emu, agents, log, Progress(mission, False))
        finally:
            _stop_agents(agents, None)
            emu.close()
            log.close()
        assert agents[0].exited  # SIGTERM reached it
        assert out.reason == ("collision" if crash else "time limit")
        assert out.curve and out.curve[0][0] == pytest.approx(1.0, abs=0.2)
        assert emu.lidars.sweeps >= (5 if crash else 15)  # 10 Hz while it ran
        assert truth.volumes[0].rays > 0  # sweeps reached the truth thread


@pytest.mark.timeout(150)
def test_run_realtime_team_talks_through_the_radio_relay(tmp_path: Path) -> None:
    """A real-time team's agents hear each other through the radio relay (they used to be
    started without ``--listen``/``--peers``: no peer positions, no separation keeping, no
    map sharing in any real-time team run)."""
    mission = _small_forest(tmp_path, "rt2", """\
[team]
count = 2
[sensor]
points = 2000
[map]
odometry = "autopilot"
[success]
coverage = 0.99
time_limit = 12.0
""")
    out = tmp_path / "out"
    _run_realtime(mission, out)
    for i, peer in ((0, 1), (1, 0)):
        log = LogReader(out / f"rt2-uav{i}.mcap")
        events = [m.json()["message"] for m in log.messages({f"/uav{i}/events"})]
        assert f"peer uav{peer}: joined" in events, events
