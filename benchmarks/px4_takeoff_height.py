"""The real PX4 SITL's height estimate on the ground and during our take-off, against
SIH's own truth (issue 12: PX4 SIH take-offs that stall on the ground).

One fresh PX4 instance per trial. A pymavlink client on the offboard link (UDP 14540+N,
GCS heartbeat at 1 Hz) sets the trial's parameters, asks LOCAL_POSITION_NED (EKF2's
estimate), HIL_STATE_QUATERNION (SIH's truth, PX4
``src/modules/mavlink/streams/HIL_STATE_QUATERNION.hpp``) and DISTANCE_SENSOR (SIH's
downward range, ``src/modules/simulation/simulator_sih/sih.cpp`` send_dist_snsr: truth
height over the tilt, 50 Hz) at 20 Hz, waits on the ground, then flies the agent's PX4
take-off (``fp_flight/vehicle/flavors/px4.py``: a hold from the estimate, OFFBOARD, arm,
a setpoint rising at the climb rate from the ground estimate to the take-off height) and
records both heights for ``--climb-s`` seconds.

Per trial: the estimate's height error on the ground (median / max |z_est - z_true|),
the time from arming until the truth is 0.3 m up (lift-off), the truth and estimate at
the end, and whether the estimate reached the take-off height (the agent's TAKEOFF ->
READY test) while the truth was still below half of it.

Usage:
  .venv/bin/python benchmarks/px4_takeoff_height.py --trials 3 \
      [--set EKF2_RNG_CTRL=2 ...] [--ground-s 15] [--climb-s 25] [--instance 7]
"""

from __future__ import annotations

import argparse
import statistics
import struct
import sys
import time
from pathlib import Path

from pymavlink import mavutil

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from emulator.real_sitl.px4 import find_px4, running_px4  # noqa: E402

MSG_RATES_HZ = {32: 20.0, 115: 20.0, 132: 20.0}
"""LOCAL_POSITION_NED, HIL_STATE_QUATERNION, DISTANCE_SENSOR."""
OFFBOARD = 6
MASK_POS_VEL = 0b0000_1100_0000  # ignore accelerations (bits 6-8) and yaw rate (11)
LIFTED_M = 0.3


