"""Output of an evaluation: the text table, metrics.json, errors.csv and the CDF plots."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from raptor.eval.frames import FrameErrors
    from raptor.eval.metrics import Metrics, Report

#: File names written by :func:`write_report`.
METRICS_FILE = "metrics.json"
ERRORS_FILE = "errors.csv"
PLOT_TRANSLATION = "cdf_translation.png"
PLOT_ROTATION = "cdf_rotation.png"
PLOT_INPLANE_DEPTH = "cdf_inplane_depth.png"

#: The CDF plots' x-axis ends at ``CDF_CLIP_MARGIN`` times the ``CDF_CLIP_PERCENTILE``-th
#: percentile of the errors they show (all curves pooled), when some error lies beyond.
CDF_CLIP_PERCENTILE = 95.0
CDF_CLIP_MARGIN = 1.5


def _fmt(value: float | None, scale: float = 1.0, digits: int = 3) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value * scale:.{digits}f}"


def format_table(report: Report) -> str:
    """An aligned text table: one row for overall, each class and each object; then (when the
    report has it) a line on how the estimates were matched, and a warning when estimates were
    matched by timestamp only or none matched."""
    header = (
        "name", "frames", "cover%", "t_mean_m", "t_med_m", "r_mean_deg", "r_med_deg",
        "inplane_med_m", "depth_med_m", "5deg5cm%",
    )

    def row(name: str, m: Metrics) -> tuple[str, ...]:
        return (
            name,
            str(m.frames),
            _fmt(m.coverage, 100.0, 1),
            _fmt(m.translation_mean_m),
            _fmt(m.translation_median_m),
            _fmt(m.rotation_mean_deg, digits=2),
            _fmt(m.rotation_median_deg, digits=2),
            _fmt(m.inplane_median_m),
            _fmt(m.depth_median_m),
            _fmt(m.within_5deg_5cm, 100.0, 1),
        )

    rows = [row(f"overall ({report.protocol})", report.overall)]
    rows += [row(f"class {name}", m) for name, m in report.classes.items()]
    rows += [
        row(f"object {oid} ({report.object_classes[oid]})", m) for oid, m in report.objects.items()
    ]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(cells: tuple[str, ...]) -> str:
        first = cells[0].ljust(widths[0])
        rest = [c.rjust(w) for c, w in zip(cells[1:], widths[1:], strict=True)]
        return "  ".join([first, *rest])

    out = [line(header), "  ".join("-" * w for w in widths)]
    out += [line(r) for r in rows]
    if report.matching is not None:
        out.append(report.matching.summary())
    return "\n".join(out)


def write_report(report: Report, out_dir: str | Path) -> list[Path]:
    """Write metrics.json, errors.csv (per-frame errors) and the three CDF plots into ``out_dir``.

    The plots (like Fig. 4 of the MSL-RAPTOR paper) show, per class, the share of ground-truth
    frames whose error is below x: translation, rotation, and in-plane (solid) vs absolute depth
    (dashed). Frames without an estimate never count, so a curve levels off at the coverage. The
    x-axis is clipped by :func:`cdf_x_limit` (the axis label says so, with how many errors lie
    beyond).

    Returns:
        the paths written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    metrics_path = out / METRICS_FILE
    metrics_path.write_text(
        json.dumps(report.to_json_dict(), indent=2, allow_nan=False) + "\n", encoding="utf-8"
    )
    written.append(metrics_path)

    errors_path = out / ERRORS_FILE
    written.append(_write_errors_csv(report.errors, errors_path))

    written += _plot_cdfs(report, out)
    return written


