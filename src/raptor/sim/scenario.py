"""Simulated scenarios: camera and object trajectories in a world frame, with ground truth.

A :class:`Scenario` holds everything that is *true* about a simulated sequence: the camera
intrinsics, the object classes, the frame timestamps, the ego camera trajectory ``T_world_cam`` and
each object's trajectory ``T_world_obj``. Measurements (boxes, images) are derived from it
elsewhere (:mod:`raptor.sim.boxes`, the renderer).

World frame: metres, z up (gravity along -z). The camera frame is OpenCV's (x right, y down,
z forward). Quaternions are xyzw and kept sign-continuous along time.

Two scenarios are built by :func:`make_scenario`:

* ``drone``: an ego camera hovering near one end of a room, slowly drifting and yawing, watches a
  quadrotor fly a smooth random trajectory 1.5 to 9 m away. The quadrotor is upright, tilted
  along its acceleration (roll/pitch up to ``max_tilt_deg``), with a slowly varying yaw. Once per
  sequence (and once more per further 20 s) the camera yaws away and back (a deterministic
  "look-away" manoeuvre), so the target leaves and re-enters the view.
* ``tabletop``: one to three static objects stand upright on a table (top at z = 0); the camera
  orbits them at 0.4 to 1.2 m, looking at them from 15 to 60 deg elevation, over a partial orbit of
  90 to 270 deg, with smoothly varying radius, height and a little roll.

Randomness: :func:`sim_rng` gives independent, named streams derived from the seed, so that the
trajectory does not change when, for example, the box noise is changed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final

import numpy as np

from raptor.camera import Camera
from raptor.errors import InputError
from raptor.geometry import (
    quat_conjugate,
    quat_from_matrix,
    quat_multiply,
    quat_rotate,
)
from raptor.objects import ObjectClass, builtin_classes

SCENARIOS: Final[tuple[str, ...]] = ("drone", "tabletop")
TABLETOP_CLASSES: Final[tuple[str, ...]] = ("bottle", "bowl", "camera", "can", "laptop", "mug")
DEFAULT_FRAMES: Final[dict[str, int]] = {"drone": 300, "tabletop": 200}

#: Index of each named random stream (see :func:`sim_rng`). New consumers (e.g. the renderer)
#: append new names; existing indices never change, so existing outputs stay reproducible.
RNG_STREAMS: Final[dict[str, int]] = {
    "trajectory": 0,
    "timestamps": 1,
    "boxes": 2,
    "init": 3,
    "render": 4,
    "dataset": 5,
}

GRAVITY_M_S2: Final[float] = 9.81
DRONE_ROOM_SIZE: Final[tuple[float, float, float]] = (12.0, 10.0, 4.0)
TABLE_SIZE: Final[tuple[float, float, float]] = (1.2, 0.8, 0.04)


def sim_rng(seed: int, stream: str) -> np.random.Generator:
    """An independent random generator for one named stream of the simulation of ``seed``.

    Streams are children of ``np.random.SeedSequence(seed)`` with a fixed spawn key per name
    (:data:`RNG_STREAMS`), so drawing more or fewer numbers from one stream never changes another.
    """
    if stream not in RNG_STREAMS:
        raise ValueError(f"unknown random stream {stream!r}; known: {sorted(RNG_STREAMS)}")
    seq = np.random.SeedSequence(seed, spawn_key=(RNG_STREAMS[stream],))
    return np.random.default_rng(seq)


# ---------------------------------------------------------------------- data types


@dataclass(frozen=True)
class BoxNoise:
    """Noise model of simulated box measurements (see :func:`raptor.sim.boxes.simulate_boxes`).

    Attributes:
        center_std_px: Gaussian std of the box centre, per axis (pixels).
        size_std_px: Gaussian std of the box width and height (pixels).
        angle_std_rad: Gaussian std of the box angle (radians).
        outlier_rate: probability that a box is a gross error instead.
        outlier_shift_px: (min, max) length of an outlier's centre shift, random direction.
        outlier_scale: (min, max) factor applied to an outlier's width and height.
        shuffle: output each box in a random one of its equivalent representations
            ``(w, h, a)``, ``(h, w, a + pi/2)``, ``(w, h, a + pi)``.
        inlier_score: (min, max) uniform score of a normal box.
        outlier_score: (min, max) uniform score of an outlier.
    """

    center_std_px: float = 1.5
    size_std_px: float = 2.0
    angle_std_rad: float = math.radians(1.5)
    outlier_rate: float = 0.02
    outlier_shift_px: tuple[float, float] = (20.0, 100.0)
    outlier_scale: tuple[float, float] = (0.5, 1.5)
    shuffle: bool = True
    inlier_score: tuple[float, float] = (0.8, 1.0)
    outlier_score: tuple[float, float] = (0.3, 0.7)

    def __post_init__(self) -> None:
        for name in ("center_std_px", "size_std_px", "angle_std_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise InputError(f"box noise {name} must be a finite number >= 0, got {value}")
        if not 0.0 <= self.outlier_rate <= 1.0:
            raise InputError(f"outlier rate must be in [0, 1], got {self.outlier_rate}")
        for name in ("outlier_shift_px", "outlier_scale", "inlier_score", "outlier_score"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
                raise InputError(f"box noise {name} must be (min, max) with 0 <= min <= max")
        for name in ("inlier_score", "outlier_score"):
            if getattr(self, name)[1] > 1.0:
                raise InputError(f"box noise {name} must lie in [0, 1]")
        if self.outlier_scale[0] <= 0.0:
            raise InputError("box noise outlier_scale must be > 0")

    @classmethod
    def none(cls) -> BoxNoise:
        """Exact boxes: no Gaussian noise, no outliers, no representation shuffle, score 1."""
        return cls(
            center_std_px=0.0,
            size_std_px=0.0,
            angle_std_rad=0.0,
            outlier_rate=0.0,
            shuffle=False,
            inlier_score=(1.0, 1.0),
        )


@dataclass(frozen=True)
class SimConfig:
    """What to simulate (the CLI builds it from its options).

    Attributes:
        scenario: ``"drone"`` or ``"tabletop"``.
        seed: random seed; the same config gives the same sequence, byte for byte.
        frames: number of frames; None for the scenario's default (:data:`DEFAULT_FRAMES`).
        fps: nominal frame rate (Hz).
        timestamp_jitter_s: frame times are ``k / fps`` plus uniform jitter of this amplitude
            (so dt varies); must be below ``0.25 / fps``.
        width, height: image size in pixels.
        fx: focal length in pixels (fy = fx, principal point at the image centre); None for
            ``525 * width / 640`` (about 63 deg horizontal field of view).
        distortion: plumb_bob coefficients ``(k1, k2, p1, p2, k3)`` of the simulated camera.
        class_name: class of the object(s): tabletop default is drawn by the seed from
            :data:`TABLETOP_CLASSES`; drone default ``"quadrotor"``.
        n_objects: objects in the scene (tabletop 1 to 3; drone 1).
        noise: box measurement noise.
        init_noise_m: amplitude of the uniform per-axis translation noise added to init.csv.
        max_tilt_deg: drone roll/pitch limit.
        camera_poses: write camera_poses.txt; False withholds the camera's poses, so that a
            run of the sequence has none (the default setting of a real camera).
    """

    scenario: str = "drone"
    seed: int = 0
    frames: int | None = None
    fps: float = 30.0
    timestamp_jitter_s: float = 0.002
    width: int = 640
    height: int = 480
    fx: float | None = None
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    class_name: str | None = None
    n_objects: int = 1
    noise: BoxNoise = field(default_factory=BoxNoise)
    init_noise_m: float = 0.02
    max_tilt_deg: float = 20.0
    camera_poses: bool = True

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIOS:
            raise InputError(f"unknown scenario {self.scenario!r}; choose one of {SCENARIOS}")
        if self.frames is not None and self.frames < 2:
            raise InputError(f"frames must be at least 2, got {self.frames}")
        if not (math.isfinite(self.fps) and self.fps > 0.0):
            raise InputError(f"fps must be > 0, got {self.fps}")
        if not 0.0 <= self.timestamp_jitter_s < 0.25 / self.fps:
            raise InputError(
                f"timestamp jitter must be in [0, {0.25 / self.fps:.4g}) s at {self.fps} fps, "
                f"got {self.timestamp_jitter_s}"
            )
        if self.width < 16 or self.height < 16:
            raise InputError(f"image size must be at least 16 x 16, got {self.width}x{self.height}")
        if self.fx is not None and not (math.isfinite(self.fx) and self.fx > 0.0):
            raise InputError(f"fx must be > 0, got {self.fx}")
        if self.scenario == "drone" and self.n_objects != 1:
            raise InputError(f"the drone scenario has exactly 1 object, got {self.n_objects}")
        if not 1 <= self.n_objects <= 3:
            raise InputError(f"objects must be 1 to 3, got {self.n_objects}")
        if not (math.isfinite(self.init_noise_m) and self.init_noise_m >= 0.0):
            raise InputError(f"init noise must be >= 0 m, got {self.init_noise_m}")
        if not 0.0 <= self.max_tilt_deg < 80.0:
            raise InputError(f"max tilt must be in [0, 80) deg, got {self.max_tilt_deg}")

    @property
    def n_frames(self) -> int:
        """Frame count after applying the scenario default."""
        return self.frames if self.frames is not None else DEFAULT_FRAMES[self.scenario]

    def camera(self) -> Camera:
        """The simulated camera: square pixels, principal point at the image centre."""
        fx = self.fx if self.fx is not None else 525.0 * self.width / 640.0
        return Camera.from_intrinsics(
            fx=fx,
            fy=fx,
            cx=(self.width - 1) / 2.0,
            cy=(self.height - 1) / 2.0,
            width=self.width,
            height=self.height,
            dist=np.asarray(self.distortion, dtype=np.float64),
        )


@dataclass(frozen=True)
class SimObject:
    """One simulated object and its world trajectory.

    Attributes:
        object_id: id written to the CSV files.
        class_name: key into :attr:`Scenario.classes`.
        p_world_obj: (m, 3) object origin in the world frame (metres), one row per frame.
        q_world_obj: (m, 4) orientation xyzw, one row per frame.
    """

    object_id: int
    class_name: str
    p_world_obj: np.ndarray
    q_world_obj: np.ndarray


@dataclass(frozen=True)
class Scenario:
    """Ground truth of a simulated sequence (see the module docstring for the frames).

    Attributes:
        name: ``"drone"`` or ``"tabletop"``.
        seed: the seed it was built from.
        camera: intrinsics.
        classes: the object classes used, by name.
        timestamps: (m,) frame times in seconds, strictly increasing, starting at 0.
        p_world_cam: (m, 3) camera (OpenCV frame) position in the world.
        q_world_cam: (m, 4) camera orientation xyzw (``R_world_cam`` maps camera to world).
        objects: the objects, each with (m, ...) trajectories.
        room_size: drone: room extents (x, y, z), floor at z = 0, centred at x = y = 0.
        table_size: tabletop: table (x, y, thickness), top at z = 0, centred at x = y = 0.
    """

    name: str
    seed: int
    camera: Camera
    classes: dict[str, ObjectClass]
    timestamps: np.ndarray
    p_world_cam: np.ndarray
    q_world_cam: np.ndarray
    objects: tuple[SimObject, ...]
    room_size: tuple[float, float, float] | None
    table_size: tuple[float, float, float] | None

    @property
    def n_frames(self) -> int:
        return int(self.timestamps.shape[0])

    def poses_cam_obj(self, object_index: int) -> tuple[np.ndarray, np.ndarray]:
        """``T_cam_obj = inv(T_world_cam) T_world_obj`` of object ``object_index`` (position in
        :attr:`objects`, not its id).

        Returns:
            ``p_cam_obj`` (m, 3) metres and ``q_cam_obj`` (m, 4) xyzw, sign-continuous.
        """
        obj = self.objects[object_index]
        q_cam_world = quat_conjugate(self.q_world_cam)
        p_cam_obj = quat_rotate(q_cam_world, obj.p_world_obj - self.p_world_cam)
        q_cam_obj = _sign_continuous(quat_multiply(q_cam_world, obj.q_world_obj))
        return p_cam_obj, q_cam_obj

    def ranges(self, object_index: int) -> np.ndarray:
        """(m,) distance from the camera centre to the object's origin (metres)."""
        p_cam_obj, _ = self.poses_cam_obj(object_index)
        out: np.ndarray = np.linalg.norm(p_cam_obj, axis=-1)
        return out


