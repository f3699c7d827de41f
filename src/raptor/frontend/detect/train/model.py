"""raptor's compact anchor-free detector (torch).

Architecture: a plain strided CNN backbone (Conv-BN-SiLU, strides 2..32), a light FPN
(top-down, 1x1 laterals + 3x3 fusion) and one head shared by the stride-4, -8, -16 and -32
levels (the stride-4 level serves objects under ~16 px at the network input, e.g. distant drones).
Each anchor point (cell centre) predicts the distances ``ltrb`` from itself to the box sides
(softplus, in units of the level's stride) and ``C`` class logits.

The export form (:class:`ExportModel`) outputs ``(1, 4 + C, N)``: ``[cx, cy, w, h]`` in input
pixels and sigmoid class scores, i.e. the Ultralytics YOLOv8 layout, so that
:class:`~raptor.frontend.detect.yolo_onnx.YoloOnnxDetector` runs it unchanged.

Training targets (:func:`detection_loss`): FCOS-style assignment -- an anchor is a candidate for
a box when its centre lies inside the box (grown to at least one stride) and within
``radius`` strides of the box centre, and the box's size suits the anchor's level; an anchor with
several candidates takes the smallest box. Loss = ``box_weight`` x GIoU loss over positives +
BCE over all anchors against IoU-aware targets (positives: the IoU of their predicted box,
at least ``min_quality``), normalised by the number of positives.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

__all__ = [
    "STRIDES", "ExportModel", "RaptorDetNet", "detection_loss", "level_strides", "make_anchors"
]

#: Strides of the detection levels (a model built with ``fine_level=False`` has the last three).
STRIDES: tuple[int, ...] = (4, 8, 16, 32)
#: Per-level range of max(l, t, r, b) (pixels) that the level is responsible for (the finest
#: level of a model also takes every box below its range).
_SCALE_RANGES: tuple[tuple[float, float], ...] = (
    (0.0, 16.0), (8.0, 48.0), (24.0, 112.0), (72.0, 1e9)
)


class ConvBN(nn.Sequential):
    def __init__(self, c_in: int, c_out: int, stride: int = 1, k: int = 3):
        super().__init__(
            nn.Conv2d(c_in, c_out, k, stride, k // 2, bias=False),
            nn.BatchNorm2d(c_out),
            nn.SiLU(inplace=True),
        )


class RaptorDetNet(nn.Module):
    """The detector. ``forward(x (B, 3, H, W))`` -> list per level of
    ``(ltrb_raw (B, 4, h, w), cls_logits (B, C, h, w))``.

    Args:
        n_classes: number of classes.
        fine_level: with the stride-4 level (False: strides 8, 16, 32 only).
        width: channel base; backbone stages use ``width x (1, 2, 4, 6, 8)`` channels, the
            FPN and the shared head ``3 x width``.
    """

    def __init__(self, n_classes: int, width: int = 16, fine_level: bool = True):
        super().__init__()
        w = width
        self.n_classes = n_classes
        self.fine_level = fine_level
        self.stem = nn.Sequential(ConvBN(3, w, 2), ConvBN(w, 2 * w, 2))
        self.s8 = nn.Sequential(ConvBN(2 * w, 4 * w, 2), ConvBN(4 * w, 4 * w))
        self.s16 = nn.Sequential(ConvBN(4 * w, 6 * w, 2), ConvBN(6 * w, 6 * w))
        self.s32 = nn.Sequential(
            ConvBN(6 * w, 8 * w, 2), ConvBN(8 * w, 8 * w), ConvBN(8 * w, 8 * w)
        )
        c = 3 * w
        self.lat4 = ConvBN(2 * w, c, k=1) if fine_level else None
        self.lat8 = ConvBN(4 * w, c, k=1)
        self.lat16 = ConvBN(6 * w, c, k=1)
        self.lat32 = ConvBN(8 * w, c, k=1)
        self.fuse16 = ConvBN(c, c)
        self.fuse8 = ConvBN(c, c)
        self.head = ConvBN(c, c)
        self.box_out = nn.Conv2d(c, 4, 1)
        self.cls_out = nn.Conv2d(c, n_classes, 1)
        with torch.no_grad():
            self.cls_out.bias.fill_(-4.6)  # type: ignore[union-attr]  # prior 0.01
            self.box_out.bias.fill_(1.0)  # type: ignore[union-attr]

    def forward(self, x: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        c4 = self.stem(x)
        c8 = self.s8(c4)
        c16 = self.s16(c8)
        c32 = self.s32(c16)
        p32 = self.lat32(c32)
        p16 = self.fuse16(self.lat16(c16) + F.interpolate(p32, size=c16.shape[2:], mode="nearest"))
        p8 = self.fuse8(self.lat8(c8) + F.interpolate(p16, size=c8.shape[2:], mode="nearest"))
        levels = [p8, p16, p32]
        if self.lat4 is not None:
            levels.insert(0, self.lat4(c4) + F.interpolate(p8, size=c4.shape[2:], mode="nearest"))
        out = []
        for p in levels:
            h = self.head(p)
            out.append((self.box_out(h), self.cls_out(h)))
        return out


def level_strides(feats: list[tuple[torch.Tensor, torch.Tensor]]) -> tuple[int, ...]:
    """Strides of a model's output levels: the last ``len(feats)`` of :data:`STRIDES`."""
    return STRIDES[len(STRIDES) - len(feats):]


