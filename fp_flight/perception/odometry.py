"""LiDAR odometry with KISS-ICP, guarded against divergence, in the world frame.

Frames: everything here is the *sensor* frame (x forward, y left, z up, metres) and the
world frame (ENU). ``pose_world`` is world-from-sensor (4, 4). KISS-ICP tracks the sensor
from its first scan (odometry frame = sensor frame at the first scan's reference time), and
``pose_world = T_world_sensor_start @ T_odom_sensor``.

Body poses: if the agent knows body poses and the sensor extrinsic ``T_body_sensor``
(body-from-sensor; e.g. a LiDAR pitched down to keep the ground, and so height, observable),
start the odometry with ``sensor_pose_from_body(T_world_body_start, T_body_sensor)`` and read
body poses back with ``body_pose_from_sensor(result.pose_world, T_body_sensor)`` (both in
:mod:`fp_flight.geometry`).

Time: KISS-ICP deskews every point to the middle of the sweep (normalised time 0.5). Times
are normalised as ``times / scan_period_s`` clipped to [0, 1], so ``result.stamp_ns``, the
time the pose refers to, is ``scan.stamp_ns + scan_period_s / 2``. KISS-ICP's
constant-velocity step is scaled to the time since the last pose (a scan skipped by a busy
agent or lost on the way: two periods).

Rotation prior: KISS-ICP predicts each scan's pose with a constant-velocity model; a
multirotor that starts or stops a yaw turn (45 deg/s in a few tenths of a second) or
tilts with its acceleration breaks it by degrees, a metre at 20 m, and the ICP then needs
hundreds of iterations or locks on a wrong match (the hall at 40 m: the estimate ran 0.8 m
ahead while the drone braked, then diverged). Given ``attitude`` (a callable: stamp ns ->
(3, 3) world-from-sensor rotation or None, e.g. from the autopilot's gyro-based ATTITUDE,
which does not depend on the position source), the prediction's rotation is the last
pose's turned by the attitude change between the two mid-sweep stamps, and the sweep is
deskewed with that predicted motion; the translation keeps the constant-velocity model.
LiDAR-inertial odometry uses its IMU the same way. A change faster than ``max_turn_rate``
is an estimator reset, not a turn, and is ignored.

Divergence: a scan with too few valid points, a non-finite registration, or a motion
implying more than ``max_speed`` / ``max_turn_rate`` gives ``ok=False`` with a reason; such a
scan does not update KISS-ICP's local map or its threshold, the pose is predicted with the
constant-velocity model instead, and the caller should not map it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from kiss_icp.config import KISSConfig
from kiss_icp.kiss_icp import KissICP
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

if TYPE_CHECKING:
    from fp_flight.mission import Mission

from fp_flight.geometry import checked_pose
from fp_flight.perception.filters import FilterCounts, filter_scan
from fp_flight.perception.scan import Scan

_FLAT_CELL = 0.5  # m, cell of the horizontal-surface test
_FLAT_SPREAD = 0.2  # m, vertical spread below which a cell of points is a horizontal surface
_FIT_TREE_REBUILD = 5  # scans between rebuilds of the fit check's KD-tree of the local map


@dataclass(frozen=True)
class OdometryConfig:
    """KISS-ICP settings for the sensor plus divergence limits.

    ``max_range``/``min_range`` m; ``voxel_size`` m (KISS-ICP local map voxel);
    ``max_points_per_voxel`` and ``convergence_criterion`` tuned for ~20k-point scans
    (about 3x faster than KISS-ICP's defaults at the same accuracy; 5 points per voxel is
    1.35x cheaper again and as accurate in the hall; a voxel above 0.5 m is 2.5x cheaper
    but slides along a hall's walls: 0.7 m drifts 0.7 m, 0.8-1.0 m 5.5-7.4 m in 8 s straight
    along it, against 0.05 m at 0.5 m; a convergence criterion of 5e-3 is 4x cheaper in the
    hall at about the same accuracy, 1e-2 5x but stops short along a hall's walls, the
    degenerate direction: 1.8 m of drift in 8 s straight along it,
    ``tests/perception/test_axis_limit.py``; a mission sets it as ``map.icp_convergence``);
    ``scan_period_s`` the
    sweep duration; ``max_speed`` m/s and ``max_turn_rate`` rad/s beyond which a registered
    motion is a divergence; ``min_points`` valid points needed to register;
    ``max_threads`` KISS-ICP threads (1 = one core); ``horizontal_thinning`` m, the spacing
    horizontal-surface points are thinned to before registration (0 = off; see
    :meth:`LidarOdometry._thin_horizontal`); ``dense_source`` registers the 0.5 * voxel
    downsampled scan instead of KISS-ICP's 1.5 * voxel one (thin trunks keep enough
    points); ``initial_threshold`` m, ``min_motion_th`` m, ``fixed_threshold`` m: KISS-ICP's
    adaptive correlation threshold. KISS-ICP's defaults (2 m initial threshold, updated
    only above 0.1 m of motion per scan, which is exactly 1 m/s at 10 Hz) matched trunks
    6 m apart and drifted 3-5 % in the emulated sparse forest; these settings gave 0.5 %.
    ``inlier_distance`` m, ``min_inlier_fraction``, ``relative_inlier_fraction``: the fit
    check. An alignment with fewer source points within ``inlier_distance`` of the local map
    than ``min_inlier_fraction``, or than ``relative_inlier_fraction`` times the median of
    the last 20 accepted scans, is a failed registration; after ``max_poor_fits`` poor fits
    in a row the next registration is accepted anyway (flying into unmapped space must
    not lock the odometry out), with ``reason`` saying so.
    """

    max_range: float = 10.0
    min_range: float = 0.3
    voxel_size: float = 0.5
    deskew: bool = True
    max_points_per_voxel: int = 10
    convergence_criterion: float = 1e-3
    max_num_iterations: int = 500
    scan_period_s: float = 0.1
    max_speed: float = 5.0
    max_turn_rate: float = 3.0
    min_points: int = 200
    horizontal_thinning: float = 1.0
    dense_source: bool = True
    initial_threshold: float = 0.5
    min_motion_th: float = 0.02
    fixed_threshold: float | None = None
    inlier_distance: float = 0.5
    min_inlier_fraction: float = 0.3
    relative_inlier_fraction: float = 0.7
    max_poor_fits: int = 3
    max_threads: int = 1

    def __post_init__(self) -> None:
        if not 0 <= self.min_range < self.max_range:
            raise ValueError("OdometryConfig needs 0 <= min_range < max_range")
        if self.voxel_size <= 0 or self.scan_period_s <= 0:
            raise ValueError("OdometryConfig voxel_size and scan_period_s must be positive")

    @classmethod
    def of_mission(cls, mission: Mission) -> OdometryConfig:
        """The settings a mission gives: its sensor's range and rate, its ``map.icp_*``."""
        m = mission.map
        return cls(max_range=mission.sensor.range, min_range=mission.sensor.min_range,
                   voxel_size=m.icp_voxel, scan_period_s=1.0 / mission.sensor.rate,
                   max_points_per_voxel=m.icp_points_per_voxel, dense_source=m.icp_dense_source,
                   convergence_criterion=m.icp_convergence)

    def mid_sweep_ns(self, stamp_ns: int) -> int:
        """The time (ns) a scan's pose refers to: the middle of the sweep that started at
        ``stamp_ns`` (module doc, Time)."""
        return int(stamp_ns + self.scan_period_s * 0.5e9)

    def kiss_config(self) -> KISSConfig:
        """The KISS-ICP configuration object for these settings."""
        cfg = KISSConfig()
        cfg.data.max_range = self.max_range
        cfg.data.min_range = self.min_range
        cfg.data.deskew = self.deskew
        cfg.mapping.voxel_size = self.voxel_size
        cfg.mapping.max_points_per_voxel = self.max_points_per_voxel
        cfg.registration.convergence_criterion = self.convergence_criterion
        cfg.registration.max_num_iterations = self.max_num_iterations
        cfg.registration.max_num_threads = self.max_threads
        cfg.adaptive_threshold.initial_threshold = self.initial_threshold
        cfg.adaptive_threshold.min_motion_th = self.min_motion_th
        cfg.adaptive_threshold.fixed_threshold = self.fixed_threshold
        return cfg


