"""Dynamics models of the UKF and their registry.

A model propagates a batch of states (the sigma points) over ``dt`` seconds and gives the process
noise covariance ``Q(dt)`` of the 12-D error state ``[dp, dv, dtheta, dw]``. All quantities are
relative to the camera (``T_cam_obj``): the camera's own motion is not known to the filter and is
part of the object's apparent motion.

Process noise is a continuous-time white-noise model: white acceleration of spectral density
``q_a = accel_std^2`` (m^2 s^-3) drives each axis of ``(p, v)``, white angular acceleration of
density ``q_w = ang_accel_std^2`` drives ``(theta, w)``, and the exact discretisation of the double
integrator over ``dt`` is, per axis,

    Q(dt) = q * [[dt^3 / 3, dt^2 / 2],
                 [dt^2 / 2, dt      ]],

so the noise scales correctly with a variable ``dt`` (two steps of dt/2 give the same covariance
as one step of dt to first order, and exactly for the linear part).

Registered models:

* ``constant_velocity`` (default): ``p += v dt``, ``q = exp(w dt) q``.
* ``static``: the pose does not move relative to the camera; ``v, w`` are carried but do not act;
  the pose random-walks with ``Q_pp = accel_std^2 dt`` and ``Q_thth = ang_accel_std^2 dt`` (the
  class noise is read as a position / rotation random-walk density, as ``FilterNoise`` documents),
  so it can still follow slow drift.
* ``heading``: the object moves along its body +x axis (a car, a fixed-wing drone): the speed
  along the heading is kept and the velocity turns with the body.

Register your own with :func:`register_dynamics`; a model without a compiled ``kernel_id`` runs
its numpy :meth:`DynamicsModel.propagate` on all sigma points at once.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from raptor.geometry import matrix_from_quat, quat_from_rotvec, quat_multiply, quat_normalize

from .codes import DynamicsKernel

__all__ = [
    "ConstantVelocity",
    "DynamicsModel",
    "Heading",
    "Quadrotor",
    "Static",
    "available_dynamics",
    "get_dynamics",
    "register_dynamics",
    "white_noise_q",
]

FloatArray = np.ndarray


@runtime_checkable
class DynamicsModel(Protocol):
    """Interface of a dynamics model.

    Attributes:
        name: registry name.
        kernel_id: id of a compiled propagation (:class:`raptor.filter.codes.DynamicsKernel`), or
            ``None`` for a pure-numpy model.
    """

    @property
    def name(self) -> str: ...

    @property
    def kernel_id(self) -> int | None: ...

    # Optional attribute ``state_independent_noise: bool`` (default False): when True, Q depends
    # only on dt and the filter caches it per dt.

    def propagate(self, X: FloatArray, dt: float) -> FloatArray:
        """States ``X (N, 13) = [p, v, q_xyzw, w]`` after ``dt`` s -> ``(N, 13)`` (unit q)."""
        ...

    def process_noise(
        self, x: FloatArray, dt: float, accel_std: float, ang_accel_std: float
    ) -> FloatArray:
        """Process noise ``Q (12, 12)`` of the error state over ``dt`` about state ``x (13,)``."""
        ...


def _q_basis() -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Unit-density blocks of the double-integrator Q: (dt^3/3, dt^2/2, dt) x (linear, angular)."""
    mats = []
    for base in (0, 6):
        a3 = np.zeros((12, 12))
        a2 = np.zeros((12, 12))
        a1 = np.zeros((12, 12))
        for k in range(3):
            i, j = base + k, base + 3 + k
            a3[i, i] = 1.0
            a2[i, j] = a2[j, i] = 1.0
            a1[j, j] = 1.0
        mats += [a3, a2, a1]
    return mats[0], mats[1], mats[2], mats[3], mats[4], mats[5]


_QB = _q_basis()


def white_noise_q(dt: float, accel_std: float, ang_accel_std: float) -> FloatArray:
    """Exact ``Q (12, 12)`` of the continuous white-noise double integrator on ``(p, v)`` and
    ``(theta, w)`` over ``dt`` (see the module docstring)."""
    qa, qw = accel_std**2, ang_accel_std**2
    d3, d2 = dt**3 / 3.0, dt**2 / 2.0
    out: FloatArray = (qa * d3) * _QB[0] + (qa * d2) * _QB[1] + (qa * dt) * _QB[2]
    out += (qw * d3) * _QB[3] + (qw * d2) * _QB[4] + (qw * dt) * _QB[5]
    return out


def _cv_propagate(X: FloatArray, dt: float) -> FloatArray:
    out = np.array(X, dtype=np.float64, copy=True)
    out[:, 0:3] = X[:, 0:3] + X[:, 3:6] * dt
    out[:, 6:10] = quat_normalize(quat_multiply(quat_from_rotvec(X[:, 10:13] * dt), X[:, 6:10]))
    return out


@dataclass(frozen=True)
class ConstantVelocity:
    """Constant linear and angular velocity in the camera frame (the default model)."""

    name: str = "constant_velocity"
    state_independent_noise: bool = True
    kernel_id: int | None = int(DynamicsKernel.CONSTANT_VELOCITY)

    def propagate(self, X: FloatArray, dt: float) -> FloatArray:
        return _cv_propagate(X, dt)

    def process_noise(
        self, x: FloatArray, dt: float, accel_std: float, ang_accel_std: float
    ) -> FloatArray:
        return white_noise_q(dt, accel_std, ang_accel_std)


