"""The agent's scan path and its health: odometry per scan (a registration thread in real
flights), scans skipped when behind, the scan watchdog's transitions (hold, explore on,
land), the hold's setpoint and the odometry's re-seed after a hold.

:class:`ScanHealth` is a mixin of :class:`~fp_flight.agent.Agent` (it uses the agent's
link, watchdog, odometry, log and plan state; see the agent's module doc). In a real
flight the registration thread registers the newest scan as soon as it arrives and sends
its pose to a GPS-denied autopilot at once (its age is the sweep, the transfer and the
registration, not the map's work: with the map and the planning on the same thread the
feed ran 0.5-0.8 s old and PX4 declared its position lost); the worker thread maps the
newest result. Frames: the hold is in the autopilot's frame (m, deg), the re-seed pose in
the map frame.
"""

from __future__ import annotations

import math
import time
import traceback

import numpy as np

from fp_flight.control.setpoint import Setpoint
from fp_flight.geometry import body_pose_from_sensor, pose_matrix
from fp_flight.perception.odometry import OdometryResult
from fp_flight.perception.scan import Scan
from fp_flight.scan_watchdog import hold_point


class ScanHealth:
    """The agent's scan-health actions (module doc)."""

    def _register(self, scan: Scan) -> OdometryResult:
        """Odometry for one scan: re-seed after a hold, register, the pose to a GPS-denied
        autopilot at once, a valid scan for the watchdog."""
        self.status.scans += 1
        reseeded = self._reseed_maybe()
        t0 = time.perf_counter()
        res = self.odometry.register(scan)
        self.status.registration_ms.append((time.perf_counter() - t0) * 1e3)
        if res.ok:
            self.status.icp_ms.append(res.icp_ms)
            self.status.icp_cpu_ms.append(res.icp_cpu_ms)
        self.status.scan_age_ms.append((self.clock.now_ns() - scan.stamp_ns) / 1e6)
        if self.external_nav is not None:  # GPS-denied: the pose goes to the autopilot
            self.external_nav.scan_done(res, body_pose_from_sensor(
                res.pose_world, self.T_body_sensor), self.odometry)
        if not res.ok:
            self.status.odometry_failures += 1
        elif not reseeded:  # a fresh odometry takes its first scan as it comes
            self.watchdog.scan_ok(self.clock.now_ns())
        return res

    def _register_loop(self) -> None:
        """Real flights: register the newest scan as it arrives (older ones waiting are
        skipped) and leave the result for the worker to map (an unmapped one it replaces
        is skipped too). A failure is handled as the worker's (the control loop lands)."""
        try:
            while not self._stop.is_set():
                scans = self.scans.poll()
                if not scans:
                    self._stop.wait(0.003)
                    continue
                self._skip(len(scans) - 1, scans[-1].stamp_ns)
                res = self._register(scans[-1])
                with self._registered_lock:
                    replaced = self._registered is not None
                    self._registered = (scans[-1], res)
                self._skip(int(replaced), scans[-1].stamp_ns)
        except Exception as err:  # noqa: BLE001 - the control loop lands the drone
            self._stopped_by(err)

    def _stopped_by(self, err: Exception) -> None:
        """A thread beside the control loop failed: keep why, for the control loop's
        fail-safe (the agent's ``_fail_safe``: hold, log, land)."""
        self._worker_traceback = traceback.format_exc()
        self.status.worker_error = f"{type(err).__name__}: {err}"

    def _take_registered(self) -> list[tuple[Scan, OdometryResult]]:
        """The newest registered scan not mapped yet (none or one)."""
        with self._registered_lock:
            out, self._registered = self._registered, None
        return [] if out is None else [out]

    def _skip(self, n: int, stamp_ns: int) -> None:
        """Count ``n`` scans left unregistered or unmapped for a newer one; the first of
        each 100 logged."""
        for _ in range(n):
            self.status.scans_skipped += 1
            if self.log is not None and self.status.scans_skipped % 100 == 1:
                self.log.event(stamp_ns, "warning", "behind the scans: older ones skipped, "
                               f"the newest registered and mapped ({self.status.scans_skipped}"
                               " so far)")

    def _reseed_maybe(self) -> bool:
        """The first scan of a watchdog hold: KISS-ICP, whose constant-velocity guess
        ran on without scans, is lost (it locks on a wrong pose a few scans later); start
        it afresh at the autopilot's pose, shifted into the map frame by the last measured
        gap (the drone is at rest). True if it was re-seeded."""
        if (self.autopilot_poses is not None or not self.watchdog.holding
                or self._reseeded_trip == self.watchdog.trips):
            return False
        self._reseeded_trip = self.watchdog.trips  # the trip itself, not a flag the control
        # thread resets: a scan handled between the trip and the reset would skip re-seeding
        st = self.link.state
        p = np.asarray(st.position, dtype=float) - self.autopilot_frame.target
        self.odometry = self.odometry.reseeded(pose_matrix(
            p, math.radians(st.yaw_deg)) @ self.T_body_sensor)
        if self.log is not None:
            self.log.event(self.clock.now_ns(), "info", "scan watchdog: a scan again; "
                           f"odometry re-seeded at the autopilot's pose {np.round(p, 2)} m")
        return True

    def _watch(self, now: int, ready: bool) -> None:
        """Act on the scan watchdog's transitions (:mod:`fp_flight.scan_watchdog`): hold
        (:meth:`_hold_setpoint`), explore on from a fresh plan, or end the flight."""
        ev = self.watchdog.update(now, ready)
        self.status.watchdog = self.watchdog.state
        if ev is None:
            return
        text = ev.text
        if ev.action == "hold":
            self._hold = None
            st = self.scans.stats
            text += (f"; scan source: {st.scans} scans, {st.dropped} dropped "
                     f"({st.outliers} outliers, {st.late} late, {st.corrupt} corrupt), "
                     f"{st.resyncs} re-syncs; odometry rejected {self.status.odometry_failures}")
        elif ev.action == "resume":
            self._trajectory = None  # the old one is timed from before the hold
            self._next_plan_ns = now
        elif ev.action in ("land", "rtl"):
            self.link.finish(ev.action)
        if self.log is not None:
            self.log.event(now, ev.level, text)

    def _hold_setpoint(self, now: int) -> Setpoint:
        """The hold of a watchdog trip, in the autopilot's frame (the map may be stale):
        until the drone has come to rest, where it would stop braking at ``a_max`` from its
        reported state, then where it rests (:func:`hold_point`), at its yaw then; the
        limiter brakes the commanded velocity to zero within a_max."""
        if self._hold is None or not self._hold_rests:
            st = self.link.state
            stop, self._hold_rests = hold_point(st.position, st.velocity,
                                                self.mission.limits.a_max)
            self._hold = (stop, st.yaw_deg)
        position, yaw = self._hold
        return Setpoint(t_ns=now, position=position, velocity=np.zeros(3), yaw_deg=yaw)