@dataclass(frozen=True)
class OdometryResult:
    """One registered scan.

    ``pose_world`` (4, 4) world-from-sensor at ``stamp_ns`` (mid-sweep); ``ok`` False when
    the scan was rejected (``reason`` says why; the pose is then a constant-velocity
    prediction); an accepted scan may carry a warning in ``reason``. ``points_world``
    (N, 3): the scan's points for mapping, in the world frame (deskewed in-range points,
    then beyond-range points, which carve free space up to max range); empty when not ok.
    ``n_points`` points registered; ``ms`` wall time of :meth:`LidarOdometry.register`,
    ``icp_ms`` of the KISS-ICP calls alone (deskew, voxelise, align, local map update; not
    filtering, ground thinning or the fit check), ``icp_cpu_ms`` their thread CPU time (far
    below ``icp_ms``: the core was busy elsewhere); ``counts`` the input filter's tally.
    """

    pose_world: np.ndarray
    ok: bool
    reason: str | None
    n_points: int
    ms: float
    stamp_ns: int
    points_world: np.ndarray = field(repr=False)
    counts: FilterCounts | None = None
    icp_ms: float = 0.0
    icp_cpu_ms: float = 0.0

    @property
    def origin_world(self) -> np.ndarray:
        """(3,) the sensor's position in the world frame (the rays' origin)."""
        return self.pose_world[:3, 3].copy()


