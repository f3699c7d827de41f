"""Measurement model ``pi_K(B, T)``: the angled box of an object's points seen by the camera.

``h(x)``: object points ``B (n, 3)`` -> ``T_cam_obj`` (state position and quaternion) ->
:meth:`raptor.camera.Camera.project` (plumb_bob distortion) -> :func:`raptor.geometry.min_area_rect`
(canonical form). Box differences always go through :func:`raptor.geometry.box_residual`, so a
measurement gives the same innovation in every equivalent representation ``(w, h, a)``,
``(h, w, a + pi/2)``, ``(w, h, a + pi)`` and has no jump across the angle wrap; the unscented mean
of the sigma-point boxes is :func:`raptor.geometry.box_mean`.

This module is the pure-numpy reference (``UKFConfig(backend="numpy")``); the fused compiled path
:func:`raptor.filter.kernels.measure_kernel` computes the same numbers (tested to 1e-9).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from raptor.camera import Camera
from raptor.geometry import box_mean, box_residual, min_area_rect, transform_points

from .manifold import sigma_points

__all__ = ["MeasurementPrediction", "measurement_noise", "predict_boxes", "unscented_measurement"]

FloatArray = np.ndarray


@dataclass(frozen=True, eq=False)
class MeasurementPrediction:
    """Unscented prediction of the next box.

    Attributes:
        z_hat: (5,) predicted box mean ``[cx, cy, w, h, angle]`` (canonical form).
        S: (5, 5) innovation covariance (sigma-point spread + measurement noise R), px^2 / rad^2.
        P_xz: (12, 5) cross covariance of the error state ``[dp, dv, dtheta, dw]`` and the box.
    """

    z_hat: FloatArray
    S: FloatArray
    P_xz: FloatArray


def measurement_noise(
    meas_std: tuple[float, float, float, float, float] | FloatArray,
) -> FloatArray:
    """Diagonal measurement covariance ``R (5, 5)`` from per-class box stds (px x4, rad)."""
    s = np.asarray(meas_std, dtype=np.float64).reshape(5)
    return np.diag(s**2)


def predict_boxes(
    X: FloatArray, points_obj: FloatArray, camera: Camera, z_min: float = 1e-6
) -> FloatArray:
    """Boxes ``(N, 5)`` of the object points under the poses of the states ``X (N, 13)``; point
    depths below ``z_min`` (m) are clamped to it."""
    pts_cam = transform_points(X[:, 0:3], X[:, 6:10], points_obj)  # (N, n, 3)
    pts_cam[..., 2] = np.maximum(pts_cam[..., 2], z_min)
    return min_area_rect(camera.project(pts_cam))


def unscented_measurement(
    x: FloatArray,
    L: FloatArray,
    gamma: float,
    wm: FloatArray,
    wc: FloatArray,
    points_obj: FloatArray,
    camera: Camera,
    R: FloatArray,
) -> MeasurementPrediction:
    """Numpy reference of the unscented measurement prediction about ``x (13,)``, ``L L^T = P``."""
    X = sigma_points(x, L, gamma)
    Z = predict_boxes(X, points_obj, camera, max(1e-6, 0.1 * float(x[2])))
    z_hat = box_mean(Z, wm)
    r = box_residual(Z, z_hat[None, :])
    S = (r * wc[:, None]).T @ r + R
    n = L.shape[0]
    D = gamma * L.T  # deviations of X[1:n+1]; X[n+1:] are the negatives
    P_xz = (wc[1 : n + 1, None] * D).T @ (r[1 : n + 1] - r[n + 1 :])
    return MeasurementPrediction(z_hat=z_hat, S=0.5 * (S + S.T), P_xz=P_xz)
