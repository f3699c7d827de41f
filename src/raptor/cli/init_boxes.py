"""``--init-box``, ``--select`` and ``--class`` of ``raptor track`` and ``raptor measure``: the
options, their typed form (:class:`InitBoxRequest`) and the window that draws a box on the first
frame (``--select``)."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

from raptor.errors import InputError

if TYPE_CHECKING:
    import numpy as np

    from raptor.io import InitBox
    from raptor.pipeline.frames import Frame, FrameSource, SkippedFrame

INIT_BOX_HELP = (
    "the first box of an object: x0,y0,x1,y1[,CLASS] (inclusive pixel corners of "
    "an axis-aligned box in frame 0; CLASS defaults to --class or the only class of the object "
    "library), cx,cy,w,h,angle[,CLASS] (an angled box, rad; five numbers), or FILE, an "
    "init_box.csv (frame,object_id,class,x0,y0,x1,y1[,angle]: one row per object, in its frame). "
    "Repeat a box for several objects (object ids 0, 1, ...)."
)
TRACK_EFFECT = (" Instead of a detection: the tracker starts on the box, the filter from the "
                "box and the class's size; the detector is not needed")
SELECT_HELP = ("draw the first box on the first frame in a window (cv2.selectROI; needs a "
               "display): drag a rectangle, then Enter or Space; c cancels")
CLASS_HELP = "class of the boxes of --init-box x0,y0,x1,y1 and --select (default: the only class)"


def add_init_box_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup, *,
                           extra_help: str = TRACK_EFFECT) -> None:
    """Add ``--init-box`` (its help ends with ``extra_help``), ``--select`` and ``--class``."""
    parser.add_argument("--init-box", action="append", default=[], metavar="BOX|FILE",
                        help=INIT_BOX_HELP + extra_help)
    parser.add_argument("--select", action="store_true", help=SELECT_HELP)
    parser.add_argument("--class", dest="init_class", default=None, metavar="NAME",
                        help=CLASS_HELP)


@dataclass(frozen=True)
class InitBoxRequest:
    """What the command line asks about first boxes.

    Attributes:
        boxes: the boxes given (class and object_id may still be unset).
        select: draw one on the first frame (``--select``).
        class_name: ``--class``.
        from_file: the boxes come from an init_box.csv.
    """

    boxes: tuple[InitBox, ...] = ()
    select: bool = False
    class_name: str | None = None
    from_file: bool = False

    @property
    def given(self) -> bool:
        """Whether the run starts from init boxes."""
        return bool(self.boxes) or self.select

    def resolve(self, classes: Collection[str], length: int | None = None
                ) -> tuple[InitBox, ...]:
        """The given boxes with classes and object ids set and checked
        (:func:`raptor.io.resolve_init_boxes`); with the input's ``length`` (frames), also that
        each box's frame is in it."""
        from raptor.io import resolve_init_boxes

        boxes = resolve_init_boxes(self.boxes, classes, self.class_name)
        if self.select:  # check the class now, before a window opens
            from raptor.io import InitBox

            resolve_init_boxes((InitBox((1.0, 1.0, 1.0, 1.0, 0.0), option="--select"),),
                               classes, self.class_name)
        for b in boxes:
            if length is not None and b.frame >= length:
                raise b.fail(f"frame {b.frame} is not in the input (frames 0..{length - 1})")
        return boxes


def init_box_request(args: argparse.Namespace) -> InitBoxRequest:
    """The typed :class:`InitBoxRequest` of ``--init-box``, ``--select``, ``--class``.

    Raises:
        InputError: a bad box or file (naming the option, or the file and line), a file given
            with other boxes or with ``--class``, ``--select`` with ``--init-box``, ``--class``
            alone.
    """
    from raptor.io import init_boxes_from_option

    specs: list[str] = list(args.init_box or [])
    boxes: list[InitBox] = []
    files = 0
    for spec in specs:
        got = init_boxes_from_option(spec, "--init-box")
        files += int(got[0].path is not None) if got else 0
        boxes.extend(got)
    if files and len(specs) > 1:
        raise InputError("--init-box FILE gives every object: do not repeat --init-box with it")
    if args.select and specs:
        raise InputError("--select draws the first box: give it or --init-box, not both")
    if args.init_class is not None and files:
        raise InputError("--class does not apply to --init-box FILE (the file has a class "
                         "column)")
    if args.init_class is not None and not (specs or args.select):
        raise InputError("--class names the class of --init-box x0,y0,x1,y1 or --select, and "
                         "neither is given")
    return InitBoxRequest(tuple(boxes), bool(args.select), args.init_class, bool(files))


# ------------------------------------------------------------------------------- --select


def display_problem() -> str | None:
    """Why no window can open here (None: a display seems available). On Linux and other X11 /
    Wayland systems a window needs ``DISPLAY`` or ``WAYLAND_DISPLAY``."""
    if sys.platform.startswith(("win", "darwin")):
        return None
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
    return "no display (neither DISPLAY nor WAYLAND_DISPLAY is set)"


def check_display() -> None:
    """Raises InputError when ``--select`` cannot open a window."""
    why = display_problem()
    if why is not None:
        raise InputError(f"--select draws the box in a window, and there is {why}: give the "
                         "box with --init-box x0,y0,x1,y1 instead")


def select_box(image: np.ndarray, title: str = "raptor: draw the object's box") -> tuple[
        float, float, float, float]:
    """Let the user draw an axis-aligned box on ``image`` (``cv2.selectROI``); its inclusive
    corners ``(x0, y0, x1, y1)``.

    Raises:
        InputError: no window can open, or the selection was cancelled (empty).
    """
    import cv2

    check_display()
    try:
        x, y, w, h = cv2.selectROI(title, image, showCrosshair=True, fromCenter=False)
        cv2.destroyWindow(title)
    except cv2.error as exc:
        raise InputError("--select: OpenCV cannot open a window here (an opencv build without "
                         f"GUI support?): {str(exc).strip().splitlines()[-1]}") from None
    if w <= 0 or h <= 0:
        raise InputError("--select: no box was drawn (the selection was cancelled)")
    return float(x), float(y), float(x + w - 1), float(y + h - 1)


def selected_init_box(frame: Frame, classes: Collection[str], class_name: str | None,
                      selector: Callable[[np.ndarray], tuple[float, float, float, float]]
                      = select_box) -> InitBox:
    """The init box drawn on ``frame`` (in that frame), with its class resolved."""
    from raptor.io import InitBox, box_from_corners, resolve_init_boxes

    corners = selector(frame.image)
    box = InitBox(box_from_corners(*corners), int(frame.index), None, None, option="--select")
    print(f"--select: box {','.join(f'{v:g}' for v in corners)} in frame {frame.index}",
          flush=True)
    return resolve_init_boxes((box,), classes, class_name)[0]


class SelectOnFirstFrame:
    """A frame source that hands its first frame to ``on_first`` before yielding it (so the
    box drawn on it starts the object in that very frame, also for a live camera)."""

    def __init__(self, source: FrameSource, on_first: Callable[[Frame], None]) -> None:
        self.source = source
        self._on_first = on_first

    @property
    def length(self) -> int | None:
        return self.source.length

    @property
    def skipped(self) -> list[SkippedFrame]:
        return list(getattr(self.source, "skipped", ()) or ())

    def __iter__(self) -> Iterator[Frame]:
        first = True
        for frame in self.source:
            if first:
                self._on_first(frame)
                first = False
            yield frame