AttitudeSource = Callable[[int], "np.ndarray | None"]
"""Stamp (ns, the scans' clock) -> (3, 3) world-from-sensor rotation, or None if unknown."""


class LidarOdometry:
    """KISS-ICP odometry of one sensor; ``T_world_sensor_start`` (4, 4) is world-from-sensor
    at the first scan (from the mission's start pose and the sensor extrinsic); ``attitude``
    the optional rotation prior (module docstring)."""

    def __init__(self, config: OdometryConfig, T_world_sensor_start: np.ndarray,
                 attitude: AttitudeSource | None = None) -> None:
        self.config = config
        self.attitude = attitude
        self.n_rotation_priors = 0  # scans predicted with the attitude's rotation
        self.T_world_start = checked_pose(T_world_sensor_start)
        self._kiss = KissICP(config.kiss_config())
        self._last_stamp_ns: int | None = None
        self._delta_dt_ns: int | None = None  # the time KISS-ICP's last_delta spans
        self.n_rejected = 0
        self.last_inlier_fraction = 1.0
        self.last_icp_cpu_ms = 0.0  # CPU time of the KISS-ICP calls of the last accepted scan
        self._recent_fits: list[float] = []
        self._poor_fits_in_a_row = 0
        self._fit_tree: cKDTree | None = None
        self._fit_tree_age = 0
        self.n_registered = 0

    def reseeded(self, T_world_sensor_start: np.ndarray) -> LidarOdometry:
        """A fresh odometry with these settings and prior, starting at
        ``T_world_sensor_start`` (KISS-ICP lost: the scan watchdog's re-seed)."""
        return LidarOdometry(self.config, T_world_sensor_start, self.attitude)

    def close(self) -> None:
        """Nothing to release (the interface of :class:`OdometryProcess`)."""

    @property
    def pose_world(self) -> np.ndarray:
        """(4, 4) latest world-from-sensor estimate."""
        return self.T_world_start @ self._kiss.last_pose

    def register(self, scan: Scan) -> OdometryResult:
        """Register one scan (sensor frame, per-point times in s since ``scan.stamp_ns``)."""
        t0 = time.perf_counter()
        cfg = self.config
        stamp = cfg.mid_sweep_ns(scan.stamp_ns)
        clean, counts = filter_scan(scan.points, scan.times, cfg.min_range, cfg.max_range)
        kiss = self._kiss
        prediction = self._predict(stamp)
        if len(clean) < cfg.min_points:
            return self._reject(prediction, stamp, f"too few points ({len(clean)})", counts, t0)
        if self._last_stamp_ns is not None and stamp <= self._last_stamp_ns:
            return self._reject(kiss.last_pose, stamp, "scan older than the last", counts, t0)
        t_icp, c_icp = time.perf_counter(), time.thread_time()
        norm_t = np.clip(clean.times / cfg.scan_period_s, 0.0, 1.0)
        frame = kiss.preprocessor.preprocess(clean.points, norm_t,
                                             np.linalg.inv(kiss.last_pose) @ prediction)
        source, frame_down = kiss.voxelize(frame)
        if self.config.dense_source:
            source = frame_down
        icp_ms, icp_cpu = _ms(t_icp), time.thread_time() - c_icp
        source, n_structure = self._thin_horizontal(source, prediction)
        t_icp, c_icp = time.perf_counter(), time.thread_time()
        sigma = kiss.adaptive_threshold.get_threshold()
        new_pose = kiss.registration.align_points_to_map(
            points=source,
            voxel_map=kiss.local_map,
            initial_guess=prediction,
            max_correspondance_distance=3 * sigma,
            kernel=sigma,
        )
        new_pose = np.asarray(new_pose, np.float64)
        icp_ms, icp_cpu = icp_ms + _ms(t_icp), icp_cpu + time.thread_time() - c_icp
        reason = self._implausible(new_pose, stamp)
        note = None
        if reason is None:
            reason = self._poor_fit(source[:n_structure], new_pose)
            if reason is not None:
                self._poor_fits_in_a_row += 1
                if self._poor_fits_in_a_row > cfg.max_poor_fits:
                    note, reason = f"accepted after {cfg.max_poor_fits} poor fits: {reason}", None
            if reason is None:
                self._poor_fits_in_a_row = 0
                self._recent_fits = (self._recent_fits + [self.last_inlier_fraction])[-20:]
        if reason is not None:
            return self._reject(prediction, stamp, reason, counts, t0)
        t_icp, c_icp = time.perf_counter(), time.thread_time()
        kiss.adaptive_threshold.update_model_deviation(np.linalg.inv(prediction) @ new_pose)
        kiss.local_map.update(frame_down, new_pose)
        kiss.last_delta = np.linalg.inv(kiss.last_pose) @ new_pose
        kiss.last_pose = new_pose
        icp_ms += _ms(t_icp)
        self.last_icp_cpu_ms = (icp_cpu + time.thread_time() - c_icp) * 1e3
        if self._last_stamp_ns is not None:
            self._delta_dt_ns = stamp - self._last_stamp_ns
        self._last_stamp_ns = stamp
        self.n_registered += 1
        pose_world = self.T_world_start @ new_pose
        mapped = np.vstack([frame, clean.beyond]) if len(clean.beyond) else frame
        points_world = mapped @ pose_world[:3, :3].T + pose_world[:3, 3]
        return OdometryResult(
            pose_world=pose_world,
            ok=True,
            reason=note,
            n_points=int(source.shape[0]),
            ms=_ms(t0),
            stamp_ns=stamp,
            points_world=points_world,
            counts=counts,
            icp_ms=icp_ms,
            icp_cpu_ms=self.last_icp_cpu_ms,
        )

    def _predict(self, stamp: int) -> np.ndarray:
        """The pose (odometry frame) predicted at ``stamp`` ns: constant velocity, with the
        rotation from the attitude prior when it knows both mid-sweep stamps."""
        kiss = self._kiss
        prediction = kiss.last_pose @ self._cv_delta(stamp)
        if self.attitude is None or self._last_stamp_ns is None or stamp <= self._last_stamp_ns:
            return prediction
        r0, r1 = self.attitude(self._last_stamp_ns), self.attitude(stamp)
        if r0 is None or r1 is None:
            return prediction
        turn = r0.T @ r1
        angle = float(np.arccos(np.clip((np.trace(turn) - 1.0) / 2.0, -1.0, 1.0)))
        if angle > self.config.max_turn_rate * (stamp - self._last_stamp_ns) * 1e-9:
            # not a turn the vehicle can make: the estimator reset or realigned its attitude
            # (GPS-denied, an EKF fusing our own yaw steps it), so keep constant velocity
            return prediction
        prediction[:3, :3] = kiss.last_pose[:3, :3] @ turn
        self.n_rotation_priors += 1
        return prediction

    def _cv_delta(self, stamp: int) -> np.ndarray:
        """KISS-ICP's constant-velocity step (odometry frame), scaled to the time since the
        last pose when that differs from the step's own (a scan skipped or lost: two
        periods; at most 5x)."""
        delta = self._kiss.last_delta
        if self._delta_dt_ns is None or self._last_stamp_ns is None:
            return delta
        ratio = min((stamp - self._last_stamp_ns) / self._delta_dt_ns, 5.0)
        if abs(ratio - 1.0) < 0.05 or ratio <= 0.0:
            return delta
        out = np.eye(4)
        out[:3, :3] = Rotation.from_rotvec(
            Rotation.from_matrix(delta[:3, :3]).as_rotvec() * ratio).as_matrix()
        out[:3, 3] = delta[:3, 3] * ratio
        return out

    def _thin_horizontal(
        self, source: np.ndarray, prediction: np.ndarray
    ) -> tuple[np.ndarray, int]:
        """Thin points on horizontal surfaces (ground, floors) to one per
        ``horizontal_thinning`` metre square cell. Point-to-point ICP on a densely sampled
        flat ground resists sliding along it and, with ground points outnumbering trunks
        5:1, freezes the horizontal estimate; a few ground points still pin height, roll and
        pitch. Returns the thinned points, non-horizontal ("structure") points first, and
        their count. A point is on a horizontal surface when the points of its ``_FLAT_CELL``
        square cell (gravity-aligned with the predicted attitude) span less than
        ``_FLAT_SPREAD`` m vertically."""
        cell = self.config.horizontal_thinning
        if cell <= 0 or source.shape[0] < 10:
            return source, source.shape[0]
        q = source @ (self.T_world_start @ prediction)[:3, :3].T
        flat = _cell_spread(q, _FLAT_CELL) < _FLAT_SPREAD
        ij = np.floor(q[flat, :2] / cell).astype(np.int64)
        _, pick = np.unique(ij[:, 0] * 2_000_003 + ij[:, 1], return_index=True)
        n_structure = int((~flat).sum())
        if n_structure < 30:  # too little structure: let the fit check use everything
            n_structure = n_structure + pick.size
        return np.vstack([source[~flat], source[flat][pick]]), n_structure

    def _poor_fit(self, source: np.ndarray, pose_odom: np.ndarray) -> str | None:
        """The fit check on (up to 400) structure points (ground matches everywhere, so it
        is left out); see :class:`OdometryConfig`."""
        cfg = self.config
        if cfg.min_inlier_fraction <= 0 or self._kiss.local_map.empty():
            return None
        sub = source[:: max(1, source.shape[0] // 400)]
        pts = sub @ pose_odom[:3, :3].T + pose_odom[:3, 3]
        if self._fit_tree is None or self._fit_tree_age >= _FIT_TREE_REBUILD:
            self._fit_tree = cKDTree(self._kiss.local_map.point_cloud())
            self._fit_tree_age = 0
        self._fit_tree_age += 1
        tree = self._fit_tree
        dist, _ = tree.query(pts, distance_upper_bound=cfg.inlier_distance)
        frac = float(np.mean(np.isfinite(dist)))
        self.last_inlier_fraction = frac
        floor = cfg.min_inlier_fraction
        if self._recent_fits:
            floor = max(floor, cfg.relative_inlier_fraction * float(np.median(self._recent_fits)))
        if frac < floor:
            return f"poor fit: {frac:.2f} of points near the local map (< {floor:.2f})"
        return None

    def _implausible(self, new_pose: np.ndarray, stamp: int) -> str | None:
        if not np.all(np.isfinite(new_pose)):
            return "registration failed (non-finite pose)"
        if self._last_stamp_ns is None:
            return None
        dt = max((stamp - self._last_stamp_ns) * 1e-9, 1e-3)
        delta = np.linalg.inv(self._kiss.last_pose) @ new_pose
        speed = float(np.linalg.norm(delta[:3, 3])) / dt
        cos = np.clip((np.trace(delta[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
        turn = float(np.arccos(cos)) / dt
        if speed > self.config.max_speed:
            return f"jump: {speed:.1f} m/s > {self.config.max_speed} m/s"
        if turn > self.config.max_turn_rate:
            return f"jump: {turn:.2f} rad/s > {self.config.max_turn_rate} rad/s"
        return None

    def _reject(
        self, pose_odom: np.ndarray, stamp: int, reason: str, counts: FilterCounts, t0: float
    ) -> OdometryResult:
        """Dead-reckon with the constant-velocity model; KISS-ICP's map stays untouched."""
        kiss = self._kiss
        if self._last_stamp_ns is not None and stamp > self._last_stamp_ns:
            kiss.last_pose = pose_odom
            self._last_stamp_ns = stamp
        self.n_rejected += 1
        return OdometryResult(
            pose_world=self.T_world_start @ kiss.last_pose,
            ok=False,
            reason=reason,
            n_points=0,
            ms=_ms(t0),
            stamp_ns=stamp,
            points_world=np.zeros((0, 3)),
            counts=counts,
        )


def _cell_spread(q: np.ndarray, cell: float) -> np.ndarray:
    """(N,) vertical extent (m) of the points sharing each point's ``cell`` x-y square."""
    ij = np.floor(q[:, :2] / cell).astype(np.int64)
    _, inv = np.unique(ij[:, 0] * 2_000_003 + ij[:, 1], return_inverse=True)
    zmax = np.full(inv.max() + 1, -np.inf)
    zmin = np.full(inv.max() + 1, np.inf)
    np.maximum.at(zmax, inv, q[:, 2])
    np.minimum.at(zmin, inv, q[:, 2])
    return (zmax - zmin)[inv]


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1e3
