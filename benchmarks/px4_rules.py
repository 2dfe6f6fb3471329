"""PX4's rules probed the same way on the real PX4 SITL (SIH) and the emulated PX4
(``fp-emulator serve --flavor px4``), side by side (issue 12 item 3).

One pymavlink client (system 255, a GCS heartbeat at 1 Hz) on the vehicle's offboard link
(UDP 14540+N: the client binds it, the vehicle sends to it) runs the same steps on each,
in real time on a fresh vehicle:

1. boot: first HEARTBEAT (type, mode, system status); message rates of the offboard link
   (what PX4's ``mavlink`` module streams in its ``onboard`` mode).
2. parameters: PARAM_REQUEST_READ of a float and an int32 (type, value, bytewise), of an
   unknown name; PARAM_SET of a value, an out-of-range value, an unknown name.
3. message intervals: GET/SET_MESSAGE_INTERVAL (20 Hz, disable, default) on ATTITUDE;
   an unknown message id; an unknown command.
4. OFFBOARD entry (disarmed): no setpoint ever, one setpoint then the switch at once, a
   stale one (older than COM_OF_LOSS_T); COMMAND_ACKs per mode switch.
5. pre-arm: arming in POSCTL without manual control; armed on the ground with no takeoff
   (auto-disarm after COM_DISARM_PRFLT, set to 3 s).
6. offboard loss: takeoff, OFFBOARD on a 20 Hz setpoint stream, the stream stops: time
   to the failsafe and its modes; then NAV_LAND: touchdown to disarm (COM_DISARM_LAND).

Usage:
  .venv/bin/python benchmarks/px4_rules.py [--only real|emulated] [--out FILE.md]

The real PX4 is found by ``emulator.real_sitl.px4.find_px4`` (``$FP_FLIGHT_PX4`` or
``../shared/px4``); without it only the emulated column is filled. Each row says whether
the two agree (strings equal; numbers within the row's tolerance).
"""

from __future__ import annotations

import argparse
import math
import os
import struct
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from benchmarks.px4_link import Client, mode_name, result_name  # noqa: E402
from emulator.ports import free_port_base  # noqa: E402
from emulator.real_sitl.px4 import (  # noqa: E402
    Px4Install,
    find_px4,
    free_instances,
    running_px4,
)

RATE_MESSAGES = ("HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "ATTITUDE",
                 "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT",
                 "GPS_RAW_INT", "BATTERY_STATUS", "HOME_POSITION", "ALTITUDE", "VFR_HUD",
                 "POSITION_TARGET_LOCAL_NED", "SYSTEM_TIME", "ESTIMATOR_STATUS",
                 "ATTITUDE_TARGET", "HIGHRES_IMU", "TIMESYNC", "ODOMETRY", "UTM_GLOBAL_POSITION")
@dataclass(frozen=True, kw_only=True)
class Obs:
    """One observation: ``value`` (text, or a number compared within ``tol``); ``rule``
    False: shown, not required to agree (wording, timing without a documented rule)."""

    step: str
    what: str
    value: str | float | None
    tol: float | None = None
    rule: bool = True


KNOWN: dict[tuple[str, str], str] = {
    ("streams", "POSITION_TARGET_LOCAL_NED Hz"):
        "the emulator streams it only while it has a target (telemetry.py)",
    ("streams", "ESTIMATOR_STATUS Hz"): "not built by the emulator (telemetry.py)",
    ("streams", "ATTITUDE_TARGET Hz"): "not built by the emulator (telemetry.py)",
    ("streams", "HIGHRES_IMU Hz"): "not built by the emulator (telemetry.py)",
    ("streams", "TIMESYNC Hz"): "not streamed by the emulator (it answers TIMESYNC)",
    ("streams", "ODOMETRY Hz"): "not built by the emulator (telemetry.py)",
    ("params", "set MPC_XY_VEL_MAX 50 (above max) -> echo"):
        "kept: PX4 stores any value, the emulator refuses what its kinematics cannot fly",
    ("offboard", "  mode ~3 s later (disarmed, no stream)"):
        "the emulator's offboard-loss failsafe also fires disarmed (failsafes.py)",
    ("offboard", "  mode ~2 s later (disarmed, no stream)"):
        "the emulator's offboard-loss failsafe also fires disarmed (failsafes.py)",
    ("offboard", "  mode (no setpoint, disarmed)"):
        "the emulator's offboard-loss failsafe also fires disarmed (failsafes.py)",
    ("offboard", "  mode (one setpoint, disarmed)"):
        "the emulator's offboard-loss failsafe also fires disarmed (failsafes.py)",
    ("offboard", "  mode (stale setpoint, disarmed)"):
        "the emulator's offboard-loss failsafe also fires disarmed (failsafes.py)",
    ("streams", "ATTITUDE Hz"): "fp-emulator serve steps at 50 Hz: one message per step",
    ("intervals", "  ATTITUDE Hz"): "fp-emulator serve steps at 50 Hz: one message per step",
}
"""Disagreements left, with why; tests/real_sitl/test_px4_rules.py requires every other
rule row to agree."""


