"""Run a tracker over a sequence's images: the library side of ``raptor measure``.

The first box of each object follows the NOCS / 6-PACK protocol: the initial pose of init.csv is
projected with the measurement model (the min-area rectangle of the class points projected by
the camera, :func:`initial_box_from_pose`), then uniform noise of up to ``init_noise`` of the
box's width and height is added to its centre, width and height (seeded). Alternatively a box is
given explicitly. Frames where the tracker's score is below ``min_score`` get no row.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from raptor.camera import Camera
from raptor.errors import InputError
from raptor.frontend.track import DEFAULT_TRACKER, TrackResult, as_angled_box, make_tracker
from raptor.geometry import canonical_box, min_area_rect, transform_points
from raptor.io import BoxTable, Sequence
from raptor.objects import ObjectClass

__all__ = ["MeasureConfig", "MeasureResult", "initial_box_from_pose", "measure_sequence",
           "noisy_initial_box"]


@dataclass(frozen=True)
class MeasureConfig:
    """Options of :func:`measure_sequence`.

    Attributes:
        tracker: registered tracker name.
        tracker_config: options passed to the tracker's factory.
        init_box: explicit first box ``(cx, cy, w, h, angle)`` for every object, or None to use
            init.csv.
        init_noise: uniform noise bound on the first box, as a share of its w and h.
        seed: seed of that noise.
        min_score: rows with a lower score are not written (the object is lost there).
    """

    tracker: str = DEFAULT_TRACKER
    tracker_config: Mapping[str, Any] = field(default_factory=dict)
    init_box: tuple[float, float, float, float, float] | None = None
    init_noise: float = 0.05
    seed: int = 0
    min_score: float = 0.3


@dataclass(frozen=True, eq=False)
class MeasureResult:
    """``boxes``: the rows written (score >= min_score); ``all_boxes``: every tracker output
    (including low-score frames); ``initial_boxes``: object_id -> first box (5,);
    ``seconds``: time spent in the trackers."""

    boxes: BoxTable
    all_boxes: BoxTable
    initial_boxes: dict[int, np.ndarray]
    seconds: float


def initial_box_from_pose(camera: Camera, cls: ObjectClass, p_cam_obj: np.ndarray,
                          q_cam_obj: np.ndarray) -> np.ndarray:
    """Measurement model: min-area box ``(5,)`` of the class points projected from pose
    ``p_cam_obj (3,)``, ``q_cam_obj (4,)`` xyzw (the class's user frame: its ``vertices``)."""
    uv = camera.project(transform_points(p_cam_obj, q_cam_obj, cls.vertices))
    if not np.all(np.isfinite(uv)):
        raise InputError(f"the initial pose of a {cls.name} puts points behind the camera")
    return min_area_rect(uv)


def noisy_initial_box(box: np.ndarray, noise: float, rng: np.random.Generator) -> np.ndarray:
    """``box (5,)`` with uniform noise in ``[-noise, noise]`` x (w, h) on cx, w and cy, h."""
    b = np.asarray(box, dtype=np.float64).copy()
    u = rng.uniform(-noise, noise, size=4)
    b[0] += u[0] * b[2]
    b[1] += u[1] * b[3]
    b[2] *= 1.0 + u[2]
    b[3] *= 1.0 + u[3]
    return canonical_box(b)


def _read_image(path: Any) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise InputError("cannot read image", path)
    return img


def measure_sequence(sequence: Sequence, config: MeasureConfig = MeasureConfig(),
                     progress: Callable[[Iterable[int], int], Iterator[int]] | None = None
                     ) -> MeasureResult:
    """Track every object of ``sequence`` (from init.csv, or ``config.init_box``) through its
    images and return the boxes.

    Raises:
        InputError: no images, no init.csv and no init box, bad init box.
    """
    import time

    if sequence.image_paths is None:
        raise InputError("the sequence has no images/ directory", sequence.root / "images")
    rng = np.random.default_rng(config.seed)
    starts: list[tuple[int, int, str, np.ndarray]] = []   # frame, object_id, class, box
    if config.init_box is not None:
        b = as_angled_box(np.asarray(config.init_box, dtype=np.float64))
        if sequence.init is not None and len(sequence.init):
            oid, cname = int(sequence.init.object_id[0]), str(sequence.init.class_name[0])
            frame0 = int(sequence.init.frame[0])
        else:
            if len(sequence.classes) != 1:
                raise InputError("--init-box needs init.csv or a single class in objects.yaml",
                                 sequence.root / "objects.yaml")
            oid, cname, frame0 = 0, next(iter(sequence.classes)), 0
        starts.append((frame0, oid, cname, b))
    else:
        if sequence.init is None or len(sequence.init) == 0:
            raise InputError("init.csv is missing or empty (give an initial box instead)",
                             sequence.root / "init.csv")
        ini = sequence.init
        for i in range(len(ini)):
            cname = str(ini.class_name[i])
            b = initial_box_from_pose(sequence.camera, sequence.classes[cname],
                                      ini.position[i], ini.quat_xyzw[i])
            starts.append((int(ini.frame[i]), int(ini.object_id[i]), cname,
                           noisy_initial_box(b, config.init_noise, rng)))
    n = sequence.n_frames
    trackers: dict[int, Any] = {}
    rows: list[tuple[Any, ...]] = []
    first = min(s[0] for s in starts)
    frames: Iterable[int] = range(first, n)
    if progress is not None:
        frames = progress(range(first, n), n - first)
    seconds = 0.0
    initial: dict[int, np.ndarray] = {}
    for f in frames:
        img = _read_image(sequence.image_paths[f])
        ts = float(sequence.frames.timestamp[f])
        for frame0, oid, cname, b in starts:
            if f < frame0:
                continue
            t0 = time.perf_counter()
            if f == frame0:
                tr = make_tracker(config.tracker, config.tracker_config)
                tr.init(img, b)
                trackers[oid] = tr
                initial[oid] = b
                res = TrackResult(b, 1.0)
            else:
                res = trackers[oid].update(img)
            seconds += time.perf_counter() - t0
            z = res.box
            rows.append((f, ts, oid, cname, *(float(x) for x in z), float(res.score)))
    all_boxes = BoxTable.from_rows(rows)
    keep = all_boxes.score >= config.min_score
    return MeasureResult(all_boxes.take(keep), all_boxes, initial, seconds)
