"""``raptor simulate --scenario drone|tabletop --seed N --out SEQ [options]``.

Writes a complete box-only sequence (camera.yaml, objects.yaml, frames.csv, gt.csv, init.csv,
boxes.csv, camera_poses.txt) and prints a short summary.

Structure, for extensions (e.g. rendering): :func:`add_sim_arguments` registers the options shared
by every simulation mode, :func:`sim_config_from_args` turns them into a
:class:`~raptor.sim.SimConfig`, :func:`format_summary` prints a :class:`~raptor.sim.SimSummary`.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from raptor.errors import InputError

if TYPE_CHECKING:
    from raptor.sim import SimConfig, SimSummary
    from raptor.sim.render import RenderConfig


def add_sim_arguments(parser: argparse.ArgumentParser) -> None:
    """The options that define what is simulated (scene, camera, noise)."""
    from raptor.sim import SCENARIOS, TABLETOP_CLASSES, BoxNoise

    d = BoxNoise()
    parser.add_argument(
        "--scenario", choices=SCENARIOS, default="drone",
        help="drone: a quadrotor flying 1.5-9 m from a moving camera in a room; "
        "tabletop: static objects on a table, the camera orbiting at 0.4-1.2 m (default drone)",
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--class", dest="class_name", default=None, metavar="NAME",
        help="object class (tabletop default: drawn by the seed from "
        f"{', '.join(TABLETOP_CLASSES)}; drone default: quadrotor)",
    )
    parser.add_argument(
        "--frames", type=int, default=None, metavar="N",
        help="number of frames (default: drone 300, tabletop 200)",
    )
    parser.add_argument("--width", type=int, default=640, metavar="W", help="image width (px)")
    parser.add_argument("--height", type=int, default=480, metavar="H", help="image height (px)")
    parser.add_argument(
        "--fx", type=float, default=None, metavar="PX",
        help="focal length in pixels (default 525 * W / 640)",
    )
    parser.add_argument("--fps", type=float, default=30.0, metavar="F", help="frame rate (Hz)")
    parser.add_argument(
        "--objects", type=int, default=1, metavar="N",
        help="number of objects (tabletop 1-3; drone 1)",
    )
    parser.add_argument(
        "--center-noise", type=float, default=d.center_std_px, metavar="PX",
        help=f"box centre noise std per axis, pixels (default {d.center_std_px})",
    )
    parser.add_argument(
        "--size-noise", type=float, default=d.size_std_px, metavar="PX",
        help=f"box width/height noise std, pixels (default {d.size_std_px})",
    )
    parser.add_argument(
        "--angle-noise", type=float, default=math.degrees(d.angle_std_rad), metavar="DEG",
        help=f"box angle noise std, degrees (default {math.degrees(d.angle_std_rad):g})",
    )
    parser.add_argument(
        "--outlier-rate", type=float, default=d.outlier_rate, metavar="P",
        help=f"share of boxes that are gross errors (default {d.outlier_rate})",
    )
    parser.add_argument(
        "--init-noise", type=float, default=0.02, metavar="M",
        help="uniform per-axis translation noise of init.csv, metres (default 0.02)",
    )
    parser.add_argument(
        "--no-camera-poses", action="store_true",
        help="do not write camera_poses.txt: the camera's poses are unknown to a run "
             "(the usual case of a real camera; `raptor track` then runs without ego poses)",
    )
    parser.add_argument(
        "--no-shuffle", action="store_true",
        help="write every box in canonical form instead of a random equivalent representation",
    )


#: The subcommand: its name, one-line help and description.
NAME = "simulate"
HELP = "write a simulated sequence with exact ground truth"
DESCRIPTION = """\
Simulate a drone or tabletop scene and write a sequence directory: camera.yaml, objects.yaml,
frames.csv, gt.csv, init.csv (ground truth at the first frame in view plus translation noise),
boxes.csv (noisy min-area boxes of the projected object points) and camera_poses.txt (ego
trajectory, TUM; withheld with --no-camera-poses). Deterministic for a seed."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_sim_arguments(parser)
    parser.add_argument(
        "--out", type=Path, required=True, metavar="SEQ", help="output sequence directory"
    )
    add_render_arguments(parser)