# ---------------------------------------------------------------------- helpers


def _sign_continuous(q: np.ndarray) -> np.ndarray:
    """(m, 4) -> (m, 4): flip signs so consecutive quaternions have a non-negative dot product and
    the first has w >= 0."""
    q = np.array(q, dtype=np.float64)
    if q.shape[0] == 0:
        return q
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    flips = np.concatenate([[1.0 if q[0, 3] >= 0.0 else -1.0], np.where(dots < 0.0, -1.0, 1.0)])
    out: np.ndarray = q * np.cumprod(flips)[:, None]
    return out


def _sines(t: np.ndarray, amp: np.ndarray, omega: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Sum of sinusoids: (m,) times, (k,) amplitudes / angular rates / phases -> (m,)."""
    out: np.ndarray = np.sin(t[:, None] * omega[None, :] + phase[None, :]) @ amp
    return out


def _random_sines(
    rng: np.random.Generator, total_amp: float, periods: tuple[tuple[float, float], ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random sum-of-sines parameters whose amplitudes sum to ``total_amp`` (so the signal stays
    within +- total_amp); one component per (min, max) period range in seconds."""
    k = len(periods)
    share = rng.dirichlet(np.full(k, 2.0))
    amp = total_amp * share
    omega = np.array([2.0 * math.pi / rng.uniform(lo, hi) for lo, hi in periods])
    phase = rng.uniform(0.0, 2.0 * math.pi, size=k)
    return amp, omega, phase


def _smoothstep5(s: np.ndarray) -> np.ndarray:
    """Quintic smoothstep on [0, 1] (C2), clamped outside."""
    s = np.clip(s, 0.0, 1.0)
    out: np.ndarray = s * s * s * (10.0 + s * (-15.0 + 6.0 * s))
    return out


def _normalize(v: np.ndarray) -> np.ndarray:
    out: np.ndarray = v / np.linalg.norm(v, axis=-1, keepdims=True)
    return out


def _look_rotation(forward_world: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """(m, 3) viewing directions and (m,) roll (rad, about the optical axis) -> (m, 3, 3)
    ``R_world_cam`` of an OpenCV camera whose x axis is horizontal (before roll)."""
    z_c = _normalize(forward_world)
    up = np.broadcast_to(np.array([0.0, 0.0, 1.0]), z_c.shape)
    x_c = _normalize(np.cross(z_c, up))
    y_c = np.cross(z_c, x_c)
    cr = np.cos(roll)[:, None]
    sr = np.sin(roll)[:, None]
    x_r = cr * x_c + sr * y_c
    y_r = -sr * x_c + cr * y_c
    out: np.ndarray = np.stack([x_r, y_r, z_c], axis=-1)
    return out


def _rot_z(angle: np.ndarray) -> np.ndarray:
    """(m,) -> (m, 3, 3) rotations about world z."""
    c, s = np.cos(angle), np.sin(angle)
    zero, one = np.zeros_like(angle), np.ones_like(angle)
    out: np.ndarray = np.stack(
        [np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1), np.stack([zero, zero, one], -1)],
        axis=-2,
    )
    return out


def upright_rotation(up_axis_obj: np.ndarray | None) -> np.ndarray:
    """(3, 3) ``R`` with ``R @ up_axis_obj = +z``: turns an object upright (identity for an object
    whose up axis is z or unknown)."""
    if up_axis_obj is None:
        return np.eye(3)
    u = _normalize(np.asarray(up_axis_obj, dtype=np.float64))
    ez = np.array([0.0, 0.0, 1.0])
    axis = np.cross(u, ez)
    s = float(np.linalg.norm(axis))
    c = float(u @ ez)
    if s < 1e-12:
        return np.eye(3) if c > 0.0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    out: np.ndarray = np.eye(3) + s * kx + (1.0 - c) * (kx @ kx)
    return out


def _timestamps(n: int, fps: float, jitter_s: float, rng: np.random.Generator) -> np.ndarray:
    """(n,) times ``k / fps + U(-jitter, jitter)``, the first exactly 0."""
    t = np.arange(n, dtype=np.float64) / fps
    jitter = rng.uniform(-jitter_s, jitter_s, size=n)
    jitter[0] = 0.0
    out: np.ndarray = t + jitter
    return out


def _resolve_classes(config: SimConfig, rng: np.random.Generator) -> list[ObjectClass]:
    library = builtin_classes()
    if config.scenario == "drone":
        names = [config.class_name or "quadrotor"]
    else:
        # Always draw the same numbers, so that naming the class keeps the rest of the stream.
        order = [str(c) for c in rng.permutation(np.asarray(TABLETOP_CLASSES))]
        first = config.class_name or order[0]
        others = [c for c in order if c != first]
        names = [first, *others[: config.n_objects - 1]]
    for name in names:
        if name not in library:
            raise InputError(
                f"unknown class {name!r}; built-in classes: {', '.join(sorted(library))}"
            )
    return [library[name] for name in names]


def _bounding_radius(cls: ObjectClass) -> float:
    return float(np.max(np.linalg.norm(np.asarray(cls.points, dtype=np.float64), axis=-1)))


# ---------------------------------------------------------------------- drone scenario


@dataclass(frozen=True)
class _DroneMotion:
    cam_base: np.ndarray  # (3,)
    cam_sines: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]  # x, y, z drift
    range_mid: float
    range_sines: tuple[np.ndarray, np.ndarray, np.ndarray]
    az_sines: tuple[np.ndarray, np.ndarray, np.ndarray]
    z_mid: float
    z_sines: tuple[np.ndarray, np.ndarray, np.ndarray]

    def camera_position(self, t: np.ndarray) -> np.ndarray:
        drift = np.stack([_sines(t, *s) for s in self.cam_sines], axis=-1)
        out: np.ndarray = self.cam_base + drift
        return out

    def target_position(self, t: np.ndarray) -> np.ndarray:
        r = self.range_mid + _sines(t, *self.range_sines)
        az = _sines(t, *self.az_sines)
        x = self.cam_base[0] + r * np.cos(az)
        y = self.cam_base[1] + r * np.sin(az)
        z = self.z_mid + _sines(t, *self.z_sines)
        out: np.ndarray = np.stack([x, y, z], axis=-1)
        return out


