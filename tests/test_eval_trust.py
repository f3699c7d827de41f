"""Evaluation outputs users can trust (issue 17): timestamp-checked matching, evo-style error
statistics in metrics.json, CDF plots clipped at a high quantile.

Dropped-frame sequence: a recording of 6 frames (t = 10.0, 10.1, ..., 10.5) of one crate whose
ground truth moves 0.1 m along x per frame. The tracking run lost recording frame 2 (a dropped
image), so its frames 0..4 are recording frames 0, 1, 3, 4, 5: the frame numbers shift after the
drop, the timestamps are right. Estimate k is off by ``0.01 (k + 1)`` m along z and ``k + 1`` deg
about z, so the correctly matched errors are 0.01..0.05 m and 1..5 deg. One more row (run frame 5,
t = 10.75) has no ground truth.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from raptor.errors import InputError
from raptor.eval import (
    METRICS_FILE,
    PLOT_INPLANE_DEPTH,
    PLOT_ROTATION,
    PLOT_TRANSLATION,
    EvalConfig,
    Report,
    evaluate,
    format_table,
    write_report,
)

CAMERA_YAML = """\
image_width: 640
image_height: 480
camera_matrix: {rows: 3, cols: 3, data: [500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0]}
"""

OBJECTS_YAML = """\
classes:
  crate:
    size: [0.30, 0.20, 0.10]
    symmetry: none
  can:
    size: [0.07, 0.12, 0.07]
    symmetry: y