def add_render_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of rendered simulation (``--render``; render extra)."""
    g = parser.add_argument_group("rendering (needs the render extra: pyrender, trimesh)")
    g.add_argument("--render", action="store_true",
                   help="render images (images/, gt_boxes.csv) with pyrender, headless")
    g.add_argument("--dataset", choices=("yolo",), default=None,
                   help="with --render: write a YOLO detector dataset of random scenes instead")
    g.add_argument("--count", type=int, default=1000, metavar="N",
                   help="--dataset: number of images (default 1000)")
    g.add_argument("--boxes", action="store_true",
                   help="with --render: also write boxes.csv (ground truth plus the box noise)")
    g.add_argument("--motion-blur", type=int, default=None, metavar="N",
                   help="average N sub-frames per image (default 0: off; --realistic 3)")
    g.add_argument("--sensor-noise", type=float, default=None, metavar="DN",
                   help="Gaussian sensor noise std in 8-bit levels, plus shot noise "
                        "(default 0; --realistic 3)")
    g.add_argument("--masks", action="store_true",
                   help="with --render: write masks/<frame>_<object_id>.png")
    g.add_argument("--image-format", choices=("png", "jpg"), default=None,
                   help="with --render: image files, lossless png (default) or faster jpg "
                        "(--realistic: jpg)")
    g.add_argument("--jpeg-quality", type=int, default=None, metavar="Q",
                   help="JPEG quality 1-100 (implies --image-format jpg; default 95, "
                        "--realistic 80)")
    add_realism_arguments(g)


def add_realism_arguments(g: argparse._ArgumentGroup) -> None:
    """``--realistic`` and the appearance options it turns on (docs/SIMULATION.md)."""
    g.add_argument("--realistic", action="store_true",
                   help="photographic backgrounds (scikit-image's photos) and 8 distractors, "
                        "motion blur 3, lens blur 0.6 px, sensor noise 3 DN, lighting changes "
                        "0.3, JPEG quality 80; each option given explicitly overrides it")
    g.add_argument("--backgrounds", default=None, metavar="DIR",
                   help="photos on the walls, floor and clutter: 'skimage' (the photos "
                        "scikit-image ships) or a folder of your images (.png, .jpg, ...)")
    g.add_argument("--distractors", type=int, default=None, metavar="N",
                   help="N photo-textured panels, crates, boxes and sheets near and behind "
                        "the target (default 0; --realistic 8)")
    g.add_argument("--lighting-change", type=float, default=None, metavar="S",
                   help="lighting changes of strength S in [0, 1]: brightness drift of "
                        "+-S, exposure jumps, a moving light gradient (default: a +-0.2 drift "
                        "only; --realistic 0.3)")
    g.add_argument("--lens-blur", type=float, default=None, metavar="PX",
                   help="Gaussian lens blur sigma in pixels (default 0; --realistic 0.6)")


def render_config_from_args(args: argparse.Namespace) -> RenderConfig:
    """The :class:`~raptor.sim.render.RenderConfig` of the rendering options (``--realistic``
    first, then every option given explicitly)."""
    from raptor.sim.photos import SKIMAGE, load_photos
    from raptor.sim.render import RenderConfig
    from raptor.sim.scene import SceneConfig

    changes: dict[str, object] = {"masks": args.masks}
    for name in ("motion_blur", "sensor_noise", "image_format", "jpeg_quality", "lens_blur",
                 "lighting_change", "distractors"):
        if getattr(args, name) is not None:
            changes[name] = getattr(args, name)
    if args.backgrounds is not None:
        changes["photos"] = args.backgrounds
    if args.jpeg_quality is not None:
        if args.image_format == "png":
            raise InputError("--jpeg-quality needs --image-format jpg (or no --image-format)")
        changes["image_format"] = "jpg"
    try:
        if args.realistic:
            config = RenderConfig.realistic(**changes)
        else:
            scene = {k: changes.pop(k) for k in ("photos", "distractors") if k in changes}
            config = RenderConfig(scene=SceneConfig(**scene), **changes)  # type: ignore[arg-type]
    except ValueError as exc:  # name the option, not the config field
        msg = str(exc)
        for name in ("motion_blur", "sensor_noise", "jpeg_quality", "lens_blur",
                     "lighting_change", "distractors"):
            msg = msg.replace(name, "--" + name.replace("_", "-"))
        raise InputError(msg) from exc
    if config.scene.photos is not None or config.scene.distractors > 0:
        # fail before anything is written: a bad folder, no scikit-image
        load_photos(config.scene.photos or SKIMAGE)
    return config


def run_render(args: argparse.Namespace) -> int:
    """``--render``: a rendered sequence, or with ``--dataset yolo`` a detector dataset."""
    from raptor.cli._common import progress, quiet

    shown = not quiet(args)
    config = render_config_from_args(args)

    if args.dataset == "yolo":
        from raptor.sim.dataset import DatasetConfig, write_yolo_dataset

        dcfg = DatasetConfig()
        dcfg = replace(dcfg, scene=replace(dcfg.scene, photos=config.scene.photos,
                                           distractors=config.scene.distractors))
        ds = write_yolo_dataset(
            args.out, args.count, seed=args.seed, width=args.width, height=args.height,
            config=dcfg,
            progress=lambda items, n: progress(items, n, "rendering", min_total=20,
                                               enabled=shown, unit="image"),
        )
        print(f"YOLO dataset: {ds.train_images} train / {ds.val_images} val images; labels: "
              + ", ".join(f"{k} {v}" for k, v in ds.labels.items()))
        print(f"wrote {ds.data_yaml}")
        return 0
    from raptor.sim.render import write_rendered_sequence

    summary = write_rendered_sequence(
        sim_config_from_args(args), args.out, config, boxes=args.boxes,
        progress=lambda items, n: progress(items, n, "rendering", min_total=20, enabled=shown),
    )
    occ = sum(summary.occluded_frames.values())
    print(f"rendered {summary.frames} frames, {summary.gt_rows} ground-truth boxes, "
          f"{occ} partly occluded object-frames\nwrote {args.out}")
    return 0


def sim_config_from_args(args: argparse.Namespace) -> SimConfig:
    """Build the :class:`~raptor.sim.SimConfig` from the options of :func:`add_sim_arguments`."""
    from raptor.sim import BoxNoise, SimConfig

    if not math.isfinite(args.angle_noise):
        raise InputError(f"--angle-noise must be a finite number, got {args.angle_noise}")
    noise = BoxNoise(
        center_std_px=args.center_noise,
        size_std_px=args.size_noise,
        angle_std_rad=math.radians(args.angle_noise),
        outlier_rate=args.outlier_rate,
        shuffle=not args.no_shuffle,
    )
    return SimConfig(
        scenario=args.scenario,
        seed=args.seed,
        frames=args.frames,
        fps=args.fps,
        width=args.width,
        height=args.height,
        fx=args.fx,
        class_name=args.class_name,
        n_objects=args.objects,
        noise=noise,
        init_noise_m=args.init_noise,
        camera_poses=not args.no_camera_poses,
    )


def format_summary(summary: SimSummary) -> str:
    """A few lines describing what was written."""
    return (
        f"{summary.scenario} (seed {summary.seed}): {summary.frames} frames, "
        f"{summary.duration_s:.2f} s, objects: {', '.join(summary.class_names)}\n"
        f"boxes: {summary.box_rows} ({100.0 * summary.box_share:.1f} % of object-frames), "
        f"{summary.outliers} outliers\n"
        f"range: {summary.range_min_m:.2f} to {summary.range_max_m:.2f} m\n"
        f"wrote {summary.path}"
    )


def run(args: argparse.Namespace) -> int:
    from raptor.sim import write_simulated_sequence

    if getattr(args, "render", False):
        return run_render(args)
    if getattr(args, "dataset", None) is not None:
        raise InputError("--dataset needs --render")

    config = sim_config_from_args(args)
    summary = write_simulated_sequence(config, args.out)
    print(format_summary(summary))
    return 0
