"""Filter core: sigma points, quaternion mean, kernels vs numpy/OpenCV, dynamics, gating."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from _filter_sim import boxes_of, camera
from raptor.filter import (
    FadingConfig,
    GateStatus,
    PoseUKF,
    UKFConfig,
    get_dynamics,
    manifold,
    register_dynamics,
    upright_quaternion,
    white_noise_q,
)
from raptor.filter import kernels as K
from raptor.geometry import (
    box_residual,
    matrix_from_quat,
    min_area_rect,
    quat_from_rotvec,
    quat_multiply,
    quat_to_rotvec,
)
from raptor.objects import builtin_classes

CLASSES = builtin_classes()


def _random_spd(rng: np.random.Generator, n: int = 12) -> np.ndarray:
    A = rng.normal(size=(n, n)) * 0.1
    return A @ A.T + 0.01 * np.eye(n)


def test_sigma_points_use_cholesky_columns_and_reconstruct_P() -> None:
    rng = np.random.default_rng(0)
    P = _random_spd(rng)
    assert np.max(np.abs(P - np.diag(np.diag(P)))) > 1e-3  # really non-diagonal
    x = np.zeros(13)
    x[6:10] = quat_from_rotvec(np.array([0.2, -0.1, 0.3]))
    gamma, wm, wc = manifold.scaled_ut_weights(12, 0.5, 2.0, 0.0)
    L = np.linalg.cholesky(P)
    X = manifold.sigma_points(x, L, gamma)
    xm, _ = manifold.state_mean_cov(X, wm, wc)
    # covariance from the sigma points with the mean weights (alpha-independent identity)
    D = manifold.boxminus(X, xm[None, :])
    P_rec = (D * wm[:, None]).T @ D
    np.testing.assert_allclose(P_rec, P, atol=1e-12)
    np.testing.assert_allclose(xm[6:10] * np.sign(xm[9]), x[6:10] * np.sign(x[9]), atol=1e-12)
    # the rows of L would not reconstruct P (the reference implementation's defect)
    Xr = manifold.sigma_points(x, L.T, gamma)
    Dr = manifold.boxminus(Xr, x[None, :])
    assert np.max(np.abs((Dr * wm[:, None]).T @ Dr - P)) > 1e-3
    # compiled sigma points agree
    Xk = np.empty((25, 13))
    K.sigma_points(x, L, gamma, Xk)
    np.testing.assert_allclose(Xk, X, atol=1e-12)


def test_quaternion_mean_is_intrinsic_not_componentwise() -> None:
    rng = np.random.default_rng(1)
    q0 = quat_from_rotvec(np.array([0.5, 1.0, -2.0]))
    rv = rng.normal(size=(40, 3)) * 0.3
    rv -= rv.mean(axis=0)  # zero-mean perturbations: the intrinsic mean is q0 to first order
    qs = quat_multiply(quat_from_rotvec(rv), q0[None, :])
    qs[::2] *= -1.0  # sign flips must not matter
    w = np.full(40, 1.0 / 40)
    qm = manifold.quat_mean(qs, w)
    # defining property of the Karcher mean: the weighted deviations sum to zero
    dev = quat_to_rotvec(quat_multiply(qs, np.array([-qm[0], -qm[1], -qm[2], qm[3]])[None, :]))
    np.testing.assert_allclose(w @ dev, 0.0, atol=1e-10)
    qk = np.empty(4)
    K.quat_mean(qs, w, qs[0], qk)
    assert abs(abs(qk @ qm) - 1.0) < 1e-12
    # component-wise averaging with the sign flips gives garbage
    naive = qs.mean(axis=0)
    assert np.linalg.norm(naive) < 0.5


def test_compiled_min_area_rect_matches_opencv() -> None:
    rng = np.random.default_rng(2)
    out = np.empty(5)
    for it in range(500):
        n = int(rng.integers(3, 40))
        pts = rng.normal(size=(n, 2)) * rng.uniform(1, 150) + rng.uniform(0, 600, 2)
        if it % 4 == 0:
            pts = np.round(pts / 10.0) * 10.0  # duplicates and collinear points
        K.min_area_rect(np.ascontiguousarray(pts), out)
        _, (w, h), _ = cv2.minAreaRect(pts.astype(np.float32))
        assert out[2] * out[3] == pytest.approx(w * h, rel=1e-4, abs=1e-2)
        ref = min_area_rect(pts)
        assert out[2] * out[3] == pytest.approx(ref[2] * ref[3], rel=1e-9, abs=1e-9)
        # the box encloses every point (a rectangle of minimal area that misses points is wrong)
        c, s_ = np.cos(out[4]), np.sin(out[4])
        d = pts - out[:2]
        assert np.all(np.abs(d @ [c, s_]) <= out[2] / 2 + 1e-6)
        assert np.all(np.abs(d @ [-s_, c]) <= out[3] / 2 + 1e-6)


def test_compiled_box_residual_matches_geometry() -> None:
    rng = np.random.default_rng(3)
    r = np.empty(5)
    for _ in range(300):
        z = np.r_[rng.uniform(0, 600, 2), rng.uniform(5, 200, 2), rng.uniform(-10, 10)]
        zr = np.r_[rng.uniform(0, 600, 2), rng.uniform(5, 200, 2), rng.uniform(-10, 10)]
        K.box_residual(z, zr, r)
        np.testing.assert_allclose(r, box_residual(z, zr), atol=1e-9)


@pytest.mark.parametrize("name", ["quadrotor", "laptop", "camera"])
def test_compiled_filter_matches_numpy_reference(name: str) -> None:
    obj = CLASSES[name]
    cam = camera()
    q = quat_from_rotvec(np.array([0.3, 0.5, 0.2]))
    p = np.array([0.1, 0.05, 2.0])
    rng = np.random.default_rng(4)
    P = _random_spd(rng) * 0.05
    fk = PoseUKF(obj, cam, p, q, P, v=[0.1, 0, 0], w=[0, 0.2, 0], config=UKFConfig(backend="numba"))
    fn = PoseUKF(obj, cam, p, q, P, v=[0.1, 0, 0], w=[0, 0.2, 0], config=UKFConfig(backend="numpy"))
    for f in (fk, fn):
        f.predict(0.05)
    mk, mn = fk.predict_measurement(), fn.predict_measurement()
    np.testing.assert_allclose(box_residual(mk.z_hat, mn.z_hat), 0.0, atol=1e-8)
    np.testing.assert_allclose(mk.S, mn.S, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(mk.P_xz, mn.P_xz, rtol=1e-8, atol=1e-10)
    z = mk.z_hat + np.array([1.5, -1.0, 0.5, 0.5, 0.01])
    gk, gn = fk.update(z), fn.update(z)
    assert gk.status == gn.status and gk.d2 == pytest.approx(gn.d2, rel=1e-8)
    np.testing.assert_allclose(fk.state, fn.state, atol=1e-10)
    np.testing.assert_allclose(fk.covariance, fn.covariance, atol=1e-12)


def test_process_noise_is_the_exact_double_integrator() -> None:
    dt = 0.07
    Q = white_noise_q(dt, 2.0, 0.5)
    assert Q[0, 0] == pytest.approx(4.0 * dt**3 / 3)
    assert Q[0, 3] == pytest.approx(4.0 * dt**2 / 2)
    assert Q[3, 3] == pytest.approx(4.0 * dt)
    assert Q[6, 9] == pytest.approx(0.25 * dt**2 / 2)
    # exact discretisation: Q(2 dt) = F Q(dt) F^T + Q(dt) for the linear part
    F = np.eye(12)
    F[0:3, 3:6] = np.eye(3) * dt
    F[6:9, 9:12] = np.eye(3) * dt
    np.testing.assert_allclose(white_noise_q(2 * dt, 2.0, 0.5), F @ Q @ F.T + Q, atol=1e-15)


@pytest.mark.parametrize("name", ["constant_velocity", "static", "heading", "quadrotor"])
def test_compiled_dynamics_match_numpy(name: str) -> None:
    rng = np.random.default_rng(5)
    X = np.zeros((7, 13))
    X[:, 0:6] = rng.normal(size=(7, 6))
    X[:, 6:10] = quat_from_rotvec(rng.normal(size=(7, 3)))
    X[:, 10:13] = rng.normal(size=(7, 3))
    model = get_dynamics(name)
    assert model.kernel_id is not None
    params = np.zeros(7)
    if name == "quadrotor":  # a tilted world up: the thrust-tilt acceleration acts
        up = np.array([0.1, -1.0, 0.2])
        model.up_cam = up  # type: ignore[attr-defined]
        params = model.kernel_params()  # type: ignore[attr-defined]
        X[:, 6:10] = quat_from_rotvec(0.3 * rng.normal(size=(7, 3)))  # near upright
        X[:, 6:10] = quat_multiply(  # body z near the world up
            X[:, 6:10], quat_from_rotvec(np.tile([np.pi / 2, 0.0, 0.0], (7, 1)))
        )
        assert np.max(np.abs(model.acceleration(X))) > 0.5  # type: ignore[attr-defined]
    out = np.empty_like(X)
    K.propagate(X, 0.1, model.kernel_id, out, params)
    ref = model.propagate(X, 0.1)
    np.testing.assert_allclose(out[:, 0:6], ref[:, 0:6], atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(out[:, 6:10] * ref[:, 6:10], axis=1)), 1.0, atol=1e-12)


def test_registry_accepts_custom_model_and_rejects_unknown() -> None:
    class Drift:
        name = "drift_x"
        kernel_id = None

        def propagate(self, X: np.ndarray, dt: float) -> np.ndarray:
            out = X.copy()
            out[:, 0] += 0.5 * dt
            return out

        def process_noise(self, x: np.ndarray, dt: float, a: float, w: float) -> np.ndarray:
            return white_noise_q(dt, a, w)

    register_dynamics("drift_x", Drift)
    f = PoseUKF.from_pose(
        CLASSES["camera"], camera(), [0, 0, 1.0], [0, 0, 0, 1.0], dynamics=get_dynamics("drift_x")
    )
    f.predict(1.0)
    assert f.position[0] == pytest.approx(0.5)
    with pytest.raises(KeyError, match="unknown dynamics"):
        get_dynamics("no_such_model")


def test_gate_rejects_outlier_accepts_inlier_and_does_not_update() -> None:
    obj = CLASSES["camera"]
    cam = camera()
    p, q = np.array([0.05, 0.02, 0.8]), quat_from_rotvec(np.array([0.4, 0.3, 0.1]))
    f = PoseUKF.from_pose(obj, cam, p, q, pos_std=0.005, rot_std=0.02)
    z = boxes_of(obj, cam, p[None], q[None])[0]
    before = f.state
    g_out = f.update(z + np.array([20.0, 0, 0, 0, 0]))
    assert g_out.status is GateStatus.REJECTED_OUTLIER and not g_out.updated
    assert g_out.d2 > g_out.threshold == pytest.approx(20.515, rel=1e-4)
    np.testing.assert_array_equal(f.state, before)
    g_in = f.update(z + np.array([1.0, -1.0, 0.5, 0, 0]))
    assert g_in.status is GateStatus.ACCEPTED and g_in.updated
    assert g_in.d2 < g_in.threshold
    g_bad = f.gate(np.array([np.nan, 1, 1, 1, 0]))
    assert g_bad.status is GateStatus.REJECTED_INVALID


def test_equivalent_box_representations_give_identical_estimates() -> None:
    obj = CLASSES["laptop"]
    cam = camera()
    p, q = np.array([0.05, 0.02, 1.0]), quat_from_rotvec(np.array([0.4, 0.3, 0.1]))
    z = boxes_of(obj, cam, p[None], q[None])[0] + np.array([1.0, -0.5, 1.0, -1.0, 0.01])
    cx, cy, w, h, a = z
    reps = [z, np.array([cx, cy, h, w, a + np.pi / 2]), np.array([cx, cy, w, h, a + np.pi]),
            np.array([cx, cy, h, w, a - np.pi / 2 + 4 * np.pi])]  # fmt: skip
    states = []
    for zr in reps:
        f = PoseUKF.from_pose(obj, cam, p + 0.01, q, pos_std=0.03, rot_std=0.05)
        f.predict(0.03)
        f.update(zr)
        states.append(f.state)
    for s in states[1:]:
        np.testing.assert_allclose(s, states[0], atol=1e-12)


def test_edge_z_flags_box_near_the_border() -> None:
    obj = CLASSES["camera"]
    cam = camera()
    q = quat_from_rotvec(np.array([0.1, 0.2, 0.0]))
    centre = PoseUKF.from_pose(obj, cam, [0.0, 0.0, 1.0], q, pos_std=0.01, rot_std=0.02)
    edge = PoseUKF.from_pose(obj, cam, [0.48, 0.0, 1.0], q, pos_std=0.01, rot_std=0.02)
    zc = centre.predict_measurement().z_hat
    ze = edge.predict_measurement().z_hat
    assert centre.gate(zc).status is GateStatus.ACCEPTED
    g = edge.gate(ze)
    assert g.status is GateStatus.NEAR_EDGE and g.edge_z[2] < 2.33 < g.edge_z[0]


def test_transform_frame_round_trip_and_congruence() -> None:
    from raptor.filter import PoseUKF
    from raptor.geometry import quat_from_rotvec as qrv

    obj = CLASSES["camera"]
    rng = np.random.default_rng(3)
    A = rng.normal(size=(12, 12))
    P = A @ A.T * 1e-3 + np.eye(12) * 1e-4
    f = PoseUKF(obj, camera(), [0.1, -0.05, 0.8], qrv(np.array([0.2, -0.4, 0.1])), P,
                v=[0.1, 0.0, -0.2], w=[0.0, 0.3, 0.1])
    x0, P0 = f.state, f.covariance
    R = matrix_from_quat(qrv(np.array([0.3, 0.5, -0.2])))
    t = np.array([0.2, -0.1, 0.05])
    f.transform_frame(R, t)
    assert np.allclose(f.position, R @ x0[0:3] + t)
    assert np.allclose(f.velocity, R @ x0[3:6])
    assert np.allclose(np.linalg.eigvalsh(f.covariance), np.linalg.eigvalsh(P0))
    f.transform_frame(R.T, -R.T @ t)  # and back
    assert np.allclose(f.state[0:6], x0[0:6]) and np.allclose(f.state[10:13], x0[10:13])
    assert abs(abs(float(f.quaternion @ x0[6:10])) - 1.0) < 1e-12
    assert np.allclose(f.covariance, P0, atol=1e-14)


def test_robust_update_limits_an_in_gate_outlier() -> None:
    from raptor.filter import GateConfig, PoseUKF, UKFConfig

    obj = CLASSES["quadrotor"]
    cam = camera()
    p, q = np.array([0.0, 0.0, 3.0]), np.array([0.0, 0.0, 0.0, 1.0])
    z = boxes_of(obj, cam, p[None], q[None])[0]
    moves = []
    for rp in (None, 0.99):
        cfg = UKFConfig(gate=GateConfig(robust_probability=rp))
        f = PoseUKF.from_pose(obj, cam, p, q, config=cfg, pos_std=0.02, rot_std=0.05)
        S = f.predict_measurement().S
        # a box whose d2 is about 18: inside the 0.999 gate (20.5), beyond the 0.99 level (15.1)
        dz = np.zeros(5)
        dz[0] = math.sqrt(18.0 * S[0, 0])
        g = f.update(z + dz)
        assert g.updated and 15.1 < g.d2 < 20.5
        moves.append(float(np.linalg.norm(f.position - p)))
    assert moves[1] < 0.9 * moves[0]


def test_upright_prior_tilts_toward_up_and_keeps_yaw() -> None:
    from raptor.filter import PoseUKF
    from raptor.geometry import quat_from_rotvec as qrv

    obj = CLASSES["camera"]  # up axis y
    cam = camera()
    q_up = upright_quaternion(obj)  # up -> camera -y
    q_tilt = quat_multiply(
        qrv(np.array([0.0, 0.0, 0.3])), quat_multiply(qrv(np.array([0.0, 0.5, 0.0])), q_up)
    )
    f = PoseUKF.from_pose(obj, cam, [0.0, 0.0, 1.0], q_tilt, rot_std=0.3)
    up = np.array([0.0, -1.0, 0.0])
    a = np.asarray(obj.up_axis)
    tilt0 = math.acos(float(matrix_from_quat(f.quaternion) @ a @ up))
    assert f.update_upright(up, 0.05)
    tilt1 = math.acos(float(np.clip(matrix_from_quat(f.quaternion) @ a @ up, -1, 1)))
    assert tilt1 < 0.2 * tilt0
    # the rotation about the (camera) up direction is not touched: the heading of the body x
    # axis projected on the horizontal plane stays where it was
    def heading(qq: np.ndarray) -> float:
        xb = matrix_from_quat(qq)[:, 0]
        return math.atan2(xb[2], xb[0])

    assert abs(heading(f.quaternion) - heading(q_tilt)) < 0.05


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_upright_plane_prior_moves_only_the_tilt_out_of_the_plane(backend: str) -> None:
    from raptor.filter import PoseUKF, UKFConfig
    from raptor.geometry import quat_from_rotvec as qrv

    obj = CLASSES["camera"]  # up axis y
    # up axis tipped out of the camera's y-z plane (a roll of 0.3 rad) and pitched by 0.6 rad
    q = quat_multiply(qrv(np.array([0.6, 0.0, 0.3])), upright_quaternion(obj))
    f = PoseUKF.from_pose(obj, camera(), [0.0, 0.0, 1.0], q, rot_std=0.3,
                          config=UKFConfig(backend=backend))
    a = np.asarray(obj.up_axis)
    n = np.array([1.0, 0.0, 0.0])
    u0 = matrix_from_quat(f.quaternion) @ a
    P0 = f.covariance[6:9, 6:9]
    assert f.update_upright_plane(n, 0.01)
    u1 = matrix_from_quat(f.quaternion) @ a
    assert abs(u1 @ n) < 0.1 * abs(u0 @ n)
    # the pitch within the plane is kept: the angle of u's projection on the y-z plane
    assert abs(math.atan2(u1[2], -u1[1]) - math.atan2(u0[2], -u0[1])) < 0.02
    # the covariance shrinks only along h = u x n (isotropic prior): about u and about u x h
    # (both leave n . u unchanged to first order) it keeps the prior variance
    h = np.cross(u0, n) / np.linalg.norm(np.cross(u0, n))
    P1 = f.covariance[6:9, 6:9]
    assert h @ P1 @ h < 0.05 * (h @ P0 @ h)
    for d in (u0, np.cross(u0, h)):
        assert d @ P1 @ d == pytest.approx(d @ P0 @ d, rel=1e-6)
    # a class without an up axis, or std = inf: no change
    g = PoseUKF.from_pose(CLASSES["camera"].__class__.from_size("box", (0.1, 0.1, 0.1)),
                          camera(), [0.0, 0.0, 1.0], q)
    assert not g.update_upright_plane(n, 0.01)
    assert not f.update_upright_plane(n, math.inf)


@pytest.mark.parametrize("cls", ["camera", "quadrotor"])
def test_compiled_transform_and_upright_match_numpy(cls: str) -> None:
    from raptor.filter import PoseUKF, UKFConfig
    from raptor.geometry import quat_from_rotvec as qrv

    obj = CLASSES[cls]  # an asymmetric class and a symmetric one (pinning after the update)
    rng = np.random.default_rng(8)
    A = rng.normal(size=(12, 12))
    P = A @ A.T * 1e-3 + np.eye(12) * 1e-4
    R = matrix_from_quat(qrv(np.array([0.3, 0.5, -0.2])))
    t = np.array([0.2, -0.1, 0.05])
    up = np.array([0.1, -1.0, 0.3])
    out = []
    for backend in ("numba", "numpy"):
        f = PoseUKF(obj, camera(), [0.1, -0.05, 0.8], qrv(np.array([0.2, -0.4, 0.1])), P,
                    v=[0.1, 0.0, -0.2], w=[0.0, 0.3, 0.1], config=UKFConfig(backend=backend))
        f.transform_frame(R, t)
        s1, c1 = f.state, f.covariance
        assert f.update_upright(up, 0.1)
        out.append((s1, c1, f.state, f.covariance))
    for a, b in zip(out[0], out[1], strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)


def test_reflected_tilt_mirrors_the_up_axis_and_keeps_the_rest() -> None:
    from raptor.filter import PoseUKF
    from raptor.geometry import quat_from_rotvec as qrv

    obj = CLASSES["quadrotor"]  # up = z
    q = quat_multiply(qrv(np.array([0.25, 0.0, 0.0])), upright_quaternion(obj))  # leans in y-z
    f = PoseUKF.from_pose(obj, camera(), [0.0, 0.0, 4.0], q, rot_std=0.1)
    n = np.array([0.0, 0.0, 1.0])  # line of sight
    twin = f.reflected_tilt(n)
    u = matrix_from_quat(f.quaternion) @ np.array([0.0, 0.0, 1.0])
    u2 = matrix_from_quat(twin.quaternion) @ np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(u2, u - 2 * (u @ n) * n, atol=1e-9)
    assert abs(u @ n) > 0.2  # a real lean toward the camera, mirrored away from it
    np.testing.assert_allclose(twin.position, f.position)
    assert np.allclose(np.linalg.eigvalsh(twin.covariance), np.linalg.eigvalsh(f.covariance))
    twin.predict(0.1)  # independent copies
    assert not np.allclose(twin.covariance, f.covariance)


def test_reflected_tilt_twin_leans_as_the_mirror_image_over_time() -> None:
    # the twin is the mirror image of the filter's whole attitude motion, not of one instant:
    # with the lean toward the camera growing, the twin's lean away from it grows (w' = -M w;
    # turning w by the reflection's rotation would keep the tilt rate, and the twin's lean would
    # run back through zero onto the filter's side)
    from raptor.filter import PoseUKF
    from raptor.geometry import quat_from_rotvec as qrv

    obj = CLASSES["quadrotor"]
    q = quat_multiply(qrv(np.array([0.25, 0.0, 0.0])), upright_quaternion(obj))
    P = np.eye(12) * 1e-4
    n = np.array([0.1, -0.05, 1.0])
    n /= np.linalg.norm(n)
    M = np.eye(3) - 2.0 * np.outer(n, n)
    f = PoseUKF(obj, camera(), [0.3, -0.2, 4.0], q, P, v=[0.2, 0.0, -0.5],
                w=[0.4, 0.1, -0.2], dynamics=get_dynamics("constant_velocity"))
    twin = f.reflected_tilt(n)
    ez = np.array([0.0, 0.0, 1.0])
    for _ in range(5):
        f.predict(0.1)
        twin.predict(0.1)
        u = matrix_from_quat(f.quaternion) @ ez
        u2 = matrix_from_quat(twin.quaternion) @ ez
        np.testing.assert_allclose(u2, M @ u, atol=1e-9)
    # the part of the rate about the line of sight (the roll the boxes see) is the filter's
    assert float(twin.state[10:13] @ n) == pytest.approx(float(f.state[10:13] @ n), abs=1e-9)


def test_shape_angle_gain_inflates_the_angle_variance_of_near_square_boxes() -> None:
    from raptor.filter import PoseUKF, UKFConfig

    obj = CLASSES["camera"]
    S44 = []
    for gain in (0.0, 1.0):
        f = PoseUKF.from_pose(obj, camera(), [0.0, 0.0, 1.0], np.array([0.0, 0.0, 0.0, 1.0]),
                              config=UKFConfig(shape_angle_gain=gain), pos_std=0.01, rot_std=0.02)
        pred = f.predict_measurement()
        S44.append(float(pred.S[4, 4]))
        w, h = pred.z_hat[2], pred.z_hat[3]
    R = np.square(obj.noise.meas_std)
    expected = min((R[2] + R[3]) / (w - h) ** 2, (np.pi / 4) ** 2)
    assert S44[1] - S44[0] == pytest.approx(expected, rel=1e-9)


def test_shape_angle_gain_comes_from_the_class_unless_overridden() -> None:
    from dataclasses import replace

    from raptor.filter import PoseUKF, UKFConfig

    base = CLASSES["camera"]
    S44 = {}
    for cls_gain, cfg_gain in ((0.0, None), (1.0, None), (1.0, 0.0), (0.0, 1.0)):
        obj = replace(base, noise=replace(base.noise, shape_angle_gain=cls_gain))
        f = PoseUKF.from_pose(obj, camera(), [0.0, 0.0, 1.0], np.array([0.0, 0.0, 0.0, 1.0]),
                              config=UKFConfig(shape_angle_gain=cfg_gain), pos_std=0.01,
                              rot_std=0.02)
        S44[(cls_gain, cfg_gain)] = float(f.predict_measurement().S[4, 4])
    assert S44[(1.0, None)] > S44[(0.0, None)]
    assert S44[(1.0, 0.0)] == S44[(0.0, None)]  # the config overrides the class
    assert S44[(0.0, 1.0)] == S44[(1.0, None)]


def test_compiled_rectangle_does_not_depend_on_the_starting_order() -> None:
    """min_area_rect_buf sorts from the given permutation (the previous sigma point's order):
    any permutation gives the same rectangle, equal to cv2.minAreaRect's."""
    rng = np.random.default_rng(7)
    for trial in range(50):
        n = int(rng.integers(3, 40))
        pts = rng.normal(size=(n, 2)) * [80.0, 30.0] + 300.0
        if trial % 5 == 0:
            pts = np.round(pts)  # ties in u
        ref = np.empty(5)
        K.min_area_rect_buf(pts, ref, np.arange(n), np.empty((2, K.rect_work_size(n))))
        for _ in range(3):
            out = np.empty(5)
            order = rng.permutation(n).astype(np.int64)
            K.min_area_rect_buf(pts, out, order, np.empty((2, K.rect_work_size(n))))
            np.testing.assert_allclose(out, ref, rtol=0, atol=1e-9)
            np.testing.assert_array_equal(np.sort(order), np.arange(n))
            assert np.all(np.diff(pts[order, 0]) >= 0)
        (cx, cy), (w, h), _ = cv2.minAreaRect(pts.astype(np.float32))
        assert ref[0] == pytest.approx(cx, abs=1e-2) and ref[1] == pytest.approx(cy, abs=1e-2)
        assert sorted((ref[2], ref[3])) == pytest.approx(sorted((w, h)), abs=2e-2)


def test_gate_status_kernel_matches_the_numpy_gate() -> None:
    from raptor.filter import GateStatus, PoseUKF, UKFConfig

    obj = CLASSES["quadrotor"]
    rng = np.random.default_rng(3)
    seen = set()
    for k in range(40):
        p = np.array([rng.uniform(-1.5, 1.5), rng.uniform(-1.0, 1.0), 3.0])
        fs = [PoseUKF.from_pose(obj, camera(), p, np.array([0.0, 0.0, 0.0, 1.0]),
                                config=UKFConfig(backend=b), pos_std=0.05, rot_std=0.05)
              for b in ("numba", "numpy")]
        z = fs[1].predict_measurement().z_hat + rng.normal(size=5) * [6, 6, 3, 3, 0.05]
        if k % 3 == 1:
            z[0] += 80.0  # far outside the gate
        if k % 10 == 0:
            z[2] = -1.0
        res = [f.gate(z) for f in fs]
        assert res[0].status is res[1].status
        seen.add(res[0].status)
        if res[0].status is not GateStatus.REJECTED_INVALID:
            assert res[0].d2 == pytest.approx(res[1].d2, rel=1e-7)
            np.testing.assert_allclose(res[0].residual, res[1].residual, atol=1e-7)
            np.testing.assert_allclose(res[0].edge_z, res[1].edge_z, rtol=1e-6)
    assert {GateStatus.ACCEPTED, GateStatus.REJECTED_OUTLIER, GateStatus.REJECTED_INVALID} <= seen


def _overconfident(fading_window: int) -> tuple[PoseUKF, np.ndarray, np.ndarray]:
    """A static camera-class filter 1.5 cm / 2 deg off the truth with a covariance 20x too
    small, and the truth's exact box."""
    obj = CLASSES["camera"]
    cam = camera()
    p, q = np.array([0.05, 0.02, 0.8]), quat_from_rotvec(np.array([0.4, 0.3, 0.1]))
    p0 = p + np.array([0.012, -0.006, 0.006])
    q0 = quat_multiply(quat_from_rotvec(np.array([0.02, -0.025, 0.0])), q)
    f = PoseUKF.from_pose(
        obj, cam, p0, q0, pos_std=7e-4, rot_std=2e-3,
        config=UKFConfig(fading=FadingConfig(window=fading_window)),
        dynamics=get_dynamics("static"),
    )  # fmt: skip
    return f, p, boxes_of(obj, cam, p[None], q[None])[0]


def test_adaptive_fading_rescues_an_overconfident_filter() -> None:
    # without fading every exact box fails the gate of the over-confident filter and it stays
    # wrong; with it the run of large d2 scales P up until the boxes pass and pull it back
    f_off, p, z = _overconfident(0)
    f_on, _, _ = _overconfident(5)
    for _ in range(40):
        for f in (f_off, f_on):
            f.predict(1 / 30)
            f.update(z)
    assert f_off.n_fadings == 0
    assert np.linalg.norm(f_off.position - p) > 0.01
    assert f_on.n_fadings >= 1
    assert np.linalg.norm(f_on.position - p) < 0.006  # 3.2 mm against 14.7 mm without


def test_adaptive_fading_is_rare_on_a_consistent_filter() -> None:
    # boxes with exactly the noise R describes, a filter started on the truth with honest
    # covariance: the median test may fire now and then, never often
    obj = CLASSES["camera"]
    cam = camera()
    rng = np.random.default_rng(3)
    p, q = np.array([0.05, 0.02, 0.8]), quat_from_rotvec(np.array([0.4, 0.3, 0.1]))
    f = PoseUKF.from_pose(obj, cam, p, q, pos_std=0.005, rot_std=0.02,
                          dynamics=get_dynamics("static"))
    z = boxes_of(obj, cam, p[None], q[None])[0]
    std = np.asarray(obj.noise.meas_std)
    n = 600
    for _ in range(n):
        f.predict(1 / 30)
        f.update(z + rng.normal(size=5) * std)
    assert f.n_fadings <= 0.03 * n


def test_inflated_adds_covariance_and_keeps_the_estimate() -> None:
    obj = CLASSES["camera"]
    f = PoseUKF.from_pose(obj, camera(), np.array([0.0, 0.0, 0.8]), np.array([0, 0, 0, 1.0]))
    A = np.diag(np.linspace(0.01, 0.12, 12))
    g = f.inflated(A)
    np.testing.assert_array_equal(g.state, f.state)
    np.testing.assert_allclose(g.covariance, f.covariance + A)
    assert not np.allclose(f.covariance, g.covariance)  # the original is untouched


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_covariance_caps_scale_with_the_distance_not_the_depth(backend: str) -> None:
    # an object 4 m to the camera's right, barely in front of it (z = 0.2 m): what an ego
    # filter holds while the camera looks away. Predicting without boxes must let the position
    # uncertainty grow toward the cap at 0.25 x 4 m; caps on z (0.25 x 0.2 m = 5 cm) would
    # shrink it while the object is out of view
    from raptor.filter import PoseUKF, UKFConfig

    obj = CLASSES["quadrotor"]
    cfg = UKFConfig(backend=backend)  # type: ignore[arg-type]
    f = PoseUKF.from_pose(obj, camera(), [4.0, 0.0, 0.2], upright_quaternion(obj),
                          config=cfg, pos_std=0.02, rot_std=0.05)
    stds = []
    for _ in range(45):
        f.predict(1.0 / 30.0)
        stds.append(float(np.sqrt(f.covariance[0, 0])))
    dist = float(np.linalg.norm(f.position))
    assert np.all(np.diff(stds) > -1e-12)  # never shrinks (it grows until the cap)
    assert stds[-1] > 0.3  # far beyond what caps on the depth would allow
    cap = cfg.caps.position_rel_std * dist
    assert float(np.linalg.eigvalsh(f.covariance[0:3, 0:3]).max()) <= cap**2 * (1 + 1e-9)


def test_compiled_rectangle_of_nearly_collinear_points_stays_in_its_buffer() -> None:
    # rounding puts nearly collinear points on both chains of the hull (up to 2n - 2 points):
    # the scratch space must hold them three times over (3n + 3 columns are too few)
    rng = np.random.default_rng(11)
    out = np.empty(5)
    for _ in range(300):
        n = int(rng.integers(3, 40))
        x = rng.normal(size=n) * 100.0 + 400.0
        pts = np.stack([x, 0.5 * x + rng.normal(size=n) * 1e-12], axis=1)
        order = np.arange(n)
        work = np.full((2, K.rect_work_size(n) + 8), -7.0)
        K.min_area_rect_buf(pts, out, order, work[:, : K.rect_work_size(n)])
        assert np.all(work[:, K.rect_work_size(n):] == -7.0)  # nothing written past the end
        assert np.all(np.isfinite(out))
        _, (w, h), _ = cv2.minAreaRect(pts.astype(np.float32))
        assert max(out[2], out[3]) == pytest.approx(max(w, h), rel=1e-4)


def test_ukf_config_groups_validate_their_fields() -> None:
    from raptor.errors import InputError
    from raptor.filter import (
        BoxInitConfig,
        CovarianceCaps,
        GateConfig,
        ProgressiveUpdate,
        SigmaPoints,
    )

    cfg = UKFConfig()
    assert cfg.gate.threshold == pytest.approx(20.515, rel=1e-4)
    assert cfg.gate.robust_threshold == pytest.approx(15.086, rel=1e-4)
    assert GateConfig(robust_probability=None).robust_threshold is None
    assert cfg.fading.threshold == pytest.approx(8.115, rel=1e-3)
    bad = [
        (lambda: SigmaPoints(alpha=0.0), "sigma_points.alpha"),
        (lambda: SigmaPoints(alpha=0.1, kappa=-12.0), "spread"),
        (lambda: GateConfig(probability=1.0), "gate.probability"),
        (lambda: GateConfig(robust_probability=0.9999), "gate.robust_probability"),
        (lambda: ProgressiveUpdate(max_steps=0), "progressive.max_steps"),
        (lambda: CovarianceCaps(rotation_std=-1.0), "caps.rotation_std"),
        (lambda: FadingConfig(quantile=0.4), "fading.quantile"),
        (lambda: FadingConfig(max_factor=0.5), "fading.max_factor"),
        (lambda: BoxInitConfig(yaw_std=float("nan")), "box_init.yaw_std"),
        (lambda: UKFConfig(gate=0.99), "UKFConfig.gate must be a GateConfig"),  # type: ignore[arg-type]
        (lambda: UKFConfig(backend="gpu"), "backend"),  # type: ignore[arg-type]
        (lambda: UKFConfig(shape_angle_gain=-1.0), "shape_angle_gain"),
    ]
    for make, msg in bad:
        with pytest.raises(InputError, match=msg):
            make()


def test_progressive_steps_and_caps_are_functions_of_their_group() -> None:
    from raptor.filter import CovarianceCaps, ProgressiveUpdate

    pu = ProgressiveUpdate()  # ratio 25, at most 8 steps
    assert [pu.steps(r) for r in (1.0, 25.0, 26.0, 50.0, 51.0, 1e9)] == [1, 1, 2, 2, 3, 8]
    assert ProgressiveUpdate(max_steps=1).steps(1e9) == 1
    caps = CovarianceCaps()
    assert caps.variances(4.0) == pytest.approx((1.0, 16.0, 0.36, 9.0))
    assert caps.variances(0.0)[0] == pytest.approx((0.25 * 0.1) ** 2)  # the distance floor
    assert caps.variances(1e4)[0] == pytest.approx((0.25 * 100.0) ** 2)  # and its ceiling
    np.testing.assert_array_equal(caps.kernel_array(), [0.25, 1.0, 0.6, 3.0, 100.0, 0.1])


def test_backend_ops_are_chosen_once_with_the_same_interface() -> None:
    from raptor.filter import ops
    from raptor.filter.codes import GateCode, StepCode
    from raptor.filter.kernels import core, measure

    f_numba = PoseUKF.from_pose(CLASSES["camera"], camera(), [0, 0, 1.0], [0, 0, 0, 1.0],
                                config=UKFConfig(backend="numba"))
    f_numpy = PoseUKF.from_pose(CLASSES["camera"], camera(), [0, 0, 1.0], [0, 0, 0, 1.0],
                                config=UKFConfig(backend="numpy"))
    assert isinstance(f_numba._ops, ops.NumbaOps) and f_numba._ops is ops.select_ops(True)
    assert type(f_numpy._ops) is ops.NumpyOps
    public = {n for n in vars(ops.NumpyOps) if not n.startswith("_")}
    # every step has a compiled version, but the few declared numpy-only
    assert public - {"name", "numpy_only", *ops.NumpyOps.numpy_only} <= set(vars(ops.NumbaOps))
    assert not set(ops.NumpyOps.numpy_only) & set(vars(ops.NumbaOps))
    # the kernels' plain-int codes are the enums' values
    assert (core.STEP_OK, core.STEP_INPUT_NOT_SPD, core.STEP_OUTPUT_NOT_SPD,
            core.STEP_REANCHOR) == tuple(StepCode)  # fmt: skip
    assert (measure.GATE_ACCEPTED, measure.GATE_OUTLIER, measure.GATE_NEAR_EDGE,
            measure.GATE_INVALID, measure.GATE_DIVERGED) == tuple(GateCode)  # fmt: skip
