"""First boxes of objects (``--init-box`` and init_box.csv): the typed :class:`InitBox`, the
command-line text form and the CSV file.

An init box says "object ``object_id`` of class ``class_name`` is inside this box in frame
``frame``": the image loop starts its visual tracker on the box in that frame and its filter from
the box and the class's size (the single-box initialisation, Sec. 3.1), without a detector.

Forms (docs/FORMAT.md, "init_box.csv"):

* text ``x0,y0,x1,y1[,class]``: an axis-aligned box, inclusive pixel corners (as gt_boxes.csv and
  the detectors), in frame 0: ``cx = (x0 + x1) / 2``, ``w = x1 - x0 + 1`` (the same for y),
  angle 0;
* text ``cx,cy,w,h,angle[,class]``: an angled box (px, px, px, px, rad), in frame 0; a fifth
  field that is a number makes the box angled, anything else there is the class;
* init_box.csv: ``frame,object_id,class,x0,y0,x1,y1[,angle]``, one row per object; ``angle``
  (radians, optional) turns the box about its centre: the angled box
  ``[(x0 + x1) / 2, (y0 + y1) / 2, x1 - x0 + 1, y1 - y0 + 1, angle]``.

:func:`resolve_init_boxes` gives boxes without a class the only class of the object library (or
a named one) and boxes without an object_id the smallest free ids, and checks the classes.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from raptor.errors import InputError, num
from raptor.io._checks import check_classes, check_nonneg_frame, check_unique, first_true
from raptor.io._csv import read_csv
from raptor.io.columns import PathLike

__all__ = [
    "INIT_BOX_COLUMNS",
    "InitBox",
    "box_from_corners",
    "init_boxes_from_option",
    "parse_init_box",
    "read_init_boxes",
    "resolve_init_boxes",
]

#: Required columns of init_box.csv (``angle`` may follow).
INIT_BOX_COLUMNS: tuple[str, ...] = ("frame", "object_id", "class", "x0", "y0", "x1", "y1")

#: How the command-line text forms are named in messages.
TEXT_FORMS = "x0,y0,x1,y1[,class] (corners) or cx,cy,w,h,angle[,class] (angled box)"


@dataclass(frozen=True)
class InitBox:
    """The first box of one object.

    Attributes:
        box: the angled box ``(cx, cy, w, h, angle)`` (px, px, px, px, rad; w, h > 0).
        frame: the frame it is in (0: the first frame of a video or camera).
        object_id: the object's id, or None to be given one (:func:`resolve_init_boxes`).
        class_name: its class, or None for the only class of the object library.
        path, line: where it was given (a file and its 1-based line), for messages; both None
            for a box given on the command line (``option`` then names it).
        option: the command-line option that gave it (for messages).
    """

    box: tuple[float, float, float, float, float]
    frame: int = 0
    object_id: int | None = None
    class_name: str | None = None
    path: Path | None = None
    line: int | None = None
    option: str = "--init-box"

    def __post_init__(self) -> None:
        b = tuple(float(v) for v in self.box)
        if len(b) != 5:
            raise self.fail(f"a box has 5 values cx,cy,w,h,angle, got {len(b)}")
        if not all(math.isfinite(v) for v in b):
            raise self.fail(f"box values must be finite, got {', '.join(num(v) for v in b)}")
        if not (b[2] > 0 and b[3] > 0):
            raise self.fail(f"box width and height must be > 0, got w={num(b[2])}, "
                            f"h={num(b[3])}")
        if self.frame < 0:
            raise self.fail(f"frame must be >= 0, got {self.frame}")
        object.__setattr__(self, "box", b)

    @property
    def angled(self) -> np.ndarray:
        """The box as a ``(5,)`` float array."""
        return np.array(self.box, dtype=np.float64)

    @property
    def where(self) -> str:
        """Where the box was given: ``"init_box.csv, line 3"`` or ``"--init-box"``."""
        if self.path is None:
            return self.option
        return str(self.path) + (f", line {self.line}" if self.line is not None else "")

    def fail(self, problem: str) -> InputError:
        """An :class:`InputError` about this box, naming its file and line, or its option."""
        if self.path is not None:
            return InputError(problem, self.path, self.line)
        return InputError(f"{self.option}: {problem}")


def box_from_corners(x0: float, y0: float, x1: float, y1: float,
                     angle: float = 0.0) -> tuple[float, float, float, float, float]:
    """The angled box ``(cx, cy, w, h, angle)`` of inclusive pixel corners: ``cx = (x0 + x1) / 2``,
    ``w = x1 - x0 + 1`` (a one-pixel box has ``x0 == x1`` and ``w == 1``), turned by ``angle``
    (rad) about its centre.

    Raises:
        InputError: ``x0 > x1`` or ``y0 > y1``.
    """
    if not (x0 <= x1 and y0 <= y1):
        raise InputError(f"corners need x0 <= x1 and y0 <= y1, got {num(x0)},{num(y0)},"
                         f"{num(x1)},{num(y1)}")
    return (0.5 * (x0 + x1), 0.5 * (y0 + y1), x1 - x0 + 1.0, y1 - y0 + 1.0, float(angle))


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def parse_init_box(text: str, option: str = "--init-box") -> InitBox:
    """An init box in frame 0 from its command-line text: ``x0,y0,x1,y1[,class]`` (corners) or
    ``cx,cy,w,h,angle[,class]`` (angled box). Four numbers are corners, five an angled box; a
    fifth field that is not a number is the class.

    Raises:
        InputError: naming ``option``, for any other text.
    """
    fields = [f.strip() for f in text.split(",")]
    head = fields
    class_name: str | None = None
    if fields and _number(fields[-1]) is None and len(fields) in (5, 6):
        head, class_name = fields[:-1], fields[-1]
    values = [_number(f) for f in head]
    if len(head) not in (4, 5) or any(v is None for v in values) or not all(fields):
        raise InputError(f"{option} expects {TEXT_FORMS}, got {text!r}")
    v = [float(x) for x in values if x is not None]
    if not all(math.isfinite(x) for x in v):
        raise InputError(f"{option}: box values must be finite, got {text!r}")
    try:
        box = box_from_corners(*v) if len(v) == 4 else (v[0], v[1], v[2], v[3], v[4])
    except InputError as exc:
        raise InputError(f"{option}: {exc.problem}") from None
    return InitBox(box, 0, None, class_name, option=option)


def init_boxes_from_option(spec: str, option: str = "--init-box",
                           classes: Collection[str] | None = None) -> tuple[InitBox, ...]:
    """The init boxes an option value gives: a box in text form (:func:`parse_init_box`: it
    starts with a number and has commas) or an init_box.csv file (:func:`read_init_boxes`).

    Raises:
        InputError: naming ``option`` for a value that is neither, else the file's problems.
    """
    s = spec.strip()
    p = Path(s)
    if "," in s and _number(s.split(",")[0]) is not None and not p.is_file():
        return (parse_init_box(s, option),)
    if not p.exists():
        raise InputError(f"{option} expects {TEXT_FORMS} or an init_box.csv file, and "
                         f"{spec!r} is neither (no such file)")
    return read_init_boxes(p, classes=classes)


def read_init_boxes(path: PathLike, *, classes: Collection[str] | None = None
                    ) -> tuple[InitBox, ...]:
    """Read init_box.csv (``frame,object_id,class,x0,y0,x1,y1[,angle]``), in file order.

    Checks: integers for frame (>= 0) and object_id, finite numbers, ``x0 <= x1`` and
    ``y0 <= y1``, one row per object_id, and (with ``classes``) known class names; every
    problem is reported at the file and line.
    """
    c = read_csv(path, INIT_BOX_COLUMNS, Path(path).name)
    if c.n == 0:
        raise InputError("no boxes (the file has only a header)", c.path, c.header_line)
    frame = c.ints("frame")
    object_id = c.ints("object_id")
    class_name = c.text("class")
    corners = c.float_block(("x0", "y0", "x1", "y1"))
    angle = c.floats("angle") if c.has("angle") else np.zeros(c.n)
    check_nonneg_frame(c, frame)
    i = first_true((corners[:, 2] < corners[:, 0]) | (corners[:, 3] < corners[:, 1]))
    if i is not None:
        raise c.fail("the box needs x0 <= x1 and y0 <= y1, got "
                     f"{','.join(num(v) for v in corners[i])}", i)
    check_unique(c, (object_id,), "object_id")
    check_classes(c, class_name, classes)
    return tuple(
        InitBox(box_from_corners(float(corners[k, 0]), float(corners[k, 1]),
                                 float(corners[k, 2]), float(corners[k, 3]), float(angle[k])),
                int(frame[k]),
                int(object_id[k]), str(class_name[k]), c.path, int(c.lines[k]))
        for k in range(c.n)
    )


def resolve_init_boxes(boxes: Iterable[InitBox], classes: Collection[str],
                       class_name: str | None = None) -> tuple[InitBox, ...]:
    """``boxes`` with every class and object_id set and checked.

    A box without a class takes ``class_name`` (``--class``) or, without it, the only class of
    ``classes``; a box without an object_id the smallest id no other box uses. ``class_name``
    must not contradict a box's own class.

    Raises:
        InputError: an unknown class (naming the box's file and line, or its option), a box
            without a class when ``classes`` has several and no ``class_name`` is given, two boxes
            for one object_id.
    """
    known = sorted(classes)
    if class_name is not None and class_name not in known:
        raise InputError(f"--class: unknown class {class_name!r} (objects.yaml defines: "
                         f"{', '.join(known) or 'none'})")
    out: list[InitBox] = []
    for b in boxes:
        name = b.class_name
        if name is None:
            if class_name is None and len(known) != 1:
                raise b.fail("give the box's class (x0,y0,x1,y1,CLASS or --class NAME): the "
                             f"object library has {len(known)} classes ({', '.join(known)})")
            name = class_name if class_name is not None else known[0]
        elif class_name is not None and name != class_name:
            raise b.fail(f"the box's class {name!r} contradicts --class {class_name}")
        if name not in known:
            raise b.fail(f"unknown class {name!r} (objects.yaml defines: "
                         f"{', '.join(known) or 'none'})")
        out.append(replace(b, class_name=name))
    used: dict[int, InitBox] = {}
    for b in out:
        if b.object_id is not None:
            if b.object_id in used:
                raise b.fail(f"object_id {b.object_id} has two init boxes (also "
                             f"{used[b.object_id].where})")
            used[b.object_id] = b
    free = (k for k in range(len(out) + len(used) + 1) if k not in used)
    return tuple(b if b.object_id is not None else replace(b, object_id=next(free))
                 for b in out)