def _acks(results: list[str]) -> str:
    return " ".join(results) if results else "(none)"


def _rate(c: Client, kind: str, t0: float, t1: float) -> float:
    """Messages per second in [t0, t1): from the spacing of the first and last when two or
    more came (a count over a 3 s window reads a 1 Hz stream as 0.7-1.3 Hz by its phase;
    the CI run failed on that), else the count over the window."""
    times = [t for t, m in c.since(t0, kind) if t < t1]
    if len(times) >= 2 and times[-1] > times[0]:
        return round((len(times) - 1) / (times[-1] - times[0]), 1)
    return round(len(times) / (t1 - t0), 1)


def _set_mode(c: Client, main: int, sub: int = 0, window: float = 1.0) -> list[str]:
    return c.command(mav.MAV_CMD_DO_SET_MODE, 1, main, sub, window=window)


def _param(c: Client, name: str, value: float | None = None, ptype: int = mav.MAV_PARAM_TYPE_REAL32,
           window: float = 0.8) -> list:
    t0 = time.monotonic()
    if value is None:
        c.send(c.mav.param_request_read_encode(c.sysid, 1, name.encode(), -1))
    else:
        c.send(c.mav.param_set_encode(c.sysid, 1, name.encode(), value, ptype))
    time.sleep(window)
    return [m for _, m in c.since(t0, "PARAM_VALUE") if m.param_id == name]


def _pv(values: list) -> str:
    if not values:
        return "(no PARAM_VALUE)"
    m = values[-1]
    t = mav.enums["MAV_PARAM_TYPE"][m.param_type].name.replace("MAV_PARAM_TYPE_", "")
    return f"{m.param_value:g} {t} x{len(values)}"


def probe(port: int, log: Callable[[str], None] = print) -> list[Obs]:
    """Run every step against the vehicle sending to UDP ``port``; the observations."""
    c = Client(port)
    out: list[Obs] = []

    def obs(step: str, what: str, value, tol: float | None = None, rule: bool = True) -> None:
        rule = rule and not what.strip().startswith("statustext")
        out.append(Obs(step=step, what=what, value=value, tol=tol, rule=rule))
        log(f"  {step:10s} {what:44s} {value}")

    try:
        hb = c.wait("HEARTBEAT", lambda m: m.autopilot == mav.MAV_AUTOPILOT_PX4, 30.0, 0.0)
        if hb is None:
            raise RuntimeError(f"no PX4 heartbeat on UDP {port}")
        t_boot = time.monotonic()
        obs("boot", "HEARTBEAT type / mode", f"{hb.type} {mode_name(hb.custom_mode)}")
        _boot_and_streams(c, t_boot, obs)
        _params(c, obs)
        _intervals(c, obs)
        _offboard_entry(c, obs)
        _prearm(c, obs)
        _offboard_loss(c, obs)
    finally:
        c.close()
    return out


def _boot_and_streams(c: Client, t_boot: float, obs) -> None:
    time.sleep(max(0.0, t_boot + 6.0 - time.monotonic()))  # PX4 armable ~5.5 s after start
    t0 = time.monotonic()
    time.sleep(3.0)
    t1 = time.monotonic()
    for kind in RATE_MESSAGES:
        r = _rate(c, kind, t0, t1)
        obs("streams", f"{kind} Hz", r, tol=max(0.35, 0.3 * r))
    hb = c.last("HEARTBEAT")
    obs("boot", "system_status once ready", hb.system_status)
    es = c.last("EXTENDED_SYS_STATE")
    obs("boot", "EXTENDED_SYS_STATE landed_state", es.landed_state if es else None)