def _drone_scenario(
    config: SimConfig, camera: Camera, classes: list[ObjectClass], t: np.ndarray,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, tuple[SimObject, ...]]:
    duration = float(t[-1]) if t[-1] > 0 else 1.0
    cls = classes[0]
    motion = _drone_motion(rng, DRONE_ROOM_SIZE)
    p_cam = motion.camera_position(t)
    p_obj = motion.target_position(t)
    q_obj = _quadrotor_attitude(motion, t, p_obj, config.max_tilt_deg, cls, rng)
    q_cam = _drone_camera_attitude(p_cam, p_obj, t, duration, camera, cls, rng)
    obj = SimObject(object_id=0, class_name=cls.name, p_world_obj=p_obj, q_world_obj=q_obj)
    return p_cam, q_cam, (obj,)


def _drone_motion(rng: np.random.Generator, room: tuple[float, float, float]) -> _DroneMotion:
    """The ego camera's and the target's paths of a drone scenario."""
    # Ego camera: hovers 1 m from the -x wall, drifting slowly.
    cam_base = np.array([-room[0] / 2.0 + 1.0, rng.uniform(-0.5, 0.5), 1.5])
    cam_sines = (
        _random_sines(rng, 0.25, ((8.0, 20.0), (5.0, 12.0))),
        _random_sines(rng, 0.30, ((8.0, 20.0), (5.0, 12.0))),
        _random_sines(rng, 0.10, ((6.0, 15.0),)),
    )
    # Target: range 2.0..8.5 m horizontally from the camera's mean position, bearing within
    # +-15 deg, height 1.15..1.85 m: inside the room with > 0.5 m to spare, always in the view
    # vertically.
    r_lo, r_hi = 2.0, 8.5
    range_mid = rng.uniform(3.0, 6.5)
    range_amp = rng.uniform(0.8, 1.0) * min(range_mid - r_lo, r_hi - range_mid)
    return _DroneMotion(
        cam_base=cam_base,
        cam_sines=cam_sines,
        range_mid=range_mid,
        range_sines=_random_sines(rng, range_amp, ((8.0, 16.0), (4.0, 8.0), (3.0, 5.5))),
        az_sines=_random_sines(
            rng, math.radians(rng.uniform(8.0, 15.0)), ((7.0, 15.0), (4.0, 8.0), (3.0, 5.5))
        ),
        z_mid=1.5,
        z_sines=_random_sines(rng, rng.uniform(0.15, 0.35), ((6.0, 14.0), (3.0, 6.0))),
    )