def make_anchors(
    feats: list[tuple[torch.Tensor, torch.Tensor]],
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Anchor centres ``(N, 2)`` input px, strides ``(N,)`` and level index ``(N,)`` for the
    levels' feature maps, row-major per level, levels in :data:`STRIDES` order; ``level`` indexes
    :data:`STRIDES`."""
    points, strides, levels = [], [], []
    first = len(STRIDES) - len(feats)
    for lvl, ((box, _), s) in enumerate(zip(feats, level_strides(feats), strict=True), first):
        h, w = box.shape[2], box.shape[3]
        ys = (torch.arange(h, dtype=torch.float32) + 0.5) * s
        xs = (torch.arange(w, dtype=torch.float32) + 0.5) * s
        gy, gx = torch.meshgrid(ys, xs, indexing="ij")
        points.append(torch.stack([gx.reshape(-1), gy.reshape(-1)], dim=1))
        strides.append(torch.full((h * w,), float(s)))
        levels.append(torch.full((h * w,), lvl, dtype=torch.int64))
    return torch.cat(points), torch.cat(strides), torch.cat(levels)


def flatten_outputs(
    feats: list[tuple[torch.Tensor, torch.Tensor]],
) -> tuple[torch.Tensor, torch.Tensor]:
    """``ltrb_raw (B, N, 4)`` and ``cls_logits (B, N, C)`` over all levels."""
    box = torch.cat([b.flatten(2) for b, _ in feats], dim=2).transpose(1, 2)
    cls = torch.cat([c.flatten(2) for _, c in feats], dim=2).transpose(1, 2)
    return box, cls


def decode_ltrb(
    ltrb_raw: torch.Tensor, anchors: torch.Tensor, strides: torch.Tensor
) -> torch.Tensor:
    """``(B, N, 4)`` raw outputs -> ``(B, N, 4)`` xyxy input px."""
    d = F.softplus(ltrb_raw) * strides[None, :, None]
    return torch.cat([anchors[None] - d[..., :2], anchors[None] + d[..., 2:]], dim=-1)


class ExportModel(nn.Module):
    """Wraps :class:`RaptorDetNet` for ONNX export: ``(1, 3, H, W)`` RGB in [0, 1] ->
    ``(1, 4 + C, N)`` (YOLOv8 layout)."""

    def __init__(self, net: RaptorDetNet):
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        feats = self.net(x)
        box_raw, cls = flatten_outputs(feats)
        parts = []
        for (b, _), s in zip(feats, level_strides(feats), strict=True):
            h, w = b.shape[2], b.shape[3]
            ys = (torch.arange(h, dtype=torch.float32, device=x.device) + 0.5) * s
            xs = (torch.arange(w, dtype=torch.float32, device=x.device) + 0.5) * s
            gy = ys.view(-1, 1).expand(h, w).reshape(-1)
            gx = xs.view(1, -1).expand(h, w).reshape(-1)
            parts.append(torch.stack([gx, gy, torch.full_like(gx, float(s))], dim=1))
        grid = torch.cat(parts, dim=0)
        anchors, strides = grid[:, :2], grid[:, 2]
        xyxy = decode_ltrb(box_raw, anchors, strides)
        cxcy = (xyxy[..., :2] + xyxy[..., 2:]) / 2
        wh = xyxy[..., 2:] - xyxy[..., :2]
        out = torch.cat([cxcy, wh, torch.sigmoid(cls)], dim=-1)
        return out.transpose(1, 2)


def _giou(a: torch.Tensor, b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """IoU and GIoU of matching xyxy boxes ``(..., 4)``."""
    area_a = (a[..., 2] - a[..., 0]).clamp(min=0) * (a[..., 3] - a[..., 1]).clamp(min=0)
    area_b = (b[..., 2] - b[..., 0]).clamp(min=0) * (b[..., 3] - b[..., 1]).clamp(min=0)
    lt = torch.maximum(a[..., :2], b[..., :2])
    rb = torch.minimum(a[..., 2:], b[..., 2:])
    inter = (rb - lt).clamp(min=0).prod(-1)
    union = area_a + area_b - inter + 1e-7
    iou = inter / union
    clt = torch.minimum(a[..., :2], b[..., :2])
    crb = torch.maximum(a[..., 2:], b[..., 2:])
    carea = (crb - clt).clamp(min=0).prod(-1) + 1e-7
    return iou, iou - (carea - union) / carea


def assign(
    anchors: torch.Tensor,
    strides: torch.Tensor,
    levels: torch.Tensor,
    gt_boxes: torch.Tensor,
    gt_mask: torch.Tensor,
    radius: float = 2.5,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Assign anchors to ground-truth boxes (vectorised over batch, anchors and boxes).

    Args:
        anchors: ``(N, 2)``; strides, levels: ``(N,)``.
        gt_boxes: ``(B, M, 4)`` xyxy input px, padded; gt_mask: ``(B, M)`` bool valid rows.

    Returns:
        ``fg (B, N)`` bool positives and ``idx (B, N)`` int64 the assigned box per anchor.
    """
    B, M = gt_mask.shape
    N = anchors.shape[0]
    if M == 0:
        return torch.zeros(B, N, dtype=torch.bool), torch.zeros(B, N, dtype=torch.int64)
    ax = anchors[None, :, None, 0]
    ay = anchors[None, :, None, 1]
    s = strides[None, :, None]
    x0, y0, x1, y1 = (gt_boxes[:, None, :, k] for k in range(4))  # (B, 1, M)
    gcx, gcy = (x0 + x1) / 2, (y0 + y1) / 2
    half_w = torch.maximum((x1 - x0) / 2, s / 2)
    half_h = torch.maximum((y1 - y0) / 2, s / 2)
    dx, dy = (ax - gcx).abs(), (ay - gcy).abs()
    inside = (dx < half_w) & (dy < half_h)
    near = (dx < radius * s) & (dy < radius * s)
    ltrb_max = torch.maximum(
        torch.maximum(ax - x0, x1 - ax), torch.maximum(ay - y0, y1 - ay)
    )
    lo_l = torch.tensor([r[0] for r in _SCALE_RANGES])[levels]
    lo = torch.where(levels == levels.min(), 0.0, lo_l)[None, :, None]
    hi = torch.tensor([r[1] for r in _SCALE_RANGES])[levels][None, :, None]
    in_range = (ltrb_max >= lo) & (ltrb_max <= hi)
    base = inside & near & gt_mask[:, None, :]
    cand = base & in_range
    has = cand.any(dim=1, keepdim=True)  # (B, 1, M): box has a same-scale anchor
    cand = torch.where(has, cand, base)
    area = ((x1 - x0) * (y1 - y0)).expand(B, N, M)
    area = torch.where(cand, area, torch.full_like(area, float("inf")))
    best_area, idx = area.min(dim=2)
    return torch.isfinite(best_area), idx


def detection_loss(
    feats: list[tuple[torch.Tensor, torch.Tensor]],
    gt_boxes: torch.Tensor,
    gt_classes: torch.Tensor,
    gt_mask: torch.Tensor,
    *,
    box_weight: float = 2.0,
    min_quality: float = 0.3,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(total, box_loss, cls_loss)`` for a batch.

    ``gt_boxes (B, M, 4)`` xyxy input px, ``gt_classes (B, M)`` int64, ``gt_mask (B, M)`` bool.
    """
    anchors, strides, levels = make_anchors(feats)
    box_raw, cls_logits = flatten_outputs(feats)
    pred = decode_ltrb(box_raw, anchors, strides)
    fg, idx = assign(anchors, strides, levels, gt_boxes, gt_mask)
    n_pos = max(int(fg.sum()), 1)
    target_cls = torch.zeros_like(cls_logits)
    if fg.any():
        tgt_boxes = torch.gather(gt_boxes, 1, idx[..., None].expand(-1, -1, 4))[fg]
        tgt_cls = torch.gather(gt_classes, 1, idx)[fg]
        iou, giou = _giou(pred[fg], tgt_boxes)
        box_loss = (1.0 - giou).sum() / n_pos
        quality = iou.detach().clamp(min=min_quality)
        pos_rows = target_cls[fg]
        pos_rows[torch.arange(pos_rows.shape[0]), tgt_cls] = quality
        target_cls[fg] = pos_rows
    else:
        box_loss = pred.sum() * 0.0
    cls_loss = F.binary_cross_entropy_with_logits(cls_logits, target_cls, reduction="sum") / n_pos
    total = box_weight * box_loss + cls_loss
    return total, box_loss.detach(), cls_loss.detach()