def _params(c: Client, obs) -> None:
    obs("params", "read COM_OF_LOSS_T", _pv(_param(c, "COM_OF_LOSS_T")))
    v = _param(c, "MAV_SYS_ID")
    obs("params", "read MAV_SYS_ID (int32 as bytes)", _pv(v) if not v else
        f"{int.from_bytes(struct.pack('<f', v[-1].param_value), 'little')} "
        f"{_pv(v).split(' ', 1)[1]}")
    obs("params", "read unknown NO_SUCH_PARAM", _pv(_param(c, "NO_SUCH_PARAM")))
    obs("params", "set COM_OF_LOSS_T 1.5 -> echo", _pv(_param(c, "COM_OF_LOSS_T", 1.5)))
    _param(c, "COM_OF_LOSS_T", 1.0)
    t0 = time.monotonic()
    obs("params", "set MPC_XY_VEL_MAX 50 (above max) -> echo",
        _pv(_param(c, "MPC_XY_VEL_MAX", 50.0)))
    obs("params", "  statustext", " | ".join(c.texts(t0)) or "(none)")
    _param(c, "MPC_XY_VEL_MAX", 12.0)
    t0 = time.monotonic()
    obs("params", "set unknown NO_SUCH_PARAM", _pv(_param(c, "NO_SUCH_PARAM", 1.0)))
    obs("params", "  statustext", " | ".join(c.texts(t0)) or "(none)")


def _intervals(c: Client, obs) -> None:
    att = mav.MAVLINK_MSG_ID_ATTITUDE
    t0 = time.monotonic()
    acks = c.command(mav.MAV_CMD_GET_MESSAGE_INTERVAL, att)
    mi = [m for _, m in c.since(t0, "MESSAGE_INTERVAL") if m.message_id == att]
    obs("intervals", "GET ATTITUDE: ack / interval us",
        f"{_acks(acks)} / {mi[-1].interval_us if mi else '(none)'}")
    obs("intervals", "SET ATTITUDE 20 Hz: ack", _acks(c.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL,
                                                                att, 50_000)))
    time.sleep(0.5)
    t0 = time.monotonic()
    time.sleep(2.0)
    obs("intervals", "  ATTITUDE Hz", _rate(c, "ATTITUDE", t0, time.monotonic()), tol=3.0)
    obs("intervals", "SET ATTITUDE -1 (off): ack",
        _acks(c.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, att, -1)))
    time.sleep(0.5)
    t0 = time.monotonic()
    time.sleep(1.5)
    obs("intervals", "  ATTITUDE Hz", _rate(c, "ATTITUDE", t0, time.monotonic()), tol=0.7)
    obs("intervals", "SET ATTITUDE 0 (default): ack",
        _acks(c.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, att, 0)))
    time.sleep(0.5)
    t0 = time.monotonic()
    time.sleep(2.0)
    r = _rate(c, "ATTITUDE", t0, time.monotonic())
    obs("intervals", "  ATTITUDE Hz", r, tol=max(1.0, 0.3 * r))
    obs("intervals", "SET unknown message id 9999: ack",
        _acks(c.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 100_000)))
    obs("commands", "unknown command 31999: ack", _acks(c.command(31999)))


