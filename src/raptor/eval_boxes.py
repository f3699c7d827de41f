"""Front-end evaluation: angled boxes (boxes.csv) against a rendered sequence's gt_boxes.csv.

Scores, per object and overall, over the frames where the object is visible (gt_boxes'
``visible >= min_visible``):

* rotated-box IoU (``cv2.rotatedRectangleIntersection``): median, mean and the share of frames
  above 0.5; a visible frame without a box counts as IoU 0 in ``iou_with_missing``;
* centre error (px) and angle error (deg) modulo the box symmetry: the residual of
  :func:`raptor.geometry.box_residual` picks the nearest of the equivalent representations
  ``(w, h, a)``, ``(h, w, a + pi/2)``, ``(w, h, a + pi)``, so the angle error is at most 45 deg and
  a near-square box is never charged for the pi/2 ambiguity;
* after the object leaves the view (its gt row disappears or ``visible`` falls below
  ``min_visible``), the number of frames until the tracker's score drops below
  ``lost_score`` (no row in boxes.csv counts as dropped).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from raptor.geometry import box_corners, box_residual
from raptor.io import BoxTable, GtBoxTable

__all__ = [
    "BoxEvalConfig",
    "BoxMetrics",
    "BoxReport",
    "evaluate_boxes",
    "format_box_table",
    "rotated_iou",
    "write_box_report",
]


def rotated_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of angled boxes ``a (..., 5)`` and ``b (..., 5)`` (broadcast) -> ``(...)``.

    Exact polygon intersection by ``cv2.rotatedRectangleIntersection``; zero-area boxes give 0.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a, b = np.broadcast_arrays(a, b)
    shape = a.shape[:-1]
    fa = a.reshape(-1, 5)
    fb = b.reshape(-1, 5)
    out = np.zeros(fa.shape[0])
    ca = box_corners(fa)
    cb = box_corners(fb)
    for i in range(fa.shape[0]):
        area_a = fa[i, 2] * fa[i, 3]
        area_b = fb[i, 2] * fb[i, 3]
        if not (area_a > 0 and area_b > 0) or not np.all(np.isfinite(fa[i]) & np.isfinite(fb[i])):
            continue
        inter, _ = cv2.intersectConvexConvex(ca[i].astype(np.float32), cb[i].astype(np.float32))
        inter = max(float(inter), 0.0)
        out[i] = inter / (area_a + area_b - inter)
    return out.reshape(shape)


@dataclass(frozen=True)
class BoxEvalConfig:
    """Attributes:
        min_visible: frames where the object's visible share is at least this are scored.
        lost_score: a score below this counts as the tracker reporting the object lost.
    """

    min_visible: float = 0.5
    lost_score: float = 0.3


@dataclass(frozen=True)
class BoxMetrics:
    """Box metrics of one object or of all objects pooled.

    ``frames``: visible gt frames; ``coverage``: share of them with a box;
    ``iou_*`` over frames with a box; ``iou_with_missing_median``: missing boxes count as 0;
    ``centre_px_*``, ``angle_deg_*``: errors over frames with a box;
    ``frames_to_drop``: per exit from view, frames until the score dropped (None if it never did
    before the sequence ended or the object came back); ``exits``: number of exits.
    """

    frames: int
    coverage: float
    iou_median: float
    iou_mean: float
    iou_above_05: float
    iou_with_missing_median: float
    centre_px_median: float
    centre_px_mean: float
    angle_deg_median: float
    angle_deg_mean: float
    exits: int
    frames_to_drop: list[int | None]


@dataclass(frozen=True)
class BoxReport:
    """``overall`` and per object id."""

    overall: BoxMetrics
    objects: dict[int, BoxMetrics]

    def to_json(self) -> dict[str, object]:
        return {"overall": asdict(self.overall),
                "objects": {str(k): asdict(v) for k, v in self.objects.items()}}


def _stat(x: np.ndarray, fn: str) -> float:
    if x.size == 0:
        return float("nan")
    return float(np.median(x) if fn == "median" else np.mean(x))


def _exits(gt_frames: np.ndarray, visible: np.ndarray, n_frames: int, min_vis: float
           ) -> list[tuple[int, int]]:
    """(first frame out of view, first frame back in view or n_frames) per exit."""
    vis = np.zeros(n_frames, bool)
    ok = gt_frames < n_frames
    vis[gt_frames[ok]] = visible[ok] >= min_vis
    out: list[tuple[int, int]] = []
    f = 1
    while f < n_frames:
        if vis[f - 1] and not vis[f]:
            g = f
            while g < n_frames and not vis[g]:
                g += 1
            out.append((f, g))
            f = g
        f += 1
    return out


def _metrics(iou: np.ndarray, centre: np.ndarray, angle: np.ndarray, n_vis: int,
             drops: list[int | None]) -> BoxMetrics:
    with_missing = np.concatenate([iou, np.zeros(max(n_vis - iou.size, 0))])
    return BoxMetrics(
        frames=int(n_vis),
        coverage=float(iou.size / n_vis) if n_vis else float("nan"),
        iou_median=_stat(iou, "median"), iou_mean=_stat(iou, "mean"),
        iou_above_05=float(np.mean(iou > 0.5)) if iou.size else float("nan"),
        iou_with_missing_median=_stat(with_missing, "median"),
        centre_px_median=_stat(centre, "median"), centre_px_mean=_stat(centre, "mean"),
        angle_deg_median=_stat(angle, "median"), angle_deg_mean=_stat(angle, "mean"),
        exits=len(drops), frames_to_drop=drops,
    )


def evaluate_boxes(boxes: BoxTable, gt_boxes: GtBoxTable, n_frames: int,
                   config: BoxEvalConfig = BoxEvalConfig()) -> BoxReport:
    """Score ``boxes`` against the silhouette min-area boxes of ``gt_boxes``.

    Args:
        boxes: the front-end's boxes (boxes.csv).
        gt_boxes: gt_boxes.csv of the sequence.
        n_frames: frames in the sequence (exits near the end are cut there).
    """
    per: dict[int, BoxMetrics] = {}
    all_iou, all_c, all_a, all_drop = [], [], [], []
    n_vis_total = 0
    for oid in np.unique(gt_boxes.object_id):
        g = gt_boxes.take(gt_boxes.object_id == oid)
        b = boxes.take(boxes.object_id == oid)
        vis = g.visible >= config.min_visible
        gv = g.take(vis)
        bmap = {int(f): i for i, f in enumerate(b.frame)}
        idx_g = [i for i, f in enumerate(gv.frame) if int(f) in bmap]
        idx_b = [bmap[int(gv.frame[i])] for i in idx_g]
        zb = b.box[idx_b] if idx_b else np.zeros((0, 5))
        zg = gv.box[idx_g] if idx_g else np.zeros((0, 5))
        iou = rotated_iou(zb, zg) if idx_b else np.zeros(0)
        r = box_residual(zb, zg) if idx_b else np.zeros((0, 5))
        centre = np.hypot(r[:, 0], r[:, 1])
        angle = np.degrees(np.abs(r[:, 4]))
        drops: list[int | None] = []
        score = np.zeros(n_frames)
        score[b.frame[b.frame < n_frames]] = b.score[b.frame < n_frames]
        for start, end in _exits(g.frame, g.visible, n_frames, config.min_visible):
            low = np.nonzero(score[start:end] < config.lost_score)[0]
            drops.append(int(low[0]) if low.size else None)
        per[int(oid)] = _metrics(iou, centre, angle, int(vis.sum()), drops)
        all_iou.append(iou)
        all_c.append(centre)
        all_a.append(angle)
        all_drop.extend(drops)
        n_vis_total += int(vis.sum())
    cat = (lambda xs: np.concatenate(xs) if xs else np.zeros(0))  # noqa: E731
    overall = _metrics(cat(all_iou), cat(all_c), cat(all_a), n_vis_total, all_drop)
    return BoxReport(overall, per)


def format_box_table(report: BoxReport) -> str:
    """A plain-text table of the report."""
    head = (f"{'object':>8} {'frames':>6} {'cover':>6} {'IoU med':>7} {'IoU mean':>8} "
            f"{'>0.5':>5} {'ctr px':>7} {'ang deg':>7} {'exits':>5} {'drop after':>10}")
    lines = ["front-end boxes vs gt_boxes (silhouette min-area box)", head]

    def row(name: str, m: BoxMetrics) -> str:
        d = ",".join("-" if x is None else str(x) for x in m.frames_to_drop) or "-"
        return (f"{name:>8} {m.frames:>6d} {m.coverage:>6.3f} {m.iou_median:>7.3f} "
                f"{m.iou_mean:>8.3f} {m.iou_above_05:>5.2f} {m.centre_px_median:>7.2f} "
                f"{m.angle_deg_median:>7.2f} {m.exits:>5d} {d:>10}")

    for oid, m in report.objects.items():
        lines.append(row(str(oid), m))
    lines.append(row("overall", report.overall))
    return "\n".join(lines)


def write_box_report(report: BoxReport, path: str | Path) -> Path:
    """Write the report as JSON (box_metrics.json layout: overall, objects)."""
    p = Path(path)
    p.write_text(json.dumps(report.to_json(), indent=2, allow_nan=True))
    return p