def _write_errors_csv(errors: FrameErrors, path: Path) -> Path:
    est_frame = errors.estimate_frame
    lines = ["frame,object_id,class,translation_m,rotation_deg,inplane_m,depth_m,estimate_frame"]
    for i in range(len(errors)):
        vals = [
            errors.translation_m[i], errors.rotation_deg[i], errors.inplane_m[i], errors.depth_m[i]
        ]
        cells = ["" if not np.isfinite(v) else f"{v:.9g}" for v in vals]
        cells.append("" if est_frame is None or est_frame[i] < 0 else str(est_frame[i]))
        lines.append(
            f"{errors.frame[i]},{errors.object_id[i]},{errors.class_name[i]}," + ",".join(cells)
        )
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def cdf_x_limit(
    values: np.ndarray, percentile: float = CDF_CLIP_PERCENTILE, margin: float = CDF_CLIP_MARGIN
) -> tuple[float, int]:
    """Right end of a CDF plot's x-axis for the (k,) non-negative errors ``values`` (all curves
    pooled), and how many errors lie beyond it.

    The axis ends at ``margin`` times the ``percentile``-th percentile, so that a few outliers
    do not squeeze the useful range; when no error lies beyond that, at the largest error (plus
    5 %). 1.0 when there are no errors or all are 0.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0 or float(np.max(v)) <= 0.0:
        return 1.0, 0
    clip = float(np.percentile(v, percentile)) * margin
    largest = float(np.max(v))
    if largest <= clip or clip <= 0.0:
        return largest * 1.05, 0
    return clip, int(np.count_nonzero(v > clip))


def _ecdf(values: np.ndarray, total: int) -> tuple[np.ndarray, np.ndarray]:
    """Step points of the empirical CDF of ``values`` as a share of ``total`` frames."""
    x = np.sort(values)
    y = np.arange(1, x.size + 1) / max(total, 1)
    return np.concatenate([[0.0], x]), np.concatenate([[0.0], y])


def _clip_note(beyond: int, total: int) -> str:
    """The x-label note of a clipped CDF plot."""
    pct = f"{CDF_CLIP_PERCENTILE:g}th percentile"
    return f"(x clipped at {CDF_CLIP_MARGIN:g} x the {pct}; {beyond} of {total} errors beyond)"


def _plot_cdfs(report: Report, out: Path) -> list[Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    errors = report.errors
    names = list(report.classes)
    colors = [f"C{i % 10}" for i in range(len(names))]
    specs = [
        (PLOT_TRANSLATION, "translation error [m]", [("translation_m", "-", "")]),
        (PLOT_ROTATION, "rotation error [deg]", [("rotation_deg", "-", "")]),
        (
            PLOT_INPLANE_DEPTH,
            "translation error [m]",
            [("inplane_m", "-", " in-plane"), ("depth_m", "--", " depth")],
        ),
    ]
    paths: list[Path] = []
    for filename, xlabel, curves in specs:
        fig = Figure(figsize=(5.0, 3.8), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        drawn: list[tuple[str, str, str, np.ndarray, int]] = []
        for name, color in zip(names, colors, strict=True):
            sel = errors.class_name == name
            total = int(np.count_nonzero(sel))
            for attr, style, suffix in curves:
                values = np.abs(getattr(errors, attr)[sel & errors.has_estimate])
                drawn.append((f"{name}{suffix}", style, color, values, total))
        pooled = np.concatenate([v for *_, v, _ in drawn] or [np.zeros(0)])
        x_right, beyond = cdf_x_limit(pooled)
        for label, style, color, values, total in drawn:
            x, y = _ecdf(values, total)
            # continue each curve flat to the right edge: it levels off at the coverage
            x = np.append(x, max(x_right, float(x[-1])))
            y = np.append(y, y[-1])
            ax.step(x, y, where="post", linestyle=style, color=color, label=label)
        if beyond:
            xlabel = f"{xlabel}\n{_clip_note(beyond, pooled.size)}"
        ax.set_xlabel(xlabel, fontsize="small" if beyond else None)
        ax.set_ylabel("share of frames")
        ax.set_ylim(0.0, 1.02)
        ax.set_xlim(0.0, x_right)
        ax.grid(True, alpha=0.3)
        if names:
            ax.legend(fontsize="small", loc="lower right")
        fig.tight_layout()
        path = out / filename
        fig.savefig(path)
        paths.append(path)
    return paths
