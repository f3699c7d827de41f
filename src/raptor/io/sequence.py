"""A sequence directory as a whole: :func:`load_sequence` (every file, validated, and the
references between them) and :func:`write_sequence`."""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np

from raptor.camera import Camera, load_camera, save_camera
from raptor.errors import InputError
from raptor.io.columns import PathLike
from raptor.io.readers import (
    read_boxes,
    read_frames_with_lines,
    read_gt_boxes,
    read_poses,
    read_poses_with_lines,
)
from raptor.io.tables import BoxTable, FrameTable, GtBoxTable, PoseTable
from raptor.io.writers import write_boxes, write_frames, write_gt_boxes, write_poses
from raptor.objects import ObjectClass, load_objects, save_objects

_R = TypeVar("_R")
#: Image extensions of a sequence's images/ (frame f is images/{f:06d}.png or .jpg).
IMAGE_EXTENSIONS: tuple[str, ...] = (".png", ".jpg")


@dataclass(frozen=True, eq=False)
class Sequence:
    """A loaded, validated sequence directory.

    ``image_paths[frame]`` is the image of each frame when the sequence has ``images/``, else None.
    """

    root: Path
    camera: Camera
    classes: dict[str, ObjectClass]
    frames: FrameTable
    boxes: BoxTable | None
    init: PoseTable | None
    gt: PoseTable | None
    image_paths: list[Path] | None
    gt_boxes: GtBoxTable | None = None

    @property
    def n_frames(self) -> int:
        return len(self.frames)


def write_sequence(
    root: PathLike,
    camera: Camera,
    classes: Mapping[str, ObjectClass],
    frames: FrameTable,
    *,
    boxes: BoxTable | None = None,
    init: PoseTable | None = None,
    gt: PoseTable | None = None,
    gt_boxes: GtBoxTable | None = None,
) -> Path:
    """Write a sequence directory (camera.yaml, objects.yaml, frames.csv and the optional
    tables given). Files of tables not given are left untouched. Returns the root path."""
    r = Path(root)
    r.mkdir(parents=True, exist_ok=True)
    save_camera(camera, r / "camera.yaml")
    save_objects(dict(classes), r / "objects.yaml")
    write_frames(r / "frames.csv", frames)
    if boxes is not None:
        write_boxes(r / "boxes.csv", boxes)
    if init is not None:
        write_poses(r / "init.csv", init, kind="init")
    if gt is not None:
        write_poses(r / "gt.csv", gt, kind="gt")
    if gt_boxes is not None:
        write_gt_boxes(r / "gt_boxes.csv", gt_boxes)
    return r


def _load_yaml_file(loader: Callable[[Path], _R], path: Path, what: str) -> _R:
    if not path.is_file():
        raise InputError(f"required file {path.name} ({what}) is missing", path)
    try:
        return loader(path)
    except InputError:
        raise
    except Exception as exc:  # the loaders should raise InputError; never show a traceback
        raise InputError(f"cannot read {what}: {type(exc).__name__}: {exc}", path) from exc


def _image_paths(
    root: Path, frames: FrameTable, frames_path: Path, frame_lines: np.ndarray
) -> list[Path]:
    img_dir = root / "images"
    try:
        names = {e.name for e in os.scandir(img_dir) if e.is_file()}
    except OSError as exc:
        raise InputError(f"cannot list images: {exc.strerror or exc}", img_dir) from exc
    paths: list[Path] = []
    for f in frames.frame.tolist():
        stem = f"{f:06d}"
        for ext in IMAGE_EXTENSIONS:
            if stem + ext in names:
                paths.append(img_dir / (stem + ext))
                break
        else:
            raise InputError(
                f"frame {f} has no image: expected images/{stem}.png or images/{stem}.jpg",
                frames_path,
                int(frame_lines[f]),
            )
    m = len(frames)
    extra = sorted(
        n for n in names
        if len(n) == 10 and n[:6].isdigit() and n[6:] in IMAGE_EXTENSIONS and int(n[:6]) >= m
    )
    if extra:
        warnings.warn(
            f"{img_dir}: {len(extra)} image(s) have no frame in frames.csv "
            f"(frames 0..{m - 1}), e.g. {extra[0]}",
            stacklevel=3,
        )
    return paths


def _check_init_matches_gt(
    init: PoseTable, gt: PoseTable, init_path: Path, init_lines: np.ndarray
) -> None:
    gt_class = dict(zip(gt.object_id.tolist(), gt.class_name.tolist(), strict=True))
    for i, (oid, cname) in enumerate(zip(init.object_id.tolist(), init.class_name.tolist(),
                                         strict=True)):
        if oid in gt_class and gt_class[oid] != cname:
            raise InputError(
                f"object_id {oid} has class '{cname}' but '{gt_class[oid]}' in gt.csv",
                init_path,
                int(init_lines[i]),
            )


def load_sequence(root: PathLike, *, require_images: bool = False) -> Sequence:
    """Load and validate a sequence directory.

    Reads camera.yaml, objects.yaml and frames.csv (required), and boxes.csv, init.csv, gt.csv,
    gt_boxes.csv and images/ when present, checking each file and the references between them
    (frames, classes, timestamps). With ``require_images`` a missing images/ is an error. An
    image in images/ whose frame is not in frames.csv gives a warning.

    Raises:
        InputError: naming the file, the line (1-based, header = 1) and the problem.
    """
    r = Path(root)
    if not r.is_dir():
        raise InputError(
            "sequence directory not found" if not r.exists() else "not a directory", r
        )
    camera = _load_yaml_file(load_camera, r / "camera.yaml", "camera intrinsics")
    classes = _load_yaml_file(load_objects, r / "objects.yaml", "object classes")
    frames_path = r / "frames.csv"
    if not frames_path.is_file():
        raise InputError("required file frames.csv (frame timestamps) is missing", frames_path)
    frames, frame_lines = read_frames_with_lines(frames_path)
    names = list(classes)

    def opt(name: str) -> Path | None:
        p = r / name
        return p if p.exists() else None

    p = opt("boxes.csv")
    boxes = read_boxes(p, frames=frames, classes=names) if p else None
    p = opt("gt.csv")
    gt = read_poses(p, kind="gt", frames=frames, classes=names) if p else None
    p = opt("init.csv")
    init: PoseTable | None = None
    if p is not None:
        init, init_lines = read_poses_with_lines(p, "init", frames, names)
        if gt is not None:
            _check_init_matches_gt(init, gt, p, init_lines)
    p = opt("gt_boxes.csv")
    gt_boxes = read_gt_boxes(p, frames=frames, classes=names) if p else None
    images: list[Path] | None = None
    if (r / "images").is_dir():
        images = _image_paths(r, frames, frames_path, frame_lines)
    elif require_images:
        raise InputError("images/ directory is missing (images are required)", r / "images")
    return Sequence(r, camera, dict(classes), frames, boxes, init, gt, images, gt_boxes)
