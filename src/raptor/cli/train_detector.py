"""``raptor train-detector DATA --out model.onnx [--epochs E --imgsz S --batch B ...]``.

Trains raptor's compact detector on a YOLO-format dataset (needs the ``train`` extra: torch),
printing the losses and the validation mAP@0.5 per epoch, and exports the best epoch to ONNX.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from raptor.cli._common import isatty, quiet

#: The subcommand: its name, one-line help and description.
NAME = "train-detector"
HELP = "train the built-in 2D detector on a YOLO dataset (train extra)"
DESCRIPTION = """\
Train raptor's anchor-free detector on DATA (a folder with data.yaml, images/{train,val},
labels/{train,val}) with torch on the CPU and export it to ONNX (YOLOv8 output layout, class
names in the metadata)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("data", type=Path, metavar="DATA", help="dataset folder or data.yaml")
    parser.add_argument("--out", type=Path, required=True, metavar="model.onnx")
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--imgsz", type=int, default=320, help="square input side (px)")
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--lr", type=float, default=3e-3, help="peak learning rate")
    parser.add_argument("--width", type=int, default=16, help="network channel base")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=None, help="torch threads")
    parser.add_argument("--max-images", type=int, default=None,
                        help="use at most this many training images")
    parser.add_argument("--no-augment", action="store_true", help="disable augmentation")
    parser.add_argument("--no-fine-level", action="store_true",
                        help="no stride-4 output level (strides 8, 16, 32 only)")
    parser.add_argument("--small-weight", type=float, default=3.0, metavar="W",
                        help="draw images with a small box (< --small-px at the input) W times "
                             "as often (1 = uniform epochs; default 3)")
    parser.add_argument("--small-px", type=float, default=24.0, metavar="PX",
                        help="longer box side (input px) under which a box counts as small")


class BatchBars:
    """Batch progress of an epoch: a tqdm bar (loss, rate, ETA) when stderr is a terminal,
    else a few plain lines per epoch for logs; nothing when not ``enabled`` (``raptor -q``)."""

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self.tty = isatty(sys.stderr)
        self._bar: Any = None

    def on_batch(self, i: int, n: int, loss: float) -> None:
        if not self.enabled:
            return
        if self.tty:
            if self._bar is None:
                from tqdm import tqdm

                self._bar = tqdm(total=n, desc="  batches", unit="batch", file=sys.stderr,
                                 leave=False, dynamic_ncols=True)
            self._bar.set_postfix(loss=f"{loss:.3f}", refresh=False)
            self._bar.update(1)
        elif i % max(1, n // 4) == 0 and i < n:  # logs: a few lines per epoch
            print(f"  batch {i}/{n} loss {loss:.3f}", file=sys.stderr, flush=True)

    def end_epoch(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def run(args: argparse.Namespace) -> int:
    from raptor.frontend.detect.train import EpochStats, TrainConfig, train_detector

    config = TrainConfig(
        data=args.data,
        out=args.out,
        epochs=args.epochs,
        batch=args.batch,
        imgsz=args.imgsz,
        lr=args.lr,
        width=args.width,
        augment=not args.no_augment,
        seed=args.seed,
        threads=args.threads,
        max_train_images=args.max_images,
        fine_level=not args.no_fine_level,
        small_weight=args.small_weight,
        small_box_px=args.small_px,
    )
    bars = BatchBars(enabled=not quiet(args))

    def on_epoch(s: EpochStats) -> None:
        bars.end_epoch()
        per_class = " ".join(f"{k}={v:.3f}" for k, v in s.val_ap50.items())
        print(
            f"epoch {s.epoch}/{config.epochs}  loss {s.loss:.3f} (box {s.box_loss:.3f} "
            f"cls {s.cls_loss:.3f})  val mAP@0.5 {s.val_map50:.3f}  [{per_class}]  "
            f"lr {s.lr:.2e}  {s.seconds:.1f}s",
            flush=True,
        )

    result = train_detector(config, on_epoch=on_epoch, on_batch=bars.on_batch)
    print(
        f"exported epoch {result.best_epoch} (val mAP@0.5 {result.best_map50:.3f}) -> "
        f"{result.out}  [{result.seconds:.0f}s]"
    )
    return 0
