"""Sinks of the image loop: poses.csv, boxes.csv and the overlay video, written frame by frame
(:class:`~raptor.pipeline.loop.LoopSink`), and :class:`StampSink`, which keeps each frame's input
stamp for the outputs that must carry it exactly (bags)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from raptor.camera import Camera
from raptor.objects import ObjectClass
from raptor.pipeline.frames import FrameStamp, frame_stamp
from raptor.pipeline.track import Status

if TYPE_CHECKING:
    from raptor.pipeline.loop import LoopFrameResult
    from raptor.pipeline.sources import Frame


class PoseCsvSink:
    """poses.csv written as the run goes (flushed every frame: a killed run leaves a readable
    file of the frames done)."""

    stage = "io"

    def __init__(self, path: str | Path) -> None:
        from raptor.pipeline.writers import PoseWriter

        self.path = Path(path)
        self._writer = PoseWriter(self.path)

    @property
    def rows(self) -> int:
        return self._writer.rows

    def write(self, frame: Frame, result: LoopFrameResult) -> None:
        self._writer.write_frame(result.record)

    def close(self) -> None:
        self._writer.close()


class StampSink:
    """Keeps every frame's :class:`~raptor.pipeline.frames.FrameStamp` (the input's exact stamp
    in integer ns and its frame id; :func:`~raptor.pipeline.frames.frame_stamp`) by frame index,
    for outputs written after the run (``--bag-out``: pose messages stamped exactly as the input
    image messages). ``stamps`` stays readable after ``close`` and after an interrupted run."""

    stage = "io"

    def __init__(self) -> None:
        self.stamps: dict[int, FrameStamp] = {}

    def write(self, frame: Frame, result: LoopFrameResult) -> None:
        self.stamps[int(result.frame)] = frame_stamp(frame)

    def close(self) -> None:
        """Nothing to release; the stamps are kept."""


#: Columns of the loop's boxes.csv: the contract's, plus the measurement's source and outcome.
LOOP_BOX_COLUMNS: tuple[str, ...] = (
    "frame", "timestamp", "object_id", "class", "cx", "cy", "w", "h", "angle", "score",
    "source", "outcome",
)


class BoxCsvSink:
    """OUT/boxes.csv: every measurement the loop gave a filter, with its ``source`` (detector |
    tracker | init_box) and ``outcome`` columns after the contract's; written and flushed per
    frame."""

    stage = "io"

    def __init__(self, path: str | Path) -> None:
        from raptor.io import format_float, format_timestamp

        self._ff, self._ft = format_float, format_timestamp
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rows = 0
        self._fh: Any = open(self.path, "w", encoding="utf-8", newline="\n")
        self._fh.write(",".join(LOOP_BOX_COLUMNS) + "\n")
        self._fh.flush()

    def write(self, frame: Frame, result: LoopFrameResult) -> None:
        if self._fh is None:
            raise ValueError(f"{self.path} is closed")
        ff = self._ff
        for m in result.measurements:
            cells = [str(result.frame), self._ft(result.timestamp), str(m.object_id),
                     m.class_name, *(ff(float(v)) for v in m.box), ff(m.score), m.source,
                     m.outcome]
            self._fh.write(",".join(cells) + "\n")
            self.rows += 1
        self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


class OverlaySink:
    """Draws each frame's state (projected 3D box, the measured angled box, class, uncertainty)
    into an overlay video and/or a window.

    Args:
        camera, classes: to project the objects.
        video: the overlay video path (None: no video).
        fps: its frame rate.
        show: also show a window (``q`` / Esc stops showing).
    """

    stage = "overlay"

    def __init__(
        self,
        camera: Camera,
        classes: Mapping[str, ObjectClass],
        video: str | Path | None = None,
        fps: float = 30.0,
        show: bool = False,
    ) -> None:
        from raptor.pipeline.overlay import OverlayVideoWriter

        self.camera = camera
        self.classes = dict(classes)
        self.writer = (
            OverlayVideoWriter(video, fps, (camera.width, camera.height))
            if video is not None else None
        )
        self.show = show
        self.frames = 0
        self._t_prev: float | None = None

    @property
    def path(self) -> Path | None:
        return None if self.writer is None else Path(self.writer.path)

    def items(self, result: LoopFrameResult) -> list[Any]:
        """The :class:`~raptor.pipeline.overlay.OverlayItem` list of one frame."""
        from raptor.pipeline.overlay import OverlayItem

        by_oid = {m.object_id: m for m in result.measurements}
        out = []
        for e in result.record.estimates:
            obj = self.classes.get(e.class_name)
            m = by_oid.get(e.object_id)
            pred = result.predicted.get(e.object_id)
            lost = e.status == Status.LOST
            cov = None if lost else np.diag(np.asarray(e.position_std, float) ** 2)
            kw: dict[str, Any] = dict(
                p_cam_obj=None if lost else e.position,
                q_cam_obj=None if lost else e.quat_xyzw,
                box=None if m is None else m.box,
                box_source=None if m is None else m.source,
                status=e.status,
                position_cov=cov,
                predicted_box=None if pred is None else pred[0],
                box_cov=None if pred is None else pred[1],
                score=None if m is None else m.score,
            )
            if obj is not None:
                out.append(OverlayItem.for_class(obj, e.object_id, **kw))
            else:
                out.append(OverlayItem(class_name=e.class_name, object_id=e.object_id, **kw))
        return out

    def write(self, frame: Frame, result: LoopFrameResult) -> None:
        from raptor.pipeline.overlay import draw_overlay
        from raptor.pipeline.overlay import show as show_window

        text = f"frame {result.frame}  t {result.timestamp:.2f} s" + (
            "  [detect]" if result.detected else ""
        )
        img = draw_overlay(frame.image, self.camera, self.items(result), text=text)
        if self.writer is not None:
            self.writer.write(img)
        if self.show:
            key = show_window(img)
            if key in (ord("q"), 27):
                self.show = False
        self.frames += 1

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