def _offboard_entry(c: Client, obs) -> None:
    t0 = time.monotonic()
    obs("offboard", "disarmed, no setpoint ever: acks", _acks(_set_mode(c, 6, 0.6)))
    obs("offboard", "  mode (no setpoint, disarmed)", c.next_mode())
    t1 = time.monotonic()
    obs("prearm", "arm in OFFBOARD, no setpoint: acks",
        _acks(c.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)))
    obs("prearm", "  statustext", " | ".join(c.texts(t1)) or "(none)")
    if c.armed():
        c.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    time.sleep(1.0)
    obs("offboard", "  mode ~2 s later (disarmed, no stream)", c.mode())
    obs("offboard", "  statustext", " | ".join(c.texts(t0)) or "(none)")
    _set_mode(c, 4, 3)
    c.setpoint()
    time.sleep(0.001)
    obs("offboard", "disarmed, one setpoint, switch 1 ms later: acks",
        _acks(_set_mode(c, 6, 0.6)))
    obs("offboard", "  mode (one setpoint, disarmed)", c.next_mode())
    time.sleep(2.0)
    obs("offboard", "  mode ~3 s later (disarmed, no stream)", c.mode())
    obs("offboard", "back to AUTO.LOITER: acks", _acks(_set_mode(c, 4, 3)))
    c.setpoint()
    time.sleep(1.5)  # older than COM_OF_LOSS_T = 1 s
    obs("offboard", "disarmed, setpoint 1.5 s old: acks", _acks(_set_mode(c, 6, 0.6)))
    obs("offboard", "  mode (stale setpoint, disarmed)", c.next_mode())
    _set_mode(c, 4, 3)


def _prearm(c: Client, obs) -> None:
    t0 = time.monotonic()
    obs("prearm", "POSCTL, no manual control: acks", _acks(_set_mode(c, 3)))
    obs("prearm", "  arm: acks", _acks(c.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)))
    obs("prearm", "  statustext", " | ".join(c.texts(t0)) or "(none)")
    if c.armed():
        c.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    _set_mode(c, 4, 3)
    _param(c, "COM_DISARM_PRFLT", 3.0)
    t_arm = time.monotonic()
    c.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, window=0.0)
    c.wait("HEARTBEAT", lambda m: m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED, 2.0, t_arm)
    time.sleep(0.5)
    obs("prearm", "AUTO.LOITER arm: acks", _acks(
        [result_name(m.result) for _, m in c.since(t_arm, "COMMAND_ACK")
         if m.command == mav.MAV_CMD_COMPONENT_ARM_DISARM]))
    end = t_arm + 8.0
    while time.monotonic() < end and c.armed():
        time.sleep(0.05)
    # the real one disarms ~1.5 s later than COM_DISARM_PRFLT (its land detector's
    # hysteresis after arming, as it seems): shown, not a rule row
    obs("prearm", "no takeoff: disarmed after s (COM_DISARM_PRFLT 3)",
        round(time.monotonic() - t_arm, 1) if not c.armed() else None, tol=0.8, rule=False)


def _offboard_loss(c: Client, obs) -> None:
    acks = c.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, window=1.0)
    obs("loss", "arm: acks", _acks(acks))
    obs("loss", "NAV_TAKEOFF: acks", _acks(c.command(mav.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7))))
    t0 = time.monotonic()
    while time.monotonic() < t0 + 3.0 and c.mode() != "AUTO.TAKEOFF":
        time.sleep(0.05)
    while time.monotonic() < t0 + 20.0 and c.mode() != "AUTO.LOITER":
        time.sleep(0.1)
    lp = c.last("LOCAL_POSITION_NED")
    obs("loss", "takeoff done: mode / altitude m", c.mode())
    # SIH reaches PX4's takeoff acceptance 0-0.6 m short of MIS_TAKEOFF_ALT (2.5 m) when
    # EKF2's height is right; near the ground it is often 0.2-1.6 m off SIH's truth and the
    # take-off then ends short of it or late (a suite run read 1.5 m): shown, not a rule row
    obs("loss", "  altitude m", round(-lp.z, 1) if lp else None, tol=0.8, rule=False)
    t0 = time.monotonic()
    obs("offboard", "armed, last setpoint long ago: acks", _acks(_set_mode(c, 6)))
    time.sleep(0.5)
    obs("offboard", "  mode", c.next_mode())
    obs("offboard", "  statustext", " | ".join(c.texts(t0)) or "(none)")
    c.setpoint()
    time.sleep(1.5)
    obs("offboard", "armed, setpoint 1.5 s old: acks", _acks(_set_mode(c, 6)))
    time.sleep(0.5)
    obs("offboard", "  mode", c.next_mode())
    c.setpoint()
    time.sleep(0.001)
    c.stream = (0.0, 0.0, 0.0)
    obs("offboard", "armed, one setpoint, switch 1 ms later: acks", _acks(_set_mode(c, 6)))
    time.sleep(0.8)
    obs("offboard", "  mode", c.next_mode())
    obs("loss", "OFFBOARD on a 20 Hz stream: acks", _acks(_set_mode(c, 6)))
    time.sleep(1.5)
    obs("loss", "  mode", c.next_mode())
    c.stream = None
    t_stop = time.monotonic()
    changes: list[tuple[float, str]] = []
    last = c.mode()
    while time.monotonic() < t_stop + 6.0:
        m = c.mode()
        if m != last:
            changes.append((time.monotonic() - t_stop, m))
            last = m
        time.sleep(0.02)
    obs("loss", "stream stops: first mode change", changes[0][1] if changes else "(none)")
    obs("loss", "  after s (1 Hz heartbeats)", round(changes[0][0], 1) if changes else None,
        tol=1.0)
    obs("loss", "  later modes (6 s)", " ".join(m for _, m in changes[1:]) or "(none)",
        rule=False)
    obs("loss", "  statustext", " | ".join(c.texts(t_stop)) or "(none)")
    obs("land", "NAV_LAND: acks", _acks(c.command(mav.MAV_CMD_NAV_LAND, *([math.nan] * 7))))
    t0 = time.monotonic()
    touch = c.wait("EXTENDED_SYS_STATE", lambda m: m.landed_state == mav.MAV_LANDED_STATE_ON_GROUND,
                   60.0, t0)
    t_touch = time.monotonic()
    while time.monotonic() < t_touch + 10.0 and c.armed():
        time.sleep(0.05)
    # the real one: 0.2-2.8 s from its ON_GROUND report (landing in RTL or LAND): shown
    obs("land", "touchdown to disarm s (COM_DISARM_LAND 2)",
        round(time.monotonic() - t_touch, 1) if touch and not c.armed() else None, tol=1.0,
        rule=False)