@dataclass(frozen=True)
class Static:
    """The pose is constant relative to the camera (static camera and object)."""

    name: str = "static"
    state_independent_noise: bool = True
    kernel_id: int | None = int(DynamicsKernel.STATIC)

    def propagate(self, X: FloatArray, dt: float) -> FloatArray:
        return np.array(X, dtype=np.float64, copy=True)

    def process_noise(
        self, x: FloatArray, dt: float, accel_std: float, ang_accel_std: float
    ) -> FloatArray:
        q = np.zeros((12, 12))
        q[0:3, 0:3] = np.eye(3) * accel_std**2 * dt
        q[6:9, 6:9] = np.eye(3) * ang_accel_std**2 * dt
        return q


@dataclass(frozen=True)
class Heading:
    """Moves along its body +x axis: speed along the heading kept, velocity turns with the body."""

    name: str = "heading"
    state_independent_noise: bool = True
    kernel_id: int | None = int(DynamicsKernel.HEADING)

    def propagate(self, X: FloatArray, dt: float) -> FloatArray:
        fwd = matrix_from_quat(X[:, 6:10])[:, :, 0]  # (N, 3) body +x in the camera frame
        speed = np.einsum("nk,nk->n", X[:, 3:6], fwd)
        out = _cv_propagate(X, dt)
        out[:, 3:6] = speed[:, None] * matrix_from_quat(out[:, 6:10])[:, :, 0]
        return out

    def process_noise(
        self, x: FloatArray, dt: float, accel_std: float, ang_accel_std: float
    ) -> FloatArray:
        return white_noise_q(dt, accel_std, ang_accel_std)


#: Standard gravity (m/s^2).
GRAVITY_M_S2 = 9.81


@dataclass
class Quadrotor:
    """A quadrotor: it accelerates where its thrust axis (the class's ``up`` axis) tilts.

    A quadrotor can only push along its body z, so holding its height it accelerates
    horizontally by ``a = g (u / (u . up) - up)`` where ``u = R(q) a_up`` is its thrust axis and
    ``up`` the world's up, both in the filter frame (tilt ``theta``: ``|a| = g tan(theta)``). The
    propagation is ``p += v dt + a dt^2 / 2``, ``v += a dt``, ``q <- exp(w dt) q`` per sigma point,
    so the attitude and the velocity are coupled: the box sequence's lateral and depth motion tell
    the filter which way the drone leans (a single box cannot tell a lean toward the camera from
    one away from it). The process noise (continuous white acceleration, as
    :class:`ConstantVelocity`) covers what the model leaves out (climb, thrust changes).

    ``up_cam`` (3,) is the world's up in the filter's (camera) frame at the start of the step; the
    runner sets it before every prediction (ego poses, or a level camera). While it is None the
    model is :class:`ConstantVelocity`. Compiled as ``DynamicsKernel.QUADROTOR`` (parameters from
    :meth:`kernel_params`).
    """

    name: str = "quadrotor"
    state_independent_noise: bool = True
    kernel_id: int | None = int(DynamicsKernel.QUADROTOR)
    up_axis_obj: tuple[float, float, float] = (0.0, 0.0, 1.0)
    up_cam: FloatArray | None = None
    gravity: float = GRAVITY_M_S2

    def kernel_params(self) -> FloatArray | None:
        """(7,) ``[up (3, unit), a_up (3), g]`` for the compiled kernel, None without ``up_cam``."""
        if self.up_cam is None:
            return None
        up = np.asarray(self.up_cam, dtype=np.float64)
        return np.concatenate([up / np.linalg.norm(up), np.asarray(self.up_axis_obj, float),
                               [self.gravity]])

    def acceleration(self, X: FloatArray) -> FloatArray:
        """(N, 3) thrust-tilt acceleration of the states ``X (N, 13)`` (zeros without
        ``up_cam``)."""
        if self.up_cam is None:
            return np.zeros((X.shape[0], 3))
        up = np.asarray(self.up_cam, dtype=np.float64)
        up = up / np.linalg.norm(up)
        u = matrix_from_quat(X[:, 6:10]) @ np.asarray(self.up_axis_obj, dtype=np.float64)
        c = np.maximum(u @ up, 0.5)  # beyond 60 deg the hover assumption is meaningless
        return self.gravity * (u / c[:, None] - up[None, :])

    def propagate(self, X: FloatArray, dt: float) -> FloatArray:
        a = self.acceleration(X)
        out = _cv_propagate(X, dt)
        out[:, 0:3] += 0.5 * a * dt * dt
        out[:, 3:6] += a * dt
        return out

    def process_noise(
        self, x: FloatArray, dt: float, accel_std: float, ang_accel_std: float
    ) -> FloatArray:
        return white_noise_q(dt, accel_std, ang_accel_std)


_REGISTRY: dict[str, Callable[[], DynamicsModel]] = {
    "constant_velocity": ConstantVelocity,
    "static": Static,
    "heading": Heading,
    "quadrotor": Quadrotor,
}


def register_dynamics(name: str, factory: Callable[[], DynamicsModel]) -> None:
    """Register a dynamics model factory under ``name`` (replacing any previous one)."""
    if not name or not isinstance(name, str):
        raise ValueError("a dynamics model needs a non-empty name")
    _REGISTRY[name] = factory


def get_dynamics(name: str) -> DynamicsModel:
    """A new instance of the dynamics model registered under ``name``.

    Raises:
        KeyError: for an unknown name (the message lists the registered ones).
    """
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise KeyError(
            f"unknown dynamics model {name!r}; registered: {', '.join(sorted(_REGISTRY))}"
        ) from None
    return factory()


def available_dynamics() -> tuple[str, ...]:
    """Names of the registered dynamics models, sorted."""
    return tuple(sorted(_REGISTRY))
