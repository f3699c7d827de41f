"""Training loop, validation mAP and ONNX export for raptor's built-in detector (torch, CPU)."""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from raptor.errors import InputError
from raptor.frontend.detect import Detection
from raptor.frontend.detect.boxops import edges_to_inclusive
from raptor.frontend.detect.metrics import DetectionMetrics, GroundTruth, evaluate_detections
from raptor.frontend.detect.train.data import (
    LetterboxedSet,
    YoloSplit,
    augment,
    load_letterboxed,
    load_yolo_dataset,
)
from raptor.frontend.detect.train.model import ExportModel, RaptorDetNet, detection_loss
from raptor.frontend.detect.yolo_onnx import OutputLayout, decode_predictions

__all__ = [
    "EpochStats",
    "TrainConfig",
    "TrainResult",
    "evaluate_model",
    "export_onnx",
    "sampling_weights",
    "train_detector",
]


@dataclass(frozen=True)
class TrainConfig:
    """Settings of :func:`train_detector`.

    Attributes:
        data: dataset directory (with data.yaml) or the data.yaml file.
        out: the ONNX file to write.
        epochs, batch, imgsz: training length, batch size, square input side (multiple of 32).
        lr: peak AdamW learning rate (linear warm-up over the first epoch, cosine decay).
        weight_decay: AdamW weight decay.
        width: channel base of the network (model size grows with width^2).
        fine_level: give the network the stride-4 output level (small objects).
        augment: random zoom / shift / flip / colour jitter.
        seed: seeds torch and numpy.
        threads: torch intra-op threads (None = torch's default).
        ema_decay: decay of the weight moving average used for validation and export.
        val_conf: confidence threshold for the validation mAP.
        max_train_images: use at most this many training images (None = all).
        small_box_px: a training image counts as showing a small object when one of its boxes
            has a longer side under this many pixels at the network input.
        small_weight: images with a small object are drawn this many times as often as the
            others (epochs sample with replacement when it is not 1; an epoch keeps the size of
            the training set).
    """

    data: Path
    out: Path
    epochs: int = 30
    batch: int = 16
    imgsz: int = 320
    lr: float = 3e-3
    weight_decay: float = 5e-4
    width: int = 16
    fine_level: bool = True
    augment: bool = True
    seed: int = 0
    threads: int | None = None
    ema_decay: float = 0.998
    val_conf: float = 0.01
    max_train_images: int | None = None
    small_box_px: float = 24.0
    small_weight: float = 3.0

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch < 1:
            raise InputError("epochs and batch must be >= 1")
        if self.imgsz < 64 or self.imgsz % 32:
            raise InputError(f"imgsz must be a multiple of 32 and >= 64, got {self.imgsz}")
        if self.width < 4:
            raise InputError(f"width must be >= 4, got {self.width}")
        if self.small_weight <= 0:
            raise InputError(f"small_weight must be > 0, got {self.small_weight}")


@dataclass(frozen=True)
class EpochStats:
    """One epoch: mean training losses, validation mAP@0.5 (EMA weights), lr, wall time."""

    epoch: int
    loss: float
    box_loss: float
    cls_loss: float
    val_map50: float
    val_ap50: dict[str, float]
    lr: float
    seconds: float


@dataclass(frozen=True)
class TrainResult:
    """The exported model and the training history (``best_epoch``: the exported one)."""

    out: Path
    names: tuple[str, ...]
    epochs: list[EpochStats] = field(default_factory=list)
    best_epoch: int = 0
    best_map50: float = 0.0
    seconds: float = 0.0


class _Ema:
    """Exponential moving average of the model weights (decay ramps up from 0)."""

    def __init__(self, model: RaptorDetNet, decay: float):
        self.model: RaptorDetNet = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.decay = decay
        self.updates = 0

    def update(self, model: torch.nn.Module) -> None:
        self.updates += 1
        d = self.decay * (1.0 - math.exp(-self.updates / 100.0))
        with torch.no_grad():
            src = model.state_dict()
            for k, v in self.model.state_dict().items():
                if v.dtype.is_floating_point:
                    v.mul_(d).add_(src[k].detach(), alpha=1.0 - d)
                else:
                    v.copy_(src[k])


def _to_tensor(images: np.ndarray) -> torch.Tensor:
    """``(B, S, S, 3)`` BGR uint8 -> ``(B, 3, S, S)`` RGB float in [0, 1]."""
    x = torch.from_numpy(np.ascontiguousarray(images[..., ::-1]))
    return x.permute(0, 3, 1, 2).float().div_(255.0)