def _quadrotor_attitude(
    motion: _DroneMotion, t: np.ndarray, p_obj: np.ndarray, max_tilt_deg: float,
    cls: ObjectClass, rng: np.random.Generator,
) -> np.ndarray:
    """Quadrotor attitude ``(m, 4)`` q_world_obj: thrust along (acceleration + g), tilt limited,
    slowly varying heading."""
    h = 1e-3
    accel = (
        motion.target_position(t + h) - 2.0 * p_obj + motion.target_position(t - h)
    ) / (h * h)
    thrust = accel + np.array([0.0, 0.0, GRAVITY_M_S2])
    horiz = thrust[:, :2]
    horiz_norm = np.linalg.norm(horiz, axis=-1)
    max_h = math.tan(math.radians(max_tilt_deg)) * thrust[:, 2]
    scale = np.where(horiz_norm > max_h, max_h / np.maximum(horiz_norm, 1e-12), 1.0)
    thrust = np.concatenate([horiz * scale[:, None], thrust[:, 2:]], axis=-1)
    z_b = _normalize(thrust)
    yaw = (
        rng.uniform(-math.pi, math.pi)
        + rng.uniform(-0.4, 0.4) * t
        + _sines(t, *_random_sines(rng, rng.uniform(0.0, 0.6), ((5.0, 12.0),)))
    )
    heading = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=-1)
    y_b = _normalize(np.cross(z_b, heading))
    x_b = np.cross(y_b, z_b)
    r_att = np.stack([x_b, y_b, z_b], axis=-1)
    r_world_obj = r_att @ upright_rotation(cls.up_axis)
    q: np.ndarray = _sign_continuous(quat_from_matrix(r_world_obj))
    return q


