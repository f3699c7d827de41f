"""Run a tracker over a sequence's images: the library side of ``raptor measure``.

The first box of each object follows the NOCS / 6-PACK protocol: the initial pose of init.csv is
projected with the measurement model (the min-area rectangle of the class points projected by
the camera, :func:`initial_box_from_pose`), then uniform noise of up to ``init_noise`` of the
box's width and height is added to its centre, width and height (seeded). Alternatively the first
boxes are given explicitly (:class:`~raptor.io.InitBox`: ``--init-box``, init_box.csv). Frames
where the tracker's score is below ``min_score`` get no row.

:class:`BoxMeasurer` runs on any frames (a video, an image folder, a sequence's images: the
frame sources of :mod:`raptor.pipeline.sources`); :func:`measure_sequence` on a sequence
directory.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import cv2
import numpy as np

from raptor.camera import Camera
from raptor.errors import InputError
from raptor.frontend.track import (
    DEFAULT_TRACKER,
    BoxTracker,
    TrackResult,
    as_angled_box,
    make_tracker,
)
from raptor.geometry import canonical_box, min_area_rect, transform_points
from raptor.io import BoxTable, InitBox, Sequence
from raptor.objects import ObjectClass

__all__ = [
    "BoxMeasurer",
    "MeasureConfig",
    "MeasureResult",
    "init_boxes_from_init_csv",
    "initial_box_from_pose",
    "measure_sequence",
    "noisy_initial_box",
]


@dataclass(frozen=True)
class MeasureConfig:
    """Options of :func:`measure_sequence`.

    Attributes:
        tracker: registered tracker name.
        tracker_config: options passed to the tracker's factory.
        init_box: (:func:`measure_sequence`) an explicit first box ``(cx, cy, w, h, angle)`` for
            the object of init.csv's first row (or of the only class), in frame 0, or None to
            use init.csv; :class:`~raptor.io.InitBox` lists are the general form.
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


class FrameLike(Protocol):
    """A frame as the measurer reads it (:class:`raptor.pipeline.sources.Frame`)."""

    @property
    def index(self) -> int: ...

    @property
    def timestamp(self) -> float: ...

    @property
    def image(self) -> np.ndarray: ...


class BoxMeasurer:
    """Follow objects from their first boxes through frames with one tracker each.

    ``add`` the first boxes (:class:`~raptor.io.InitBox` with object_id and class set), then
    ``step`` every frame in order; an object starts in its box's frame (or the first frame
    after it): its row there is the box itself with score 1, later rows the tracker's boxes.
    """

    def __init__(self, config: MeasureConfig = MeasureConfig()) -> None:
        make_tracker(config.tracker, config.tracker_config)  # unknown names fail here
        self.config = config
        self._pending: list[InitBox] = []
        self._trackers: dict[int, tuple[str, BoxTracker]] = {}
        self._rows: list[tuple[Any, ...]] = []
        self.initial_boxes: dict[int, np.ndarray] = {}
        self.seconds = 0.0

    def add(self, boxes: Iterable[InitBox]) -> None:
        """Objects to start from these boxes (object_id and class set; ids not yet used)."""
        for b in boxes:
            if b.object_id is None or b.class_name is None:
                raise b.fail("an init box needs an object_id and a class")
            if b.object_id in self._trackers or any(p.object_id == b.object_id
                                                    for p in self._pending):
                raise b.fail(f"object_id {b.object_id} has two init boxes")
            self._pending.append(b)

    @property
    def first_frame(self) -> int | None:
        """The earliest frame an object still has to start in (None: none pending)."""
        return min((b.frame for b in self._pending), default=None)

    def step(self, frame: FrameLike) -> None:
        """Start the objects due in ``frame`` and track the others into it."""
        img, f, ts = frame.image, int(frame.index), float(frame.timestamp)
        due = [b for b in self._pending if b.frame <= f]
        self._pending = [b for b in self._pending if b.frame > f]
        started = set()
        for b in due:
            assert b.object_id is not None and b.class_name is not None
            t0 = time.perf_counter()
            tr = make_tracker(self.config.tracker, self.config.tracker_config)
            tr.init(img, b.angled)
            self.seconds += time.perf_counter() - t0
            self._trackers[b.object_id] = (b.class_name, tr)
            self.initial_boxes[b.object_id] = b.angled
            self._row(f, ts, b.object_id, b.class_name, TrackResult(b.angled, 1.0))
            started.add(b.object_id)
        for oid, (cname, tr) in sorted(self._trackers.items()):
            if oid in started:
                continue
            t0 = time.perf_counter()
            res = tr.update(img)
            self.seconds += time.perf_counter() - t0
            self._row(f, ts, oid, cname, res)

    def _row(self, f: int, ts: float, oid: int, cname: str, res: TrackResult) -> None:
        self._rows.append((f, ts, oid, cname, *(float(x) for x in res.box), float(res.score)))

    def result(self) -> MeasureResult:
        """The boxes so far (rows sorted by frame, then object_id)."""
        rows = sorted(self._rows, key=lambda r: (r[0], r[2]))
        all_boxes = BoxTable.from_rows(rows)
        keep = all_boxes.score >= self.config.min_score
        return MeasureResult(all_boxes.take(keep), all_boxes, dict(self.initial_boxes),
                             self.seconds)