def _pad_targets(
    boxes: list[np.ndarray], classes: list[np.ndarray]
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    m = max((b.shape[0] for b in boxes), default=0)
    B = len(boxes)
    gb = np.zeros((B, m, 4), np.float32)
    gc = np.zeros((B, m), np.int64)
    gm = np.zeros((B, m), bool)
    for i, (b, c) in enumerate(zip(boxes, classes, strict=True)):
        gb[i, : b.shape[0]] = b
        gc[i, : c.shape[0]] = c
        gm[i, : b.shape[0]] = True
    return torch.from_numpy(gb), torch.from_numpy(gc), torch.from_numpy(gm)


def sampling_weights(
    boxes: list[np.ndarray], small_box_px: float, small_weight: float
) -> np.ndarray:
    """Per-image draw probabilities ``(n,)``: images with a box ``(m, 4)`` xyxy whose longer
    side is under ``small_box_px`` weigh ``small_weight``, the others 1."""
    small = np.array([
        b.shape[0] > 0 and bool(np.any(np.maximum(b[:, 2] - b[:, 0], b[:, 3] - b[:, 1])
                                       < small_box_px))
        for b in boxes
    ], dtype=bool)
    w = np.where(small, small_weight, 1.0)
    return w / w.sum()


def _ground_truth(split: YoloSplit, sets: LetterboxedSet) -> list[GroundTruth]:
    gts = []
    for lab, info in zip(split.labels, sets.infos, strict=True):
        w, h = info.src_width, info.src_height
        cx, cy, bw, bh = lab[:, 1] * w, lab[:, 2] * h, lab[:, 3] * w, lab[:, 4] * h
        edges = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], axis=1)
        gts.append(GroundTruth(edges_to_inclusive(edges.reshape(-1, 4), w, h), lab[:, 0]))
    return gts


def evaluate_model(
    model: RaptorDetNet,
    val: LetterboxedSet,
    ground_truth: list[GroundTruth],
    names: tuple[str, ...],
    conf: float = 0.01,
    iou: float = 0.5,
    batch: int = 32,
) -> DetectionMetrics:
    """mAP@0.5 of ``model`` on letterboxed validation images against ``ground_truth``
    (source-image inclusive px, class ids as names are converted to ``names``)."""
    export = ExportModel(model).eval()
    layout = OutputLayout("v8", True, len(names))
    preds: list[list[Detection]] = []
    with torch.no_grad():
        for start in range(0, val.images.shape[0], batch):
            out = export(_to_tensor(val.images[start : start + batch])).numpy()
            for k in range(out.shape[0]):
                raw = decode_predictions(out[k], layout, val.infos[start + k], conf, iou)
                preds.append([
                    Detection(b, names[int(c)], float(s))
                    for b, s, c in zip(raw.boxes_xyxy, raw.scores, raw.class_ids, strict=True)
                ])
    named = [
        GroundTruth(g.boxes_xyxy, np.array([names[int(float(c))] for c in g.class_names]))
        for g in ground_truth
    ]
    return evaluate_detections(preds, named, 0.5)


def export_onnx(
    model: RaptorDetNet, path: Path, names: tuple[str, ...], imgsz: int, opset: int = 17
) -> Path:
    """Export to ONNX (dynamic H, W) with Ultralytics-style metadata (``names``, ``imgsz``,
    ``stride``, ``task``) and check it runs in onnxruntime."""
    import onnx
    import onnxruntime as ort

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    export = ExportModel(copy.deepcopy(model).cpu().eval()).eval()
    levels = "4, 8, 16, 32" if model.fine_level else "8, 16, 32"
    dummy = torch.zeros(1, 3, imgsz, imgsz)
    torch.onnx.export(
        export,
        (dummy,),
        str(path),
        input_names=["images"],
        output_names=["output0"],
        opset_version=opset,
        dynamic_axes={"images": {2: "height", 3: "width"}, "output0": {2: "anchors"}},
        dynamo=False,
    )
    proto = onnx.load(str(path))
    meta = {
        "names": repr(dict(enumerate(names))),
        "imgsz": repr([imgsz, imgsz]),
        "stride": "32",
        "task": "detect",
        "raptor": f"raptor anchor-free detector v2, strides {levels} (YOLOv8 output layout)",
        "description": "raptor built-in detector",
    }
    del proto.metadata_props[:]
    for k, v in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = k, v
    onnx.save(proto, str(path))
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    out = sess.run(None, {"images": dummy.numpy()})[0]
    with torch.no_grad():
        ref = export(dummy).numpy()
    if out.shape != ref.shape or not np.allclose(out, ref, atol=1e-3, rtol=1e-3):
        raise RuntimeError("exported ONNX model disagrees with the torch model")
    return path


