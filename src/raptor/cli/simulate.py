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
from pathlib import Path
from typing import TYPE_CHECKING

from raptor.errors import InputError

if TYPE_CHECKING:
    from raptor.sim import SimConfig, SimSummary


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
    g.add_argument("--motion-blur", type=int, default=0, metavar="N",
                   help="average N sub-frames per image (default 0: off)")
    g.add_argument("--sensor-noise", type=float, default=0.0, metavar="DN",
                   help="Gaussian sensor noise std in 8-bit levels, plus shot noise (default 0)")
    g.add_argument("--masks", action="store_true",
                   help="with --render: write masks/<frame>_<object_id>.png")
    g.add_argument("--image-format", choices=("png", "jpg"), default="png",
                   help="with --render: image files, lossless png (default) or faster jpg")


def run_render(args: argparse.Namespace) -> int:
    """``--render``: a rendered sequence, or with ``--dataset yolo`` a detector dataset."""
    from raptor.cli._common import progress, quiet
    from raptor.sim.render import RenderConfig

    shown = not quiet(args)

    if args.dataset == "yolo":
        from raptor.sim.dataset import write_yolo_dataset

        ds = write_yolo_dataset(
            args.out, args.count, seed=args.seed, width=args.width, height=args.height,
            progress=lambda items, n: progress(items, n, "rendering", min_total=20,
                                               enabled=shown, unit="image"),
        )
        print(f"YOLO dataset: {ds.train_images} train / {ds.val_images} val images; labels: "
              + ", ".join(f"{k} {v}" for k, v in ds.labels.items()))
        print(f"wrote {ds.data_yaml}")
        return 0
    from raptor.sim.render import write_rendered_sequence

    try:
        config = RenderConfig(motion_blur=args.motion_blur, sensor_noise=args.sensor_noise,
                              masks=args.masks, image_format=args.image_format)
    except ValueError as exc:
        raise InputError(str(exc)) from exc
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