def init_boxes_from_init_csv(sequence: Sequence, noise: float, seed: int
                             ) -> tuple[InitBox, ...]:
    """The NOCS / 6-PACK first boxes: each init.csv pose projected with the measurement model,
    with uniform noise up to ``noise`` of its w and h (seeded).

    Raises:
        InputError: no init.csv (or an empty one).
    """
    if sequence.init is None or len(sequence.init) == 0:
        raise InputError("init.csv is missing or empty (give an initial box instead)",
                         sequence.root / "init.csv")
    rng = np.random.default_rng(seed)
    ini, out = sequence.init, []
    for i in range(len(ini)):
        cname = str(ini.class_name[i])
        b = initial_box_from_pose(sequence.camera, sequence.classes[cname],
                                  ini.position[i], ini.quat_xyzw[i])
        box = noisy_initial_box(b, noise, rng)
        out.append(InitBox((float(box[0]), float(box[1]), float(box[2]), float(box[3]),
                            float(box[4])), int(ini.frame[i]), int(ini.object_id[i]), cname,
                           sequence.root / "init.csv"))
    return tuple(out)


def _read_image(path: Any) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise InputError("cannot read image", path)
    return img


@dataclass(frozen=True)
class _SeqFrame:
    index: int
    timestamp: float
    image: np.ndarray


def measure_sequence(sequence: Sequence, config: MeasureConfig = MeasureConfig(),
                     progress: Callable[[Iterable[int], int], Iterator[int]] | None = None,
                     init_boxes: Iterable[InitBox] | None = None) -> MeasureResult:
    """Track every object of ``sequence`` through its images and return the boxes: from
    ``init_boxes`` when given, else from ``config.init_box``, else from init.csv.

    Raises:
        InputError: no images, no init.csv and no init box, bad init box.
    """
    if sequence.image_paths is None:
        raise InputError("the sequence has no images/ directory", sequence.root / "images")
    if init_boxes is not None:
        starts = tuple(init_boxes)
    elif config.init_box is not None:
        starts = (_legacy_init_box(sequence, config.init_box),)
    else:
        starts = init_boxes_from_init_csv(sequence, config.init_noise, config.seed)
    measurer = BoxMeasurer(config)
    measurer.add(starts)
    first = measurer.first_frame or 0
    n = sequence.n_frames
    frames: Iterable[int] = range(first, n)
    if progress is not None:
        frames = progress(range(first, n), n - first)
    for f in frames:
        measurer.step(_SeqFrame(f, float(sequence.frames.timestamp[f]),
                                _read_image(sequence.image_paths[f])))
    return measurer.result()


def _legacy_init_box(sequence: Sequence, box: tuple[float, ...]) -> InitBox:
    """``MeasureConfig.init_box``: the object of init.csv's first row in its frame, or of the
    only class in frame 0."""
    b = as_angled_box(np.asarray(box, dtype=np.float64))
    values = (float(b[0]), float(b[1]), float(b[2]), float(b[3]), float(b[4]))
    if sequence.init is not None and len(sequence.init):
        return InitBox(values, int(sequence.init.frame[0]), int(sequence.init.object_id[0]),
                       str(sequence.init.class_name[0]))
    if len(sequence.classes) != 1:
        raise InputError("--init-box needs init.csv or a single class in objects.yaml",
                         sequence.root / "objects.yaml")
    return InitBox(values, 0, 0, next(iter(sequence.classes)))