def _drone_camera_attitude(
    p_cam: np.ndarray, p_obj: np.ndarray, t: np.ndarray, duration: float, camera: Camera,
    cls: ObjectClass, rng: np.random.Generator,
) -> np.ndarray:
    """The ego camera's attitude ``(m, 4)`` q_world_cam: its heading partly follows the target's
    bearing, sways a little, and once per started 20 s yaws away far enough that the target
    leaves the view, then comes back."""
    rel = p_obj - p_cam
    bearing = np.arctan2(rel[:, 1], rel[:, 0])
    half_fov = math.atan2(camera.width / 2.0, camera.fx)
    obj_half_angle = math.asin(min(1.0, _bounding_radius(cls) / 1.5))
    look_amp = half_fov + math.radians(23.0) + obj_half_angle + math.radians(6.0)
    # One look-away per started 20 s (at least one), each inside its own segment of the sequence.
    n_looks = max(1, int(duration // 20.0))
    segment = duration / n_looks
    window = min(4.4, 0.5 * segment)
    ramp, hold = 0.41 * window, 0.18 * window
    look = np.zeros_like(t)
    for k in range(n_looks):
        lo = k * segment + 0.2 * segment
        t0 = rng.uniform(lo, max(lo, (k + 0.8) * segment - window))
        side = 1.0 if rng.uniform() < 0.5 else -1.0
        look += side * (
            _smoothstep5((t - t0) / ramp) - _smoothstep5((t - t0 - ramp - hold) / ramp)
        )
    sway = _sines(t, *_random_sines(rng, math.radians(3.0), ((6.0, 14.0),)))
    cam_yaw = 0.4 * bearing + sway + look_amp * look
    pitch = _sines(t, *_random_sines(rng, math.radians(3.0), ((5.0, 12.0),)))
    roll = _sines(t, *_random_sines(rng, math.radians(2.0), ((5.0, 12.0),)))
    forward = np.stack(
        [np.cos(cam_yaw) * np.cos(pitch), np.sin(cam_yaw) * np.cos(pitch), np.sin(pitch)], axis=-1
    )
    q: np.ndarray = _sign_continuous(quat_from_matrix(_look_rotation(forward, roll)))
    return q


# ---------------------------------------------------------------------- tabletop scenario


def _place_objects(
    classes: list[ObjectClass], rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Upright, non-overlapping placements on the table: (k, 3) positions, (k, 3, 3) rotations."""
    rotations = []
    heights = []
    radii = []
    for cls in classes:
        r_up = _rot_z(np.array([rng.uniform(-math.pi, math.pi)]))[0] @ upright_rotation(
            cls.up_axis
        )
        pts = np.asarray(cls.points, dtype=np.float64) @ r_up.T
        rotations.append(r_up)
        heights.append(-float(pts[:, 2].min()))  # origin height that puts the lowest point on z=0
        radii.append(float(np.max(np.linalg.norm(pts[:, :2], axis=-1))))
    xy = np.zeros((len(classes), 2))
    xy[0] = rng.uniform(-0.03, 0.03, size=2)
    for i in range(1, len(classes)):
        for _ in range(2000):
            reach = radii[0] + radii[i] + 0.06
            angle = rng.uniform(-math.pi, math.pi)
            cand = xy[0] + rng.uniform(radii[0] + radii[i] + 0.02, reach) * np.array(
                [math.cos(angle), math.sin(angle)]
            )
            gaps = np.linalg.norm(xy[:i] - cand, axis=-1) - np.asarray(radii[:i]) - radii[i]
            if np.all(gaps > 0.02):
                xy[i] = cand
                break
        else:  # pragma: no cover - geometry makes this practically impossible
            raise InputError(f"could not place {len(classes)} objects without overlap")
    positions = np.concatenate([xy, np.asarray(heights)[:, None]], axis=-1)
    return positions, np.stack(rotations)


def _tabletop_scenario(
    config: SimConfig, camera: Camera, classes: list[ObjectClass], t: np.ndarray,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, tuple[SimObject, ...]]:
    m = t.shape[0]
    duration = float(t[-1]) if t[-1] > 0 else 1.0
    positions, rotations = _place_objects(classes, rng)
    look_at = positions.mean(axis=0)
    spread = float(np.max(np.linalg.norm(positions - look_at, axis=-1)))

    # Orbit radius: keep every object 0.4..1.2 m from the camera, and back off enough for the
    # whole group to fit in the view where that is possible.
    scene_pts = np.concatenate(
        [np.asarray(c.points, dtype=np.float64) @ r.T + p
         for c, r, p in zip(classes, rotations, positions, strict=True)]
    )
    scene_radius = float(np.max(np.linalg.norm(scene_pts - look_at, axis=-1)))
    half_fov = math.atan2(min(camera.width, camera.height) / 2.0, camera.fx)
    fit = scene_radius / math.sin(0.8 * half_fov)
    rho_hi = 1.15 - spread
    rho_lo = min(max(0.45 + spread, fit), rho_hi)
    rho_mid = 0.5 * (rho_lo + rho_hi)
    rho = rho_mid + _sines(
        t, *_random_sines(rng, 0.5 * (rho_hi - rho_lo) * rng.uniform(0.6, 1.0),
                          ((0.6 * duration, 1.2 * duration), (0.3 * duration, 0.6 * duration)))
    )
    e_mid = math.radians(rng.uniform(25.0, 45.0))
    e_amp = rng.uniform(0.5, 1.0) * min(e_mid - math.radians(15.0), math.radians(60.0) - e_mid)
    elev = e_mid + _sines(t, *_random_sines(rng, e_amp, ((0.5 * duration, 1.5 * duration),)))
    sweep = math.radians(rng.uniform(90.0, 270.0)) * (1.0 if rng.uniform() < 0.5 else -1.0)
    azim = (
        rng.uniform(-math.pi, math.pi)
        + sweep * (t / duration)
        + _sines(t, *_random_sines(rng, 0.05 * abs(sweep), ((0.3 * duration, 0.7 * duration),)))
    )
    p_cam = look_at + rho[:, None] * np.stack(
        [np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)], axis=-1
    )
    # Hand-held: the aim point wanders a few centimetres, the camera rolls a few degrees.
    aim = look_at + np.stack(
        [_sines(t, *_random_sines(rng, 0.02, ((2.0, 6.0),))) for _ in range(3)], axis=-1
    )
    roll = _sines(t, *_random_sines(rng, math.radians(3.0), ((3.0, 8.0),)))
    q_cam = _sign_continuous(quat_from_matrix(_look_rotation(aim - p_cam, roll)))
    objects = tuple(
        SimObject(
            object_id=i,
            class_name=cls.name,
            p_world_obj=np.repeat(positions[i][None, :], m, axis=0),
            q_world_obj=np.repeat(_sign_continuous(quat_from_matrix(rotations[i])[None, :]), m, 0),
        )
        for i, cls in enumerate(classes)
    )
    return p_cam, q_cam, objects


# ---------------------------------------------------------------------- entry point


def make_scenario(config: SimConfig) -> Scenario:
    """Build the ground-truth scenario described by ``config`` (deterministic for its seed).

    Only the ``"trajectory"`` and ``"timestamps"`` random streams are used, so box noise and init
    noise settings never change the scenario.
    """
    rng = sim_rng(config.seed, "trajectory")
    camera = config.camera()
    classes = _resolve_classes(config, rng)
    t = _timestamps(
        config.n_frames, config.fps, config.timestamp_jitter_s,
        sim_rng(config.seed, "timestamps"),
    )
    if config.scenario == "drone":
        p_cam, q_cam, objects = _drone_scenario(config, camera, classes, t, rng)
        room: tuple[float, float, float] | None = DRONE_ROOM_SIZE
        table: tuple[float, float, float] | None = None
    else:
        p_cam, q_cam, objects = _tabletop_scenario(config, camera, classes, t, rng)
        room, table = None, TABLE_SIZE
    return Scenario(
        name=config.scenario,
        seed=config.seed,
        camera=camera,
        classes={c.name: c for c in classes},
        timestamps=t,
        p_world_cam=p_cam,
        q_world_cam=q_cam,
        objects=objects,
        room_size=room,
        table_size=table,
    )