"""

POSE_HEADER = "frame,timestamp,object_id,class,tx,ty,tz,qx,qy,qz,qw"
RECORDED = [0, 1, 3, 4, 5]  # recording frame of each tracking-run frame (frame 2 was dropped)


def _ts(frame: int) -> float:
    return 10.0 + 0.1 * frame


def _zrot(deg: float) -> str:
    half = math.radians(deg) / 2.0
    return f"0.0,0.0,{math.sin(half):.12f},{math.cos(half):.12f}"


def _write_seq(root: Path, n_frames: int, gt_rows: list[str]) -> Path:
    root.mkdir()
    (root / "camera.yaml").write_text(CAMERA_YAML)
    (root / "objects.yaml").write_text(OBJECTS_YAML)
    frames = "\n".join(f"{f},{_ts(f):.9f}" for f in range(n_frames))
    (root / "frames.csv").write_text(f"frame,timestamp\n{frames}\n")
    (root / "gt.csv").write_text("\n".join([POSE_HEADER, *gt_rows]) + "\n")
    return root


@pytest.fixture()
def dropped(tmp_path: Path) -> tuple[Path, Path]:
    """(sequence dir, poses.csv) of the dropped-frame sequence."""
    gt = [f"{f},{_ts(f):.9f},1,crate,{0.1 * f:.3f},0.0,2.0,0.0,0.0,0.0,1.0" for f in range(6)]
    seq = _write_seq(tmp_path / "seq", 6, gt)
    rows = [POSE_HEADER + ",status"]
    for k, r in enumerate(RECORDED):
        tz = 2.0 + 0.01 * (k + 1)
        rows.append(f"{k},{_ts(r):.9f},1,crate,{0.1 * r:.3f},0.0,{tz:.4f},{_zrot(k + 1)},tracking")
    rows.append(f"5,{10.75:.9f},1,crate,0.5,0.0,2.0,0.0,0.0,0.0,1.0,tracking")
    poses = tmp_path / "poses.csv"
    poses.write_text("\n".join(rows) + "\n")
    return seq, poses


def _evaluate(seq: Path, poses: Path, config: EvalConfig | None = None) -> Report:
    from raptor.io import load_sequence, read_poses

    sequence = load_sequence(seq)
    return evaluate(sequence, read_poses(poses, classes=sequence.classes), config or EvalConfig())


# ------------------------------------------------------------------- matching by timestamp


def test_dropped_frame_is_matched_by_timestamp(dropped: tuple[Path, Path]) -> None:
    report = _evaluate(*dropped)
    e = report.errors
    np.testing.assert_array_equal(e.has_estimate, [True, True, False, True, True, True])
    np.testing.assert_allclose(
        e.translation_m[e.has_estimate], [0.01, 0.02, 0.03, 0.04, 0.05], atol=1e-9
    )
    np.testing.assert_allclose(e.rotation_deg[e.has_estimate], [1, 2, 3, 4, 5], atol=1e-6)
    np.testing.assert_array_equal(e.estimate_frame, [0, 1, -1, 2, 3, 4])
    m = report.matching
    assert m is not None
    assert (m.estimates, m.by_frame, m.by_timestamp, m.unmatched) == (6, 2, 3, 1)
    assert report.unmatched_estimates == 1 and m.gt_without_estimate == 1
    assert report.overall.coverage == pytest.approx(5 / 6)
    summary = format_table(report).splitlines()[-2:]
    assert "2 by frame and timestamp, 3 by timestamp only" in summary[0]
    assert "1 unmatched" in summary[0] and "1 ms" in summary[0]
    assert summary[1].startswith("warning: 3 estimated rows have frame numbers that disagree")


def test_cli_reports_matching_counts(
    dropped: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from raptor.cli import main

    seq, poses = dropped
    assert main(["evaluate", str(seq), str(poses), "--out", str(tmp_path / "out")]) == 0
    printed = capsys.readouterr().out
    assert "matched 5 of 6 estimated rows" in printed and "1 unmatched" in printed
    data = json.loads((tmp_path / "out" / METRICS_FILE).read_text())
    assert data["matching"] == {
        "timestamp_tolerance_s": 0.001,
        "estimates": 6,
        "matched_by_frame": 2,
        "matched_by_timestamp": 3,
        "unmatched_estimates": 1,
        "gt_without_estimate": 1,
    }
    assert data["unmatched_estimates"] == 1
    assert data["overall"]["translation_m"]["max"] == pytest.approx(0.05, abs=1e-9)
    rows = (tmp_path / "out" / "errors.csv").read_text().splitlines()
    assert rows[3].startswith("2,1,crate,,") and rows[4].endswith(",2")


def _rewrite(poses: Path, out: Path, shift_s: float, extra: tuple[str, ...] = ()) -> Path:
    """poses.csv with every timestamp shifted by ``shift_s`` and ``extra`` rows appended."""
    lines = poses.read_text().splitlines()
    rows = [lines[0]]
    for line in lines[1:]:
        cells = line.split(",")
        cells[1] = f"{float(cells[1]) + shift_s:.9f}"
        rows.append(",".join(cells))
    out.write_text("\n".join([*rows, *extra]) + "\n")
    return out


def test_tolerance_decides(dropped: tuple[Path, Path], tmp_path: Path) -> None:
    seq, poses = dropped
    jittered = _rewrite(poses, tmp_path / "jitter.csv", 0.0006)  # 0.6 ms late
    m = _evaluate(seq, jittered).matching
    assert m is not None and (m.by_frame, m.by_timestamp, m.unmatched) == (2, 3, 1)
    m = _evaluate(seq, jittered, EvalConfig(timestamp_tolerance_s=0.0005)).matching
    assert m is not None and m.nothing_matched
    with pytest.raises(InputError, match="timestamp_tolerance_s"):
        EvalConfig(timestamp_tolerance_s=-1e-3)


def test_one_ground_truth_row_takes_the_nearest_estimate(
    dropped: tuple[Path, Path], tmp_path: Path
) -> None:
    # two more rows (frames 7, 8: no ground truth) near recording frame 3, which run frame 2
    # matches exactly: run frame 2 keeps it (nearest, then first), the two are unmatched
    seq, poses = dropped
    extra = tuple(f"{f},{t:.9f},1,crate,0.3,0.0,2.0,0.0,0.0,0.0,1.0,tracking"
                  for f, t in ((7, 10.3), (8, 10.3002)))
    report = _evaluate(seq, _rewrite(poses, tmp_path / "more.csv", 0.0, extra))
    assert report.matching is not None and report.matching.unmatched == 3
    assert report.errors.estimate_frame[3] == 2


def test_unknown_timestamps_match_by_frame(dropped: tuple[Path, Path]) -> None:
    from raptor.io import load_sequence, read_poses

    seq, poses_path = dropped
    sequence = load_sequence(seq)
    poses = read_poses(poses_path, classes=sequence.classes)
    no_time = dataclasses.replace(poses, timestamp=np.full(len(poses), np.nan))
    m = evaluate(sequence, no_time).matching
    assert m is not None and (m.by_frame, m.by_timestamp, m.unmatched) == (6, 0, 0)


def test_nothing_matches_is_clear(
    dropped: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from raptor.cli import main

    seq, poses = dropped
    shifted = _rewrite(poses, tmp_path / "shifted.csv", 100.0)  # another clock
    report = _evaluate(seq, shifted)
    assert report.matching is not None and report.matching.nothing_matched
    assert report.overall.coverage == 0.0
    table = format_table(report)
    assert "warning: none of the 6 estimated poses matches" in table
    assert "timestamps differ by 100.1 s (median)" in table
    # the CLI stops with an error that names the poses file, and writes nothing
    rc = main(["evaluate", str(seq), str(shifted), "--out", str(tmp_path / "out")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "shifted.csv" in err and "none of the 6 estimated poses" in err
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ RMSE, max, std in metrics.json


def test_metrics_json_has_evo_statistics(dropped: tuple[Path, Path], tmp_path: Path) -> None:
    report = _evaluate(*dropped)
    write_report(report, tmp_path)
    data = json.loads((tmp_path / METRICS_FILE).read_text())
    e = report.errors
    has = e.has_estimate
    known = {
        "translation_m": np.array([0.01, 0.02, 0.03, 0.04, 0.05]),
        "rotation_deg": np.array([1.0, 2.0, 3.0, 4.0, 5.0]),
        "inplane_m": e.inplane_m[has],
        "depth_m": np.abs(e.depth_m[has]),
    }
    for key, values in known.items():
        block = data["overall"][key]
        assert list(block)[:2] == ["mean", "median"]  # existing keys first, unchanged
        assert block["mean"] == pytest.approx(np.mean(values), abs=1e-9)
        assert block["median"] == pytest.approx(np.median(values), abs=1e-9)
        assert block["rmse"] == pytest.approx(np.sqrt(np.mean(values**2)), abs=1e-9)
        assert block["max"] == pytest.approx(np.max(values), abs=1e-9)
        assert block["std"] == pytest.approx(np.std(values), abs=1e-9)
        assert data["objects"]["1"][key]["rmse"] == pytest.approx(block["rmse"])
    assert data["overall"]["translation_m"]["rmse"] == pytest.approx(math.sqrt(0.0011), abs=1e-9)
    assert report.overall.rotation_std_deg == pytest.approx(math.sqrt(2.0), abs=1e-6)
    nocs = _evaluate(*dropped, EvalConfig(protocol="nocs")).overall
    assert nocs.translation_rmse_m == pytest.approx(report.overall.translation_rmse_m)


# -------------------------------------------------------------------------------- CDF x-range


def test_cdf_x_axis_is_clipped_at_a_high_quantile(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """100 crate frames with errors up to 1 cm and 10 can frames, one of them 2 m off: the
    translation plot's x-axis ends near the pooled 95th percentile, not at the outlier, and
    says so."""
    from matplotlib.figure import Figure

    gt, est = [], []
    for f in range(100):
        gt.append(f"{f},{_ts(f):.9f},1,crate,0.0,0.0,2.0,0.0,0.0,0.0,1.0")
        est.append(f"{f},{_ts(f):.9f},1,crate,{0.001 * (f % 10 + 1):.4f},0.0,2.0,0,0,0,1,tracking")
    for f in range(10):
        gt.append(f"{f},{_ts(f):.9f},2,can,0.0,0.0,1.0,0.0,0.0,0.0,1.0")
        dx = 2.0 if f == 4 else 0.005
        est.append(f"{f},{_ts(f):.9f},2,can,{dx},0.0,1.0,0,0,0,1,tracking")
    seq = _write_seq(tmp_path / "seq", 100, gt)
    poses = tmp_path / "poses.csv"
    poses.write_text("\n".join([POSE_HEADER + ",status", *est]) + "\n")
    report = _evaluate(seq, poses)

    seen: dict[str, tuple[float, str]] = {}
    original = Figure.savefig

    def spy(self: Figure, fname: Path, *args: object, **kwargs: object) -> None:
        ax = self.axes[0]
        seen[Path(fname).name] = (ax.get_xlim()[1], ax.get_xlabel())
        original(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", spy)
    write_report(report, tmp_path / "out")
    assert set(seen) == {PLOT_TRANSLATION, PLOT_ROTATION, PLOT_INPLANE_DEPTH}
    x_right, label = seen[PLOT_TRANSLATION]
    assert x_right < 0.05  # the outlier is at 2 m; the useful range ends near 1 cm
    assert "clipped at" in label and "95th percentile" in label and "1 of 110 errors" in label
    rot_right, rot_label = seen[PLOT_ROTATION]  # no rotation error at all: a unit axis, no note
    assert rot_right == 1.0 and "clipped" not in rot_label


def test_cdf_x_limit() -> None:
    from raptor.eval import cdf_x_limit

    values = np.concatenate([np.linspace(0.0, 1.0, 99), [50.0]])
    right, beyond = cdf_x_limit(values)
    assert right == pytest.approx(1.5 * np.percentile(values, 95)) and beyond == 1
    right, beyond = cdf_x_limit(np.linspace(0.0, 1.0, 100))  # nothing far out: up to the max
    assert right == pytest.approx(1.05) and beyond == 0
    assert cdf_x_limit(np.zeros(0)) == (1.0, 0)
