"""Speed of one predict + update of the pose UKF: raptor (compiled and numpy paths) vs filterpy's
UnscentedKalmanFilter on the same measurement model (Euler-angle 12-D state), 1 and 10 objects.

Run: .venv/bin/python benchmarks/bench_filter_speed.py [--steps N]
Prints a markdown table (median and p90 microseconds per predict + update and object).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from raptor.camera import Camera
from raptor.filter import PoseUKF, UKFConfig
from raptor.filter.init import upright_quaternion
from raptor.geometry import (
    box_mean,
    box_residual,
    matrix_from_quat,
    min_area_rect,
    quat_from_rotvec,
    quat_multiply,
    transform_points,
)
from raptor.objects import builtin_classes


def _camera() -> Camera:
    return Camera.from_intrinsics(600.0, 600.0, 319.5, 239.5, 640, 480, dist=[0.02, -0.01, 0, 0, 0])


def _true_box(obj, cam: Camera, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    return min_area_rect(cam.project(transform_points(p, q, obj.points)))


def _view(obj, upright: bool) -> np.ndarray:
    """Orientation the timed objects are seen in (before a random 0.3 rad perturbation):
    upright (the class's up axis along camera -y, as the drone scenario sees a quadrotor) or the
    identity (a quadrotor then shows its near-round top: the box angle is ill-conditioned and the
    progressive update runs several steps a frame)."""
    return upright_quaternion(obj) if upright else np.array([0.0, 0.0, 0.0, 1.0])


def _time_raptor(
    obj,
    cam: Camera,
    n_objects: int,
    steps: int,
    backend: str,
    ego: bool = False,
    upright: bool = True,
) -> np.ndarray:
    """Per-object seconds of predict + update (with ``ego``: + ``transform_frame`` with a small
    camera motion + ``update_upright``, what the runner does per frame with camera poses)."""
    rng = np.random.default_rng(0)
    filters, boxes = [], []
    q_view = _view(obj, upright)
    for i in range(n_objects):
        # same depth and a similar view for every object, so 10 objects do 10x the same work
        p = np.array([0.1 * (i % 5) - 0.2, 0.1 * (i // 5) - 0.05, 3.0])
        q = quat_multiply(quat_from_rotvec(rng.normal(size=3) * 0.3), q_view)
        filters.append(
            PoseUKF.from_pose(
                obj, cam, p, q, config=UKFConfig(backend=backend), pos_std=0.05, rot_std=0.05
            )
        )  # type: ignore[arg-type]
        boxes.append(_true_box(obj, cam, p, q))
    noise = rng.normal(size=(steps, n_objects, 5)) * [1.5, 1.5, 2.0, 2.0, 0.02]
    # a camera step and its inverse, alternating: the state stays near the box's pose
    R1 = matrix_from_quat(quat_from_rotvec(np.array([0.0, 0.003, 0.001])))
    t1 = np.array([0.002, 0.0, -0.001])
    steps_ego = ((R1, t1), (R1.T, -R1.T @ t1))
    up = np.array([0.0, -1.0, 0.0])
    out = np.empty(steps)
    for k in range(steps):
        Rk, tk = steps_ego[k % 2]
        t0 = time.perf_counter()
        for i, f in enumerate(filters):
            f.predict(1 / 30)
            if ego:
                f.transform_frame(Rk, tk)
                f.update_upright(up, 0.3)
            f.update(boxes[i] + noise[k, i])
        out[k] = (time.perf_counter() - t0) / n_objects
    return out


def _euler_to_quat(e: np.ndarray) -> np.ndarray:
    """Extrinsic xyz Euler angles (..., 3) -> quaternion xyzw."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("xyz", e).as_quat()


def _time_filterpy(obj, cam: Camera, steps: int) -> np.ndarray:
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    pts = obj.points

    def fx(x: np.ndarray, dt: float) -> np.ndarray:
        out = x.copy()
        out[0:3] += x[3:6] * dt
        out[6:9] += x[9:12] * dt
        return out

    def hx(x: np.ndarray) -> np.ndarray:
        q = _euler_to_quat(x[6:9])
        return min_area_rect(cam.project(transform_points(x[0:3], q, pts)))

    sp = MerweScaledSigmaPoints(12, alpha=1.0, beta=2.0, kappa=0.0)
    ukf = UnscentedKalmanFilter(
        dim_x=12, dim_z=5, dt=1 / 30, fx=fx, hx=hx, points=sp,
        z_mean_fn=lambda Z, w: box_mean(np.asarray(Z), np.asarray(w)),
        residual_z=lambda a, b: box_residual(a, b),
    )  # fmt: skip
    rng = np.random.default_rng(0)
    q = quat_multiply(quat_from_rotvec(rng.normal(size=3) * 0.3), _view(obj, True))
    from scipy.spatial.transform import Rotation

    e = Rotation.from_quat(q).as_euler("xyz")
    p = np.array([-0.2, -0.05, 3.0])
    ukf.x = np.r_[p, np.zeros(3), e, np.zeros(3)]
    ukf.P = np.diag([0.05**2] * 3 + [0.1**2] * 3 + [0.05**2] * 3 + [0.1**2] * 3)
    ukf.Q = np.eye(12) * 1e-4
    ukf.R = np.diag(np.square(obj.noise.meas_std))
    z0 = _true_box(obj, cam, p, q)
    noise = rng.normal(size=(steps, 5)) * [1.5, 1.5, 2.0, 2.0, 0.02]
    out = np.empty(steps)
    for k in range(steps):
        t0 = time.perf_counter()
        ukf.predict()
        ukf.update(z0 + noise[k])
        out[k] = time.perf_counter() - t0
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--classes", default="quadrotor,camera")
    args = parser.parse_args()
    cam = _camera()
    classes = builtin_classes()
    rows = []
    for name in args.classes.split(","):
        obj = classes[name]
        # warm-up (compilation or cache load)
        _time_raptor(obj, cam, 1, 20, "numba")
        r1 = _time_raptor(obj, cam, 1, args.steps, "numba")
        r10 = _time_raptor(obj, cam, 10, max(args.steps // 10, 50), "numba")
        re = _time_raptor(obj, cam, 1, args.steps, "numba", ego=True)
        rt = _time_raptor(obj, cam, 1, args.steps, "numba", upright=False)
        rn = _time_raptor(obj, cam, 1, max(args.steps // 10, 50), "numpy")
        fp = _time_filterpy(obj, cam, max(args.steps // 10, 50))
        med = {
            k: float(np.median(v)) * 1e6
            for k, v in {"r1": r1, "r10": r10, "re": re, "rt": rt, "rn": rn, "fp": fp}.items()
        }
        p90 = {
            k: float(np.percentile(v, 90)) * 1e6
            for k, v in {"r1": r1, "r10": r10, "re": re, "rt": rt, "rn": rn, "fp": fp}.items()
        }
        rows.append((name, len(obj.points), med, p90))
    print(
        "| class (points) | raptor numba, 1 object | raptor numba, 10 objects (per object) | "
        "raptor numba + ego step (transform_frame + upright) | raptor numba, 1 object, "
        "identity view | raptor numpy path | filterpy UKF (Euler) | filterpy / raptor |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, n, med, p90 in rows:
        print(
            f"| {name} ({n}) | {med['r1']:.1f} (p90 {p90['r1']:.1f}) | {med['r10']:.1f} "
            f"(x{med['r10'] * 10 / med['r1']:.1f} for 10) | {med['re']:.1f} (p90 {p90['re']:.1f}) "
            f"| {med['rt']:.1f} (p90 {p90['rt']:.1f}) | {med['rn']:.0f} | {med['fp']:.0f} | "
            f"{med['fp'] / med['r1']:.0f}x |"
        )
    print(
        "\nmedian microseconds per predict + update and object (p90 in brackets); objects seen "
        "upright (class up axis along camera -y) unless 'identity view'"
    )


if __name__ == "__main__":
    main()
