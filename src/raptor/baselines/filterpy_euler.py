"""filterpy baseline: an ``UnscentedKalmanFilter`` with an Euler-angle state, written the way a
typical Python user would write it.

State (12,): ``[p (3,), v (3,), euler (3,), euler_rate (3,)]`` with ``euler`` the extrinsic
``"xyz"`` angles of ``R_cam_obj`` (scipy convention), constant velocity on both halves, and the
same continuous white-noise process noise, measurement noise and initialisation as raptor's
filter. The measurement is the same model: the class's points projected with distortion and
``cv2.minAreaRect`` around them, called once per sigma point.

What makes it "typical" (and what raptor does differently):

* Euler angles are added and averaged like any other state component (gimbal lock possible).
* Only with ``FilterpyConfig(naive_box_residual=True)``: boxes compared in OpenCV's
  ``minAreaRect`` convention (angle in (0, 90] deg, the measured box converted to it), with the
  angle residual wrapped naively to [-pi, pi): when the prediction and the measurement fall on
  different sides of the convention's 0/90 deg switch, the residual jumps by a quarter turn with
  w and h swapped (this is what gave the ~90 deg drone errors of earlier runs: a near-square
  drone box is turned by a quarter turn). By default the residual and the measurement mean are
  raptor's (the issue's "same measurement").
* No gate: every box updates the filter (outliers included).

For a fair comparison it gets the same life cycle as raptor's runner: it starts from init.csv
when the sequence has one (else from the first box, via :func:`raptor.filter.init_pose_from_box`),
is dropped after ``lost_after_s`` without boxes and restarted from the next box. If filterpy
fails (a covariance that is not positive definite), the filter is restarted from the current box
and the failure is counted.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from raptor.baselines._common import BaselineResult, pose_table
from raptor.camera import Camera
from raptor.errors import require
from raptor.filter import init_pose_from_box
from raptor.geometry import box_mean, box_residual
from raptor.io import BoxTable, Sequence
from raptor.objects import ObjectClass


@dataclass(frozen=True)
class FilterpyConfig:
    """Settings of the filterpy baseline.

    Attributes:
        alpha, beta, kappa: Merwe scaled sigma points (kappa None: ``3 - n``, as filterpy's
            documentation suggests).
        lost_after_s: drop an object after this long without a box (as raptor's runner).
        use_init: start from init.csv when the sequence has one.
        naive_box_residual: compare boxes in ``cv2.minAreaRect``'s convention with a plain
            2-pi wrap of the angle and a plain weighted-sum measurement mean (the quarter-turn
            jump described in the module docstring; it turns a near-square drone box by 90 deg).
            False (default): the same measurement residual and mean as raptor
            (``geometry.box_residual``, ``geometry.box_mean``), as the issue's "same measurement"
            asks, so the comparison isolates the Euler state, the sigma points and the gate.
    """

    alpha: float = 0.1
    beta: float = 2.0
    kappa: float | None = None
    lost_after_s: float = 1.0
    use_init: bool = True
    naive_box_residual: bool = False


def cv_box(box: np.ndarray) -> np.ndarray:
    """An angled box ``(5,)`` in ``cv2.minAreaRect``'s convention: angle in (0, pi/2]."""
    cx, cy, w, h, a = (float(v) for v in box)
    k = math.floor(a / (math.pi / 2))  # quarter turns to bring a into [0, pi/2)
    a -= k * math.pi / 2
    if k % 2:
        w, h = h, w
    if a <= 0.0:  # a == 0 -> pi/2 (OpenCV returns 90 deg rather than 0)
        a += math.pi / 2
        w, h = h, w
    return np.array([cx, cy, w, h, a])


def _residual_z(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    y = a - b
    y[4] = (y[4] + math.pi) % (2 * math.pi) - math.pi
    return y


class EulerUKF:
    """One object's filterpy UKF (see the module docstring)."""

    def __init__(
        self,
        obj: ObjectClass,
        camera: Camera,
        p_cam_obj: np.ndarray,
        q_cam_obj: np.ndarray,
        config: FilterpyConfig = FilterpyConfig(),
    ) -> None:
        kalman: Any = require("filterpy.kalman", "dev", "the filterpy baseline")

        self.obj = obj
        self.camera = camera
        self.points = np.asarray(obj.points, dtype=np.float64)
        n = 12
        kappa = 3.0 - n if config.kappa is None else config.kappa
        sp = kalman.MerweScaledSigmaPoints(n, alpha=config.alpha, beta=config.beta, kappa=kappa)
        self.ukf: Any = kalman.UnscentedKalmanFilter(
            dim_x=n, dim_z=5, dt=1.0 / 30.0, hx=self.hx, fx=self.fx, points=sp,
            **(
                {"residual_z": _residual_z}
                if config.naive_box_residual
                else {
                    "residual_z": lambda a, b: box_residual(a, b),
                    "z_mean_fn": lambda Z, w: box_mean(np.asarray(Z), np.asarray(w)),
                }
            ),
        )
        nz = obj.noise
        x = np.zeros(n)
        x[0:3] = p_cam_obj
        x[6:9] = Rotation.from_quat(np.asarray(q_cam_obj, dtype=float)).as_euler("xyz")
        self.ukf.x = x
        self.ukf.P = np.diag(
            [nz.init_pos_std**2] * 3 + [nz.init_vel_std**2] * 3
            + [nz.init_rot_std**2] * 3 + [nz.init_angvel_std**2] * 3
        )
        self.ukf.R = np.diag(np.asarray(nz.meas_std, dtype=float) ** 2)
        self._qa = nz.accel_std**2
        self._qw = nz.ang_accel_std**2

    @staticmethod
    def fx(x: np.ndarray, dt: float) -> np.ndarray:
        out = x.copy()
        out[0:3] += x[3:6] * dt
        out[6:9] += x[9:12] * dt
        return out

    def hx(self, x: np.ndarray) -> np.ndarray:
        R = Rotation.from_euler("xyz", x[6:9]).as_matrix()
        pts = self.points @ R.T + x[0:3]
        uv = self.camera.project(pts).astype(np.float32)
        (cx, cy), (w, h), a = cv2.minAreaRect(uv)
        return np.array([cx, cy, w, h, math.radians(a)])

    def _Q(self, dt: float) -> np.ndarray:
        Q = np.zeros((12, 12))
        for off, q in ((0, self._qa), (6, self._qw)):
            i3 = np.eye(3)
            Q[off:off + 3, off:off + 3] = q * dt**3 / 3 * i3
            Q[off:off + 3, off + 3:off + 6] = q * dt**2 / 2 * i3
            Q[off + 3:off + 6, off:off + 3] = q * dt**2 / 2 * i3
            Q[off + 3:off + 6, off + 3:off + 6] = q * dt * i3
        return Q

    def predict(self, dt: float) -> None:
        self.ukf.Q = self._Q(dt)
        self.ukf.predict(dt=dt)

    def update(self, box: np.ndarray) -> None:
        self.ukf.update(cv_box(np.asarray(box, dtype=float)))

    @property
    def position(self) -> np.ndarray:
        return np.array(self.ukf.x[0:3])

    @property
    def quaternion(self) -> np.ndarray:
        return np.asarray(Rotation.from_euler("xyz", self.ukf.x[6:9]).as_quat())


def _start_from_init(sequence: Sequence, init_rows: dict[int, int],
                     filters: dict[int, EulerUKF | None], frame: int,
                     config: FilterpyConfig) -> list[int]:
    """Start a filter for each object whose init.csv frame has come; returns their ids."""
    started: list[int] = []
    if sequence.init is None:
        return started
    for oid, i in init_rows.items():
        if oid not in filters and int(sequence.init.frame[i]) <= frame:
            obj = sequence.classes[str(sequence.init.class_name[i])]
            q_init = sequence.init.quat_xyzw[i]
            filters[oid] = EulerUKF(  # init.csv is in the user frame, the filter about the centre
                obj, sequence.camera, obj.to_centre(sequence.init.position[i], q_init), q_init,
                config,
            )
            started.append(oid)
    return started


def track_filterpy(
    sequence: Sequence,
    boxes: BoxTable | None = None,
    config: FilterpyConfig = FilterpyConfig(),
) -> BaselineResult:
    """Run one :class:`EulerUKF` per object over ``sequence`` (or ``boxes``)."""
    if boxes is None:
        boxes = sequence.boxes
    by_frame: dict[int, list[int]] = {}
    if boxes is not None:
        for i, f in enumerate(boxes.frame.tolist()):
            by_frame.setdefault(int(f), []).append(i)
    init_rows: dict[int, int] = {}
    if config.use_init and sequence.init is not None:
        for i, oid in enumerate(sequence.init.object_id.tolist()):
            init_rows.setdefault(int(oid), i)
    filters: dict[int, EulerUKF | None] = {}
    t_filter: dict[int, float] = {}
    t_seen: dict[int, float] = {}
    rows = []
    times: list[float] = []
    failures = 0
    cam = sequence.camera
    for f, t in zip(sequence.frames.frame.tolist(), sequence.frames.timestamp.tolist(),
                    strict=True):
        for oid in _start_from_init(sequence, init_rows, filters, f, config):
            t_filter[oid] = t_seen[oid] = t
        meas = {}
        if boxes is not None:
            for i in by_frame.get(int(f), []):
                meas[int(boxes.object_id[i])] = i
        for oid in sorted(set(filters) | set(meas)):
            i_box = meas.get(oid)
            if oid in init_rows and oid not in filters:
                continue  # before its init frame
            t0 = time.perf_counter()
            kf = filters.get(oid)
            status = "predicted"
            if kf is not None and t - t_seen[oid] > config.lost_after_s:
                kf = filters[oid] = None
            if kf is None:
                if i_box is None or boxes is None:
                    continue
                obj = sequence.classes[str(boxes.class_name[i_box])]
                p0, q0 = init_pose_from_box(obj, cam, boxes.box[i_box])
                kf = filters[oid] = EulerUKF(obj, cam, p0, q0, config)
                t_filter[oid] = t_seen[oid] = t
                status = "tracking"
            else:
                try:
                    dt = t - t_filter[oid]
                    if dt > 0:
                        kf.predict(dt)
                    t_filter[oid] = t
                    if i_box is not None and boxes is not None:
                        kf.update(boxes.box[i_box])
                        t_seen[oid] = t
                        status = "tracking"
                except (np.linalg.LinAlgError, ValueError):
                    failures += 1
                    filters[oid] = None
                    if i_box is None or boxes is None:
                        continue
                    p0, q0 = init_pose_from_box(kf.obj, cam, boxes.box[i_box])
                    kf = filters[oid] = EulerUKF(kf.obj, cam, p0, q0, config)
                    t_filter[oid] = t_seen[oid] = t
                    status = "tracking"
            times.append(time.perf_counter() - t0)
            p, q = kf.position, kf.quaternion
            if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
                failures += 1
                filters[oid] = None
                continue
            p = kf.obj.from_centre(p, q)  # the output in the class's user frame
            rows.append((int(f), float(t), oid, kf.obj.name, p, q, status))
    return BaselineResult(pose_table(rows), np.array(times), failures)
