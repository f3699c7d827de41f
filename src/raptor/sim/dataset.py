"""Detector training data: many short randomised rendered scenes as a YOLO-format dataset.

Layout written by :func:`write_yolo_dataset`::

    DIR/
      data.yaml                  path, train, val, nc, names (index -> class name)
      images/train/000000.png    images/val/...
      labels/train/000000.txt    one line per object: class_index cx cy w h (normalised to [0, 1])

Each scene is a fresh random scenario (drone or tabletop, random seed, focal length, lighting,
textures, clutter, sensor noise); a few frames of each are rendered. Labels are the axis-aligned
boxes of the visible silhouettes (pixel squares, so ``w = (x1 - x0 + 1) / W``); objects whose
visible share is below ``min_visible`` are left out of the labels. Whole scenes go to either split
(no near-duplicate frames across train and val). Deterministic for a seed.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from raptor.errors import InputError
from raptor.sim.meshes import PROCEDURAL_CLASSES, ColoredMesh, class_mesh
from raptor.sim.render import _pose_matrix, silhouette_boxes
from raptor.sim.renderer import FrameRenderer, RenderedFrame
from raptor.sim.scene import SceneConfig, StaticScene, build_scene

#: Class names of the dataset, in class-index order.
YOLO_CLASSES: tuple[str, ...] = PROCEDURAL_CLASSES


@dataclass(frozen=True)
class DatasetConfig:
    """Options of :func:`write_yolo_dataset`.

    Attributes:
        val_fraction: share of scenes that go to the validation split.
        frames_per_scene: images rendered per random scene.
        min_visible: objects less visible than this are not labelled.
        drone_share: share of drone scenes (the rest are tabletop scenes).
        max_sensor_noise: sensor read noise is drawn uniformly in [0, this] (8-bit DN).
        scene: static scene options (texture size, clutter, ...).
    """

    val_fraction: float = 0.2
    frames_per_scene: int = 4
    min_visible: float = 0.3
    drone_share: float = 0.35
    max_sensor_noise: float = 4.0
    scene: SceneConfig = field(default_factory=lambda: SceneConfig(texture_size=128))

    def __post_init__(self) -> None:
        if not 0.0 <= self.val_fraction < 1.0:
            raise InputError(f"val fraction must be in [0, 1), got {self.val_fraction}")
        if self.frames_per_scene < 1:
            raise InputError(f"frames per scene must be >= 1, got {self.frames_per_scene}")


@dataclass(frozen=True)
class DatasetSummary:
    """What was written: image counts per split, labels per class name, the data.yaml path."""

    train_images: int
    val_images: int
    labels: dict[str, int]
    data_yaml: Path


def write_yolo_dataset(
    out: str | Path,
    count: int,
    seed: int = 0,
    width: int = 640,
    height: int = 480,
    config: DatasetConfig = DatasetConfig(),
    progress: Callable[[Iterable[int], int], Iterable[int]] | None = None,
) -> DatasetSummary:
    """Render ``count`` images of random scenes into a YOLO dataset at ``out``.

    Args:
        out: dataset directory (created; existing images/ and labels/ are replaced).
        count: total number of images (train + val).
        seed: random seed (the same arguments give the same files).
        width, height: image size in pixels.
        config: dataset options.
        progress: optional wrapper that shows progress over the image indices.
    """
    from raptor.sim import fully_in_view

    if count < 1:
        raise InputError(f"count must be >= 1, got {count}")
    out = Path(out)
    _empty_split_dirs(out)
    index = {name: i for i, name in enumerate(YOLO_CLASSES)}
    labels = dict.fromkeys(YOLO_CLASSES, 0)
    n_split = {"train": 0, "val": 0}
    done = 0
    scene_no = 0
    indices: Iterable[int] = range(count)
    it = iter(progress(indices, count) if progress is not None else indices)
    master = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
    while done < count:
        rng = np.random.default_rng(int(master.integers(0, 2**62)))
        scene = _random_scene(rng, config, width, height)
        scenario = scene.scenario
        T_wc = _pose_matrix(scenario.p_world_cam, scenario.q_world_cam)
        T_wo = np.stack([_pose_matrix(o.p_world_obj, o.q_world_obj) for o in scenario.objects], 1)
        take = min(config.frames_per_scene, count - done)
        # prefer frames where some object is entirely in view
        in_view = np.any([fully_in_view(scenario, i) for i in range(scene.n_objects)], axis=0)
        pool = (np.flatnonzero(in_view) if np.count_nonzero(in_view) >= take
                else np.arange(scene.n_frames))
        frames = np.sort(rng.choice(pool, size=take, replace=False))
        noise = float(rng.uniform(0.0, config.max_sensor_noise))
        noise_rng = np.random.default_rng([seed, scene_no, 77])
        with FrameRenderer(scenario.camera, scene.meshes, scene.static) as renderer:
            for f in frames:
                fr = renderer.render(T_wc[f], T_wo[f], gain=scene.static.gains[f],
                                     noise_std=noise, rng=noise_rng)
                lines = _label_lines(fr, scenario, index, config.min_visible, width, height,
                                     labels)
                name = f"{done:06d}"
                cv2.imwrite(str(out / "images" / scene.split / f"{name}.png"),
                            fr.image[..., ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 1])
                (out / "labels" / scene.split / f"{name}.txt").write_text(
                    "".join(line + "\n" for line in lines)
                )
                n_split[scene.split] += 1
                done += 1
                next(it, None)
        scene_no += 1
    for _ in it:  # let a progress wrapper finish its line
        pass
    data = {
        "path": str(out.resolve()),
        "train": "images/train",
        "val": "images/val",
        "nc": len(YOLO_CLASSES),
        "names": dict(enumerate(YOLO_CLASSES)),
    }
    data_yaml = out / "data.yaml"
    data_yaml.write_text(yaml.safe_dump(data, sort_keys=False))
    return DatasetSummary(n_split["train"], n_split["val"], labels, data_yaml)


def _empty_split_dirs(out: Path) -> None:
    """Create ``out/{images,labels}/{train,val}``, emptied of earlier files."""
    for sub in ("images", "labels"):
        for split in ("train", "val"):
            d = out / sub / split
            if d.exists():
                for f in d.iterdir():
                    f.unlink()
            d.mkdir(parents=True, exist_ok=True)


@dataclass(frozen=True)
class _Scene:
    """A random scene of the dataset: the scenario (``n_objects`` objects asked for,
    ``n_frames`` frames), its split, static scene and target meshes."""

    scenario: Any
    n_objects: int
    n_frames: int
    split: str
    static: StaticScene
    meshes: list[ColoredMesh]


def _random_scene(rng: np.random.Generator, config: DatasetConfig, width: int, height: int
                  ) -> _Scene:
    """Draw a scene from ``rng``: kind, seed, objects, focal length, split and clutter."""
    from raptor.sim import SimConfig, make_scenario

    kind = "drone" if rng.random() < config.drone_share else "tabletop"
    scene_seed = int(rng.integers(0, 2**31 - 1))
    n_obj = 1 if kind == "drone" else int(rng.integers(1, 4))
    fx = float(rng.uniform(0.75, 1.3) * 525.0 * width / 640.0)
    n_frames = 90 if kind == "tabletop" else 300
    first = None if kind == "drone" else str(rng.choice(np.asarray(YOLO_CLASSES[1:])))
    scenario = make_scenario(SimConfig(
        scenario=kind, seed=scene_seed, frames=n_frames, width=width, height=height, fx=fx,
        n_objects=n_obj, class_name=first,
    ))
    split = "val" if rng.random() < config.val_fraction else "train"
    scene_cfg = SceneConfig(
        clutter=int(rng.integers(2, config.scene.clutter + 3)),
        occluders=config.scene.occluders,
        texture_size=config.scene.texture_size,
        light_variation=config.scene.light_variation,
        subdivisions=config.scene.subdivisions,
        photos=config.scene.photos,
        distractors=config.scene.distractors,
    )
    static = build_scene(scenario, scene_cfg, seed=scene_seed)
    meshes = [class_mesh(scenario.classes[o.class_name], seed=scene_seed + o.object_id)
              for o in scenario.objects]
    return _Scene(scenario, n_obj, n_frames, split, static, meshes)


def _label_lines(
    fr: RenderedFrame, scenario: Any, index: dict[str, int], min_visible: float, width: int,
    height: int, labels: dict[str, int],
) -> list[str]:
    """YOLO label lines of a rendered frame (counted into ``labels``): one per object of a
    dataset class at least ``min_visible`` visible."""
    lines = []
    for i, o in enumerate(scenario.objects):
        if fr.visible[i] < min_visible or o.class_name not in index:
            continue
        sb = silhouette_boxes(fr.masks[i])
        if sb is None:
            continue
        x0, y0, x1, y1 = (float(v) for v in sb.aabb)
        cx = (x0 + x1 + 1.0) / 2.0 / width
        cy = (y0 + y1 + 1.0) / 2.0 / height
        w = (x1 - x0 + 1.0) / width
        h = (y1 - y0 + 1.0) / height
        lines.append(f"{index[o.class_name]} {cx:.6f} {cy:.6f} {w:.6f} {h:.6f}")
        labels[o.class_name] += 1
    return lines