class Probe:
    """The client on one PX4 instance: heights as (t_s, z_est_up, z_true_up, range)."""

    def __init__(self, url: str) -> None:
        self.m = mavutil.mavlink_connection(url, source_system=255, source_component=190)
        self.t0 = time.monotonic()
        self.last_hb = 0.0
        self.z_est: float | None = None
        self.xy_est = (0.0, 0.0)
        self.alt0_mm: int | None = None
        self.z_true: float | None = None
        self.rng: float | None = None
        self.armed = False
        self.mode = 0
        self.rows: list[tuple[float, float, float, float]] = []

    def now(self) -> float:
        return time.monotonic() - self.t0

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if time.monotonic() - self.last_hb > 1.0:
                self.m.mav.heartbeat_send(6, 8, 0, 0, 0)
                self.last_hb = time.monotonic()
            msg = self.m.recv_match(blocking=True, timeout=0.01)
            if msg is None:
                continue
            t = msg.get_type()
            if t == "LOCAL_POSITION_NED":
                self.z_est = -msg.z
                self.xy_est = (msg.x, msg.y)
            elif t == "HIL_STATE_QUATERNION":
                if self.alt0_mm is None:
                    self.alt0_mm = msg.alt
                self.z_true = (msg.alt - self.alt0_mm) / 1000.0
            elif t == "DISTANCE_SENSOR":
                self.rng = msg.current_distance / 100.0
            elif t == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.armed = bool(msg.base_mode & 128)
                self.mode = (msg.custom_mode >> 16) & 0xFF
            if t in ("LOCAL_POSITION_NED", "HIL_STATE_QUATERNION") and None not in (
                    self.z_est, self.z_true):
                self.rows.append((self.now(), self.z_est, self.z_true,
                                  float("nan") if self.rng is None else self.rng))

    def command(self, cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(self.m.target_system, 1, cmd, 0, *p)

    def set_param(self, name: str, value: float) -> None:
        kind = mavutil.mavlink.MAV_PARAM_TYPE_REAL32
        if name not in FLOAT_PARAMS:
            kind = mavutil.mavlink.MAV_PARAM_TYPE_INT32
            value = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        self.m.mav.param_set_send(self.m.target_system, 1, name.encode(), value, kind)

    def setpoint(self, x: float, y: float, z_up: float, vz_up: float) -> None:
        self.m.mav.set_position_target_local_ned_send(
            0, self.m.target_system, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED,
            MASK_POS_VEL | 0b1000_0000_0000, x, y, -z_up, 0.0, 0.0, -vz_up,
            0.0, 0.0, 0.0, 0.0, 0.0)


FLOAT_PARAMS = {"EKF2_RNG_NOISE", "EKF2_RNG_A_HMAX", "EKF2_RNG_A_VMAX", "SIH_DISTSNSR_MIN",
                "SIH_DISTSNSR_MAX", "SIH_DISTSNSR_OVR", "EKF2_BARO_NOISE", "EKF2_MIN_RNG",
                "EKF2_RNG_GATE", "EKF2_GND_EFF_DZ", "MPC_TKO_RAMP_T"}


def trial(install, instance: int, params: dict[str, float], args) -> dict:
    with running_px4(install, instance) as sitl:
        p = Probe(f"udpin:127.0.0.1:{sitl.port}")
        try:
            return _fly(p, params, args)
        finally:
            p.m.close()


def _fly(p: Probe, params: dict[str, float], args) -> dict:
    p.m.wait_heartbeat(timeout=30)
    for mid, hz in MSG_RATES_HZ.items():
        p.command(511, mid, 1e6 / hz)
    for name, value in params.items():
        p.set_param(name, value)
    p.pump(args.ground_s)
    ground = [abs(e - t) for (_, e, t, _) in p.rows]
    ground_rng = [r for (*_, r) in p.rows[-20:]]
    x, y = p.xy_est
    z0 = p.z_est or 0.0
    t_hold = p.now()
    while p.now() - t_hold < 1.0:  # the agent's offboard_warmup_s
        p.setpoint(x, y, z0, 0.0)
        p.pump(0.05)
    t_arm = None
    lifted = reached_early = None
    while p.now() - t_hold < 1.0 + args.climb_s:
        if p.mode != OFFBOARD:
            p.command(176, 1, OFFBOARD)
            z_sp, vz = z0, 0.0
        elif not p.armed:
            p.command(400, 1)
            z_sp, vz = z0, 0.0
        else:
            t_arm = t_arm or p.now()
            z_sp = min(z0 + args.climb_rate * (p.now() - t_arm), z0 + args.altitude)
            vz = args.climb_rate if z_sp < z0 + args.altitude else 0.0
            if lifted is None and p.z_true is not None and p.z_true > LIFTED_M:
                lifted = p.now() - t_arm
            if (reached_early is None and p.z_est is not None
                    and p.z_est >= z0 + args.altitude - 0.15):
                reached_early = (p.z_true or 0.0) < args.altitude / 2
        p.setpoint(x, y, z_sp, vz)
        p.pump(0.05)
    return {"ground_med": statistics.median(ground) if ground else float("nan"),
            "ground_max": max(ground) if ground else float("nan"),
            "ground_range": statistics.median(ground_rng) if ground_rng else float("nan"),
            "z0_est": z0, "lifted_s": lifted, "true_end": p.z_true, "est_end": p.z_est,
            "est_done_truth_low": reached_early}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE")
    ap.add_argument("--ground-s", type=float, default=15.0)
    ap.add_argument("--climb-s", type=float, default=25.0)
    ap.add_argument("--climb-rate", type=float, default=0.5)
    ap.add_argument("--altitude", type=float, default=1.2)
    ap.add_argument("--instance", type=int, default=7)
    args = ap.parse_args()
    install = find_px4()
    if isinstance(install, str):
        print(f"skipped: {install}")
        return 0
    params = {k: float(v) for k, v in (s.split("=", 1) for s in args.set)}
    print(f"params {params or 'PX4 defaults'}; ground {args.ground_s} s, climb "
          f"{args.climb_rate} m/s to {args.altitude} m, {args.climb_s} s")
    print("| trial | ground err median / max (m) | range on ground (m) | z0 est (m) | "
          "lift-off after arm (s) | truth / est at end (m) | est at height, truth below half |")
    print("|---|---|---|---|---|---|---|")
    for k in range(args.trials):
        r = trial(install, args.instance, params, args)
        lift = "never" if r["lifted_s"] is None else f"{r['lifted_s']:.1f}"
        print(f"| {k} | {r['ground_med']:.2f} / {r['ground_max']:.2f} | "
              f"{r['ground_range']:.2f} | {r['z0_est']:.2f} | {lift} | "
              f"{r['true_end']:.2f} / {r['est_end']:.2f} | {r['est_done_truth_low']} |",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
