"""The numerical steps of :class:`raptor.filter.PoseUKF`, once per backend.

:class:`NumpyOps` is the pure-numpy reference, :class:`NumbaOps` the fused compiled kernels
(:mod:`raptor.filter.kernels`); the filter picks one in its constructor (:func:`select_ops`) and
never branches on the backend again. Both have the same methods with the same contracts:

* the steps that produce a new state (:meth:`~NumpyOps.predict`, :meth:`~NumpyOps.update`,
  :meth:`~NumpyOps.upright`) write ``x (13,)`` and ``P (12, 12)`` into the caller's spare buffers
  ``x_out``, ``P_out`` and return a :class:`~raptor.filter.codes.StepCode`: on ``OK`` the result
  is pinned about the class's symmetry axis; on ``OUTPUT_NOT_SPD`` the caller repairs ``P_out``
  and pins it; on ``REANCHOR`` it re-anchors the symmetry reference; on ``INPUT_NOT_SPD``
  nothing was written;
* an input covariance that is not SPD where the step needs its Cholesky factor is repaired
  (:func:`repaired`) and the step tried again; the repaired matrix is returned so the caller can
  keep it and count the repair.

Every method is a function of its arguments (the ops objects hold no state) and of the filter's
constants, :class:`FilterModel`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from raptor._jit import numba_disabled
from raptor.camera import Camera
from raptor.geometry import (
    box_residual,
    matrix_from_quat,
    quat_from_matrix,
    quat_multiply,
    quat_normalize,
)
from raptor.objects import ObjectClass

from . import manifold
from .codes import DynamicsKernel, GateCode, StepCode
from .dynamics import DynamicsModel
from .edge import SupportPrediction, sigma_supports
from .gating import edge_z_scores, mahalanobis2
from .measurement import MeasurementPrediction, unscented_measurement

__all__ = [
    "FilterModel",
    "NumbaOps",
    "NumpyOps",
    "is_spd",
    "numba_available",
    "repaired",
    "select_ops",
]

if TYPE_CHECKING:
    from .config import CovarianceCaps

FloatArray = np.ndarray

try:  # the compiled kernels are optional at import time (numpy reference otherwise)
    if numba_disabled():
        raise ImportError("RAPTOR_NO_NUMBA is set")
    from . import kernels as _k

    _HAVE_NUMBA = True
except ImportError:  # pragma: no cover - depends on the environment
    _k = None  # type: ignore[assignment]
    _HAVE_NUMBA = False

_NO_PARAMS = np.zeros(7)  # kernel dynamics parameters of models that take none


def numba_available() -> bool:
    """True when the compiled kernels can be used."""
    return _HAVE_NUMBA


def repaired(P: FloatArray) -> FloatArray:
    """The nearest SPD matrix to ``P (12, 12)`` (eigenvalues clipped at 1e-12)."""
    return manifold.nearest_spd(P, min_eig=1e-12)


def is_spd(P: FloatArray) -> bool:
    """Whether ``P`` is finite and has a Cholesky factor."""
    if not np.all(np.isfinite(P)):
        return False
    try:
        np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        return False
    return True


@dataclass(frozen=True, eq=False)
class FilterModel:
    """The constants of one filter that its steps need (shared by the filter's copies).

    Attributes:
        camera: the calibrated camera; ``K (3, 3)``, ``dist (5,)`` its intrinsics and plumb_bob
            distortion, ``width``, ``height`` its image size (px) as floats.
        points: ``(n, 3)`` the class's points in the object frame (m).
        gamma, wm, wc: sigma-point spread and the ``(25,)`` mean / covariance weights.
        sym_axis: ``(3,)`` the class's symmetry axis (object frame), or None.
        pin_var: the pinning variance about it (``symmetry_pin_std^2``).
        sym_k, pin_k: the kernels' form: the axis (zeros without one) and the pinning variance
            (0 without an axis: no pinning).
        up_axis: ``(3,)`` the class's up axis (object frame), or None; ``up_k`` the same, zeros
            without one.
        caps: the covariance caps; ``cap_k (6,)`` their kernel form.
        kernel_id: the compiled propagation of the filter's dynamics model
            (:class:`~raptor.filter.codes.DynamicsKernel`), None on the numpy backend or for a
            model without one.
    """

    camera: Camera
    K: FloatArray
    dist: FloatArray
    width: float
    height: float
    points: FloatArray
    gamma: float
    wm: FloatArray
    wc: FloatArray
    sym_axis: FloatArray | None
    pin_var: float
    sym_k: FloatArray
    pin_k: float
    up_axis: FloatArray | None
    up_k: FloatArray
    caps: CovarianceCaps
    cap_k: FloatArray
    kernel_id: int | None

    @classmethod
    def build(
        cls,
        obj: ObjectClass,
        camera: Camera,
        weights: tuple[float, FloatArray, FloatArray],
        symmetry_pin_std: float,
        caps: CovarianceCaps,
        dynamics: DynamicsModel,
        use_numba: bool,
    ) -> FilterModel:
        """The model of a filter of class ``obj`` seen by ``camera``; ``weights`` are
        :func:`raptor.filter.manifold.scaled_ut_weights`."""
        gamma, wm, wc = weights
        axis = obj.symmetry_axis
        sym_axis = None if axis is None else np.array(axis, dtype=np.float64)
        pin_var = symmetry_pin_std**2
        up = obj.up_axis
        kid = getattr(dynamics, "kernel_id", None)
        return cls(
            camera=camera,
            K=np.ascontiguousarray(camera.K, dtype=np.float64),
            dist=np.ascontiguousarray(camera.dist, dtype=np.float64),
            width=float(camera.width),
            height=float(camera.height),
            points=np.ascontiguousarray(obj.points, dtype=np.float64),
            gamma=gamma,
            wm=wm,
            wc=wc,
            sym_axis=sym_axis,
            pin_var=pin_var,
            sym_k=np.zeros(3) if sym_axis is None else sym_axis.copy(),
            pin_k=0.0 if sym_axis is None else pin_var,
            up_axis=None if up is None else np.asarray(up, dtype=np.float64),
            up_k=np.zeros(3) if up is None else np.array(up, dtype=np.float64),
            caps=caps,
            cap_k=caps.kernel_array(),
            kernel_id=kid if (use_numba and kid is not None) else None,
        )


def _cholesky_or_repair(P: FloatArray) -> tuple[FloatArray, FloatArray | None]:
    """``(L, None)`` with ``L L^T = P``, or ``(L, P')`` with ``P'`` the repaired ``P``."""
    try:
        return np.linalg.cholesky(P), None
    except np.linalg.LinAlgError:
        P_fixed = repaired(P)
        return np.linalg.cholesky(P_fixed), P_fixed


def _kalman_update(
    x: FloatArray, P: FloatArray, r: FloatArray, S: FloatArray, Pxz: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``K = Pxz S^-1``; ``(x [+] K r, P - K S K^T)`` (symmetrised)."""
    K = np.linalg.solve(S, Pxz.T).T  # (12, 5)
    x_new = manifold.boxplus(x, K @ r)
    P_new = P - K @ S @ K.T
    return x_new, 0.5 * (P_new + P_new.T)


class NumpyOps:
    """The pure-numpy reference steps (``UKFConfig(backend="numpy")``)."""

    name = "numpy"
    #: steps without a compiled version: both backends run these numpy ones (boxes cut by
    #: the image border only, :mod:`raptor.filter.edge`)
    numpy_only = ("measure_sides", "update_sides")

    # ------------------------------------------------------------------ building blocks

    def pin_symmetry(
        self, m: FilterModel, x: FloatArray, P: FloatArray, q_ref: FloatArray
    ) -> tuple[FloatArray, FloatArray, bool]:
        """Pin the rotation about ``m.sym_axis`` (which must be set):
        :func:`raptor.filter.manifold.pin_symmetry`; ``ok`` False when the reference must be
        re-anchored. May return new arrays or modify ``x`` and ``P`` in place."""
        assert m.sym_axis is not None
        return manifold.pin_symmetry(x, P, m.sym_axis, m.pin_var, q_ref)

    def _finish(
        self,
        m: FilterModel,
        x_new: FloatArray,
        P_new: FloatArray,
        q_ref: FloatArray,
        x_out: FloatArray,
        P_out: FloatArray,
    ) -> StepCode:
        """Write a step's result into ``x_out``, ``P_out`` and pin it when it is SPD (the tail
        of the compiled steps, :func:`raptor.filter.kernels.finish_step`)."""
        if not is_spd(P_new):
            x_out[:] = x_new
            P_out[:] = P_new
            return StepCode.OUTPUT_NOT_SPD
        code = StepCode.OK
        if m.sym_axis is not None:
            x_new, P_new, ok = self.pin_symmetry(m, x_new, P_new, q_ref)
            if not ok:
                code = StepCode.REANCHOR
        x_out[:] = x_new
        P_out[:] = P_new
        return code

    # ------------------------------------------------------------------ steps

    def predict(
        self,
        m: FilterModel,
        x: FloatArray,
        P: FloatArray,
        Q: FloatArray,
        dt: float,
        dynamics: DynamicsModel,
        q_ref: FloatArray,
        x_out: FloatArray,
        P_out: FloatArray,
    ) -> tuple[StepCode, FloatArray | None]:
        """Unscented prediction of ``(x, P)`` over ``dt`` with ``dynamics`` and process noise
        ``Q (12, 12)``; returns the code and the repaired input covariance (or None)."""
        L, P_fixed = _cholesky_or_repair(P)
        X = manifold.sigma_points(x, L, m.gamma)
        Y = dynamics.propagate(X, dt)
        x_new, P_new = manifold.state_mean_cov(Y, m.wm, m.wc)
        P_new = P_new + Q
        return self._finish(m, x_new, P_new, q_ref, x_out, P_out), P_fixed

    def measure(
        self, m: FilterModel, x: FloatArray, P: FloatArray, R: FloatArray
    ) -> tuple[MeasurementPrediction, FloatArray | None]:
        """Unscented prediction of the box with noise ``R (5, 5)``; returns it and the repaired
        input covariance (or None)."""
        L, P_fixed = _cholesky_or_repair(P)
        pred = unscented_measurement(x, L, m.gamma, m.wm, m.wc, m.points, m.camera, R)
        return pred, P_fixed

    def gate(
        self,
        m: FilterModel,
        z: FloatArray,
        pred: MeasurementPrediction,
        threshold: float,
        edge_z: float,
        edge_margin_px: float,
    ) -> tuple[GateCode, float, FloatArray, FloatArray]:
        """Test box ``z (5,)`` against ``pred``: ``(code, d2, residual (5,), edge z-scores
        (4,))``; d2 and the residual are meaningful unless the code is ``INVALID`` or
        ``DIVERGED``, the z-scores unless it is ``DIVERGED``."""
        z_hat, S = pred.z_hat, pred.S
        if not math.isfinite(float(z_hat.sum() + S.sum())):
            return GateCode.DIVERGED, math.inf, np.full(5, np.nan), np.full(4, np.nan)
        edge = edge_z_scores(z_hat, S, m.camera.width, m.camera.height, edge_margin_px)
        r = box_residual(z, z_hat)
        d2 = mahalanobis2(r, S)
        if not (math.isfinite(float(z.sum())) and z[2] > 0.0 and z[3] > 0.0):
            return GateCode.INVALID, d2, r, edge
        if not d2 <= threshold:
            return GateCode.OUTLIER, d2, r, edge
        if float(edge.min()) < edge_z:
            return GateCode.NEAR_EDGE, d2, r, edge
        return GateCode.ACCEPTED, d2, r, edge

    def update(
        self,
        m: FilterModel,
        x: FloatArray,
        P: FloatArray,
        r: FloatArray,
        pred: MeasurementPrediction,
        q_ref: FloatArray,
        x_out: FloatArray,
        P_out: FloatArray,
    ) -> StepCode:
        """Kalman update with the innovation ``r (5,)`` and ``pred``'s ``S`` and ``P_xz``."""
        x_new, P_new = _kalman_update(x, P, r, pred.S, pred.P_xz)
        return self._finish(m, x_new, P_new, q_ref, x_out, P_out)

    def measure_sides(
        self, m: FilterModel, x: FloatArray, P: FloatArray, directions: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray | None]:
        """The sigma points' box sides (support values ``(N, k)``) in ``directions (k, 2)``,
        their contact points ``(N, k, 2)`` (:func:`raptor.filter.edge.sigma_supports`), the
        Cholesky factor ``L`` of ``P`` used and the repaired input covariance (or None).
        Numpy on both backends: only boxes cut by the image border take this step."""
        L, P_fixed = _cholesky_or_repair(P)
        E, contacts = sigma_supports(x, L, m.gamma, m.points, m.camera, directions)
        return E, contacts, L, P_fixed

    def update_sides(
        self,
        m: FilterModel,
        x: FloatArray,
        P: FloatArray,
        r: FloatArray,
        pred: SupportPrediction,
        q_ref: FloatArray,
        x_out: FloatArray,
        P_out: FloatArray,
    ) -> StepCode:
        """Kalman update with the sides' innovation ``r (k,)`` and ``pred``'s ``S``, ``P_xs``
        (numpy on both backends, the pinning the backend's)."""
        try:
            x_new, P_new = _kalman_update(x, P, r, pred.S, pred.P_xs)
        except np.linalg.LinAlgError:
            return StepCode.INPUT_NOT_SPD
        return self._finish(m, x_new, P_new, q_ref, x_out, P_out)

    def upright(
        self,
        m: FilterModel,
        x: FloatArray,
        P: FloatArray,
        g: FloatArray,
        var: float,
        q_ref: FloatArray,
        x_out: FloatArray,
        P_out: FloatArray,
    ) -> StepCode:
        """EKF update with the pseudo-measurement ``R(q) up_axis = g`` (unit ``g (3,)``, noise
        ``var I``): ``H = -[u]x`` on the rotation block (``m.up_axis`` must be set)."""
        assert m.up_axis is not None
        u = matrix_from_quat(x[6:10]) @ m.up_axis
        H = np.zeros((3, 12))
        H[:, 6:9] = -np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
        PHt = P @ H.T
        S = H @ PHt + var * np.eye(3)
        try:
            K = np.linalg.solve(S, PHt.T).T
        except np.linalg.LinAlgError:
            return StepCode.INPUT_NOT_SPD
        x_new = manifold.boxplus(x, K @ (g - u))
        P_new = P - K @ S @ K.T
        P_new = 0.5 * (P_new + P_new.T)
        return self._finish(m, x_new, P_new, q_ref, x_out, P_out)

    def transform(
        self, m: FilterModel, x: FloatArray, P: FloatArray, R: FloatArray, t: FloatArray,
        q_ref: FloatArray,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:  # fmt: skip
        """``(x, P, q_ref)`` re-expressed in the frame ``T_new_old = (R (3, 3), t (3,))``
        (:meth:`raptor.filter.PoseUKF.transform_frame`); ``x`` is changed in place."""
        q_r = quat_normalize(quat_from_matrix(R))
        x[0:3] = R @ x[0:3] + t
        x[3:6] = R @ x[3:6]
        x[6:10] = quat_normalize(quat_multiply(q_r, x[6:10]))
        x[10:13] = R @ x[10:13]
        Pb = P.reshape(4, 3, 4, 3)
        Pb = np.einsum("ij,ajbk,lk->aibl", R, Pb, R).reshape(12, 12)
        return x, 0.5 * (Pb + Pb.T), quat_normalize(quat_multiply(q_r, q_ref))

    def caps_exceeded(
        self, m: FilterModel, P: FloatArray, distance: float, caps: tuple[float, ...]
    ) -> bool:
        """Whether a diagonal entry of a block of ``P`` exceeds its variance cap ``caps[b]``
        (:meth:`raptor.filter.CovarianceCaps.variances` at ``distance``)."""
        d = P.diagonal()
        return not all(d[3 * b : 3 * b + 3].max() <= caps[b] for b in range(4))

    def variance_ratio(self, S: FloatArray, R: FloatArray) -> float:
        """``max_i S_ii / R_ii``."""
        return float(np.max(np.diag(S) / np.diag(R)))


class NumbaOps(NumpyOps):
    """The compiled steps (``UKFConfig(backend="numba")``): the fused kernels of
    :mod:`raptor.filter.kernels`. A dynamics model without a compiled propagation is predicted
    by the numpy reference (with the compiled symmetry pinning)."""

    name = "numba"

    def pin_symmetry(
        self, m: FilterModel, x: FloatArray, P: FloatArray, q_ref: FloatArray
    ) -> tuple[FloatArray, FloatArray, bool]:
        ok = bool(_k.pin_symmetry(x, P, m.sym_k, m.pin_var, q_ref))
        return x, P, ok

    def predict(
        self,
        m: FilterModel,
        x: FloatArray,
        P: FloatArray,
        Q: FloatArray,
        dt: float,
        dynamics: DynamicsModel,
        q_ref: FloatArray,
        x_out: FloatArray,
        P_out: FloatArray,
    ) -> tuple[StepCode, FloatArray | None]:
        if m.kernel_id is None:
            return super().predict(m, x, P, Q, dt, dynamics, q_ref, x_out, P_out)
        kid, params = m.kernel_id, _NO_PARAMS
        if kid == DynamicsKernel.QUADROTOR:
            pr = dynamics.kernel_params()  # type: ignore[attr-defined]
            if pr is None:
                kid = int(DynamicsKernel.CONSTANT_VELOCITY)
            else:
                params = pr
        args = (Q, dt, kid, m.gamma, m.wm, m.wc, x_out, P_out, m.sym_k, m.pin_k, q_ref, params)
        code = _k.predict_kernel(x, P, *args)
        P_fixed = None
        if code == StepCode.INPUT_NOT_SPD:
            P_fixed = repaired(P)
            code = _k.predict_kernel(x, P_fixed, *args)
        return StepCode(code), P_fixed

    def measure(
        self, m: FilterModel, x: FloatArray, P: FloatArray, R: FloatArray
    ) -> tuple[MeasurementPrediction, FloatArray | None]:
        z_hat = np.empty(5)
        S = np.empty((5, 5))
        Pxz = np.empty((12, 5))
        P_fixed = None
        if not _k.measure_kernel(x, P, m.points, m.K, m.dist, R, m.gamma, m.wm, m.wc, z_hat, S,
                                 Pxz):  # fmt: skip
            P_fixed = repaired(P)
            _k.measure_kernel(x, P_fixed, m.points, m.K, m.dist, R, m.gamma, m.wm, m.wc, z_hat,
                              S, Pxz)  # fmt: skip
        return MeasurementPrediction(z_hat=z_hat, S=S, P_xz=Pxz), P_fixed

    def gate(
        self,
        m: FilterModel,
        z: FloatArray,
        pred: MeasurementPrediction,
        threshold: float,
        edge_z: float,
        edge_margin_px: float,
    ) -> tuple[GateCode, float, FloatArray, FloatArray]:
        r = np.empty(5)
        edge = np.empty(4)
        d2 = np.empty(1)
        code = _k.gate_status_kernel(
            z, pred.z_hat, pred.S, m.width, m.height, float(edge_margin_px), threshold,
            float(edge_z), r, edge, d2,
        )  # fmt: skip
        if code == GateCode.DIVERGED:
            return GateCode.DIVERGED, math.inf, np.full(5, np.nan), np.full(4, np.nan)
        return GateCode(code), float(d2[0]), r, edge

    def update(
        self,
        m: FilterModel,
        x: FloatArray,
        P: FloatArray,
        r: FloatArray,
        pred: MeasurementPrediction,
        q_ref: FloatArray,
        x_out: FloatArray,
        P_out: FloatArray,
    ) -> StepCode:
        return StepCode(_k.update_kernel(
            x, P, np.ascontiguousarray(r), pred.S, pred.P_xz, x_out, P_out, m.sym_k, m.pin_k,
            q_ref,
        ))  # fmt: skip

    def upright(
        self,
        m: FilterModel,
        x: FloatArray,
        P: FloatArray,
        g: FloatArray,
        var: float,
        q_ref: FloatArray,
        x_out: FloatArray,
        P_out: FloatArray,
    ) -> StepCode:
        return StepCode(
            _k.upright_kernel(x, P, m.up_k, g, var, x_out, P_out, m.sym_k, m.pin_k, q_ref)
        )

    def transform(
        self, m: FilterModel, x: FloatArray, P: FloatArray, R: FloatArray, t: FloatArray,
        q_ref: FloatArray,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:  # fmt: skip
        _k.transform_kernel(x, P, R, t, q_ref)
        return x, P, q_ref

    def caps_exceeded(
        self, m: FilterModel, P: FloatArray, distance: float, caps: tuple[float, ...]
    ) -> bool:
        return bool(_k.exceeds_caps_at(P, distance, m.cap_k))

    def variance_ratio(self, S: FloatArray, R: FloatArray) -> float:
        return float(_k.max_variance_ratio(S, R))


NUMPY_OPS = NumpyOps()
NUMBA_OPS: NumpyOps = NumbaOps() if _HAVE_NUMBA else NUMPY_OPS


def select_ops(use_numba: bool) -> NumpyOps:
    """The compiled steps when ``use_numba`` (and numba is importable), else the numpy ones."""
    return NUMBA_OPS if use_numba and _HAVE_NUMBA else NUMPY_OPS
