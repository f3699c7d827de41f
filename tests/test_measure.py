"""Tests of ``raptor measure`` and raptor.frontend.track.measure on a tiny rendered sequence."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from raptor.cli import main
from raptor.errors import InputError
from raptor.eval_boxes import rotated_iou
from raptor.frontend.track.measure import (
    MeasureConfig,
    initial_box_from_pose,
    measure_sequence,
    noisy_initial_box,
)
from raptor.io import load_sequence, read_boxes, read_poses


@pytest.fixture(scope="module")
def seq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("pyrender")
    from raptor.sim import SimConfig
    from raptor.sim.render import write_rendered_sequence

    out = tmp_path_factory.mktemp("measure") / "seq"
    write_rendered_sequence(
        SimConfig(scenario="tabletop", seed=3, frames=12, width=320, height=240), out)
    return out


def test_initial_box_is_projected_pose_with_bounded_noise(seq: Path) -> None:
    s = load_sequence(seq)
    assert s.init is not None
    c = s.classes[str(s.init.class_name[0])]
    b = initial_box_from_pose(s.camera, c, s.init.position[0], s.init.quat_xyzw[0])
    assert s.gt_boxes is not None
    # projected points' box matches the renderer's (points box of the gt pose, init has noise)
    assert rotated_iou(b, s.gt_boxes.points_box[0]) > 0.7
    rng = np.random.default_rng(0)
    for _ in range(50):
        n = noisy_initial_box(b, 0.05, rng)
        assert abs(n[0] - b[0]) <= 0.05 * b[2] + 1e-9 or abs(n[0] - b[0]) <= 0.05 * b[3] + 1e-9
        assert n[2] * n[3] == pytest.approx(b[2] * b[3], rel=0.11)
    r1 = measure_sequence(s, MeasureConfig(seed=5))
    r2 = measure_sequence(s, MeasureConfig(seed=5))
    assert np.array_equal(r1.all_boxes.box, r2.all_boxes.box)   # seeded


def test_measure_then_track_end_to_end(seq: Path, tmp_path: Path) -> None:
    boxes_csv = tmp_path / "boxes.csv"
    assert main(["measure", str(seq), "--out", str(boxes_csv)]) == 0
    s = load_sequence(seq)
    boxes = read_boxes(boxes_csv, frames=s.frames, classes=s.classes)
    assert len(boxes) >= 8
    assert np.all((boxes.score >= 0.3) & (boxes.score <= 1.0))
    g = s.gt_boxes
    assert g is not None
    gm = {int(f): i for i, f in enumerate(g.frame)}
    ious = [float(rotated_iou(boxes.box[i], g.box[gm[int(f)]]))
            for i, f in enumerate(boxes.frame) if int(f) in gm]
    assert np.median(ious) > 0.6
    out = tmp_path / "track"
    assert main(["track", str(seq), "--boxes", str(boxes_csv), "--out", str(out)]) == 0
    poses = read_poses(out / "poses.csv", classes=s.classes)
    assert len(poses) >= len(boxes)
    assert main(["evaluate", str(seq), "--boxes", str(boxes_csv)]) == 0


def test_measure_with_init_box_and_other_tracker(seq: Path, tmp_path: Path) -> None:
    s = load_sequence(seq)
    assert s.gt_boxes is not None
    b = s.gt_boxes.box[0]
    out = tmp_path / "b.csv"
    text = ",".join(f"{x:.3f}" for x in b)
    assert main(["measure", str(seq), "--out", str(out), "--tracker", "kcf",
                 "--init-box", text]) == 0
    boxes = read_boxes(out)
    assert boxes.frame[0] == 0 and np.allclose(boxes.box[0], b, atol=1e-3)


def test_measure_errors(seq: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["measure", str(seq), "--out", str(tmp_path / "x.csv"), "--tracker", "vit",
                 "--model", f"net={tmp_path / 'missing.onnx'}"]) == 2
    assert "missing.onnx" in capsys.readouterr().err
    assert main(["measure", str(seq), "--out", str(tmp_path / "x.csv"),
                 "--init-box", "1,2,3"]) == 2
    bare = tmp_path / "noimg"
    shutil.copytree(seq, bare, ignore=shutil.ignore_patterns("images"))
    assert main(["measure", str(bare), "--out", str(tmp_path / "x.csv")]) == 2
    assert "images" in capsys.readouterr().err
    with pytest.raises(InputError):
        measure_sequence(load_sequence(bare), MeasureConfig())