def agree(a: Obs, b: Obs) -> bool:
    if isinstance(a.value, float | int) and isinstance(b.value, float | int) and a.tol:
        return abs(a.value - b.value) <= a.tol
    return a.value == b.value


def disagreements(real: list[Obs], emulated: list[Obs]) -> list[str]:
    """Rule rows that differ and are not in KNOWN (one line each)."""
    out = [f"{r.step} / {r.what}: real {r.value!r}, emulated {e.value!r}"
           for r, e in zip(real, emulated, strict=True)
           if r.rule and not agree(r, e) and (r.step, r.what) not in KNOWN]
    return out


def run_real(px4: Px4Install, log: Callable[[str], None] = print) -> list[Obs]:
    (n,) = free_instances(1)
    with running_px4(px4, n, heartbeat_timeout_s=None) as sitl:
        return probe(sitl.port, log)


def run_emulated(log: Callable[[str], None] = print) -> list[Obs]:
    port = free_port_base(1)
    proc = subprocess.Popen(
        [sys.executable, "-m", "emulator.cli", "serve", "--flavor", "px4", "--vehicles", "1",
         "--base-port", str(port), "--duration", "600", "--status-interval", "0", "--quiet"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        return probe(port, log)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def table(real: list[Obs] | None, emulated: list[Obs] | None) -> str:
    rows = ["| step | what | real PX4 | emulated | agree |", "|---|---|---|---|---|"]
    base = real or emulated or []
    for i, o in enumerate(base):
        r = real[i] if real else None
        e = emulated[i] if emulated else None
        if not (r and e):
            ok = "—"
        elif agree(r, e):
            ok = "yes"
        elif not o.rule:
            ok = "differs (not a rule)"
        else:
            ok = "**no**" + (f" (known: {KNOWN[(o.step, o.what)]})"
                             if (o.step, o.what) in KNOWN else "")
        rows.append(f"| {o.step} | {o.what} | {r.value if r else ''} | "
                    f"{e.value if e else ''} | {ok} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", choices=("real", "emulated"))
    ap.add_argument("--out", type=Path, help="also write the table (markdown) here")
    a = ap.parse_args(argv)
    real = emulated = None
    if a.only != "emulated":
        px4 = find_px4()
        if isinstance(px4, str):
            print(f"real PX4 skipped: {px4}")
        else:
            print("real PX4 SITL:")
            real = run_real(px4)
    if a.only != "real":
        print("emulated PX4:")
        emulated = run_emulated()
    text = table(real, emulated)
    print(text)
    if a.out:
        a.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