def train_detector(
    config: TrainConfig,
    on_epoch: Callable[[EpochStats], None] | None = None,
    on_batch: Callable[[int, int, float], None] | None = None,
) -> TrainResult:
    """Train raptor's detector on a YOLO dataset, export the best epoch (by validation mAP@0.5)
    to ``config.out`` and return the history.

    ``on_epoch(stats)`` is called after each epoch; ``on_batch(i, n_batches, loss)`` after each
    batch (progress reporting).
    """
    t_start = time.perf_counter()
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    dataset = load_yolo_dataset(config.data)
    train_split = dataset.train
    if config.max_train_images is not None:
        n = min(config.max_train_images, len(train_split.image_paths))
        train_split = YoloSplit(train_split.image_paths[:n], train_split.labels[:n])
    train = load_letterboxed(train_split, config.imgsz)
    val = load_letterboxed(dataset.val, config.imgsz)
    gt_val = _ground_truth(dataset.val, val)
    names = dataset.names

    model = RaptorDetNet(len(names), config.width, config.fine_level)
    opt = _optimizer(model, config)
    ema = _Ema(model, config.ema_decay)
    n_train = train.images.shape[0]
    draw_p = sampling_weights(train.boxes, config.small_box_px, config.small_weight)
    per_epoch = max(1, math.ceil(n_train / config.batch))
    total_steps = per_epoch * config.epochs
    schedule = _Schedule(config.lr, min(per_epoch, max(1, total_steps // 5)), total_steps)
    history: list[EpochStats] = []
    best_map, best_epoch, best_state = -1.0, 0, copy.deepcopy(ema.model.state_dict())
    step = 0
    for epoch in range(1, config.epochs + 1):
        t0 = time.perf_counter()
        model.train()
        order: np.ndarray = (
            rng.permutation(n_train) if config.small_weight == 1.0
            else np.asarray(rng.choice(n_train, size=n_train, replace=True, p=draw_p))
        )
        sums = np.zeros(3)
        lr = config.lr
        for b in range(per_epoch):
            idx = order[b * config.batch : (b + 1) * config.batch]
            lr = schedule.at(step)
            losses = _train_step(model, opt, ema, _batch(train, idx, config.augment, rng), lr)
            step += 1
            sums += losses
            if on_batch is not None:
                on_batch(b + 1, per_epoch, losses[0])
        metrics = evaluate_model(ema.model, val, gt_val, names, conf=config.val_conf)
        stats = EpochStats(
            epoch,
            float(sums[0] / per_epoch),
            float(sums[1] / per_epoch),
            float(sums[2] / per_epoch),
            metrics.mean_ap,
            dict(metrics.ap),
            lr,
            time.perf_counter() - t0,
        )
        history.append(stats)
        if on_epoch is not None:
            on_epoch(stats)
        score = metrics.mean_ap if np.isfinite(metrics.mean_ap) else 0.0
        if score >= best_map:
            best_map, best_epoch = score, epoch
            best_state = copy.deepcopy(ema.model.state_dict())
    final = RaptorDetNet(len(names), config.width, config.fine_level)
    final.load_state_dict(best_state)
    export_onnx(final, config.out, names, config.imgsz)
    return TrainResult(
        config.out, names, history, best_epoch, best_map, time.perf_counter() - t_start
    )


def _optimizer(model: RaptorDetNet, config: TrainConfig) -> torch.optim.AdamW:
    """AdamW with weight decay on the weights, none on biases and norm parameters."""
    decay: list[torch.nn.Parameter] = []
    no_decay: list[torch.nn.Parameter] = []
    for name, p in model.named_parameters():
        (no_decay if p.ndim <= 1 or name.endswith(".bias") else decay).append(p)
    return torch.optim.AdamW(
        [{"params": decay, "weight_decay": config.weight_decay},
         {"params": no_decay, "weight_decay": 0.0}],
        lr=config.lr,
    )


@dataclass(frozen=True)
class _Schedule:
    """The learning rate per optimiser step: linear warm-up over ``warmup`` steps to ``lr``,
    then cosine decay to 2 % of it at ``total_steps``."""

    lr: float
    warmup: int
    total_steps: int

    def at(self, step: int) -> float:
        if step < self.warmup:
            return self.lr * (step + 1) / self.warmup
        frac = (step - self.warmup) / max(1, self.total_steps - self.warmup)
        return self.lr * (0.02 + 0.98 * 0.5 * (1.0 + math.cos(math.pi * frac)))


def _batch(
    train: LetterboxedSet, idx: np.ndarray, augment_images: bool, rng: np.random.Generator
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The images ``idx`` of the training set (augmented in order) as a tensor, with their padded
    targets (boxes, classes, mask)."""
    imgs, boxes, classes = [], [], []
    for i in idx:
        img, bx, cl = train.images[i], train.boxes[i], train.classes[i]
        if augment_images:
            img, bx, cl = augment(img, bx, cl, rng)
        imgs.append(img)
        boxes.append(bx)
        classes.append(cl)
    gb, gc, gm = _pad_targets(boxes, classes)
    return _to_tensor(np.stack(imgs)), gb, gc, gm


def _train_step(
    model: RaptorDetNet, opt: torch.optim.Optimizer, ema: _Ema,
    batch: tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor], lr: float,
) -> tuple[float, float, float]:
    """One optimiser step at learning rate ``lr`` (gradients clipped to norm 10, EMA updated);
    returns the loss, box loss and class loss."""
    x, gb, gc, gm = batch
    for g in opt.param_groups:
        g["lr"] = lr
    loss, box_l, cls_l = detection_loss(model(x), gb, gc, gm)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
    opt.step()
    ema.update(model)
    return float(loss.detach()), float(box_l), float(cls_l)
