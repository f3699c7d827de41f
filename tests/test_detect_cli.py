"""``raptor detect`` on image folders, sequences and videos; detections.csv I/O."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from raptor.cli import main
from raptor.errors import InputError
from raptor.frontend.detect.runner import open_source, read_detections_csv
from test_detect_onnx import COCO3, V8_ROWS, _expected_source_box, make_model


@pytest.fixture()
def model(tmp_path: Path) -> Path:
    return make_model(tmp_path / "v8.onnx", V8_ROWS.T[None],
                      metadata={"names": COCO3, "task": "detect"})


def _image_dir(root: Path, n: int = 3) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        cv2.imwrite(str(root / f"img_{i:02d}.png"), np.full((480, 640, 3), 90, np.uint8))
    return root


def test_detect_image_dir_writes_the_csv(tmp_path: Path, model: Path) -> None:
    src = _image_dir(tmp_path / "imgs")
    out = tmp_path / "det.csv"
    assert main(["detect", str(src), "--out", str(out), "--model", str(model)]) == 0
    rows = list(csv.reader(out.open()))
    assert rows[0] == ["frame", "class", "score", "x0", "y0", "x1", "y1"]
    assert [r[:2] for r in rows[1:]] == [["0", "mug"], ["0", "bottle"], ["1", "mug"],
                                         ["1", "bottle"], ["2", "mug"], ["2", "bottle"]]
    np.testing.assert_allclose([float(v) for v in rows[1][3:]],
                               _expected_source_box(60, 90, 40, 60), atol=0.01)
    back = read_detections_csv(out)
    assert [f.frame for f in back] == [0, 1, 2] and back[0].detections[0].score == 0.9


def test_detect_checked_drops_boxes_failing_the_checks(tmp_path: Path, model: Path) -> None:
    src = _image_dir(tmp_path / "imgs", 1)
    out = tmp_path / "det.csv"
    # the mug box is 80 x 120: w/h 0.67 inside mug's [0.2, 1.3]; --min-score 0.8 drops the bottle
    rc = main(["detect", str(src), "--out", str(out), "--model", str(model), "--checked",
               "--min-score", "0.8"])
    assert rc == 0
    rows = list(csv.reader(out.open()))[1:]
    assert [r[1] for r in rows] == ["mug"]
    # --map adds a class: the airplane becomes a quadrotor (w/h 1, inside [1, 5])
    rc = main(["detect", str(src), "--out", str(out), "--model", str(model),
               "--map", "airplane=quadrotor", "--conf", "0.5"])
    assert [r[1] for r in list(csv.reader(out.open()))[1:]] == ["quadrotor", "mug", "bottle"]


def test_detect_sequence_and_video_overlay(tmp_path: Path, model: Path, tiny_sequence) -> None:  # type: ignore[no-untyped-def]
    seq = tiny_sequence(n_frames=4, images=True)
    out = tmp_path / "det.csv"
    video = tmp_path / "overlay.mp4"
    rc = main(["detect", str(seq), "--out", str(out), "--model", str(model), "--video",
               str(video)])
    assert rc == 0
    frames = read_detections_csv(out)
    assert [f.frame for f in frames] == [0, 1, 2, 3]
    assert video.is_file() and video.stat().st_size > 0
    av = pytest.importorskip("av")
    with av.open(str(video)) as c:  # H.264, which browsers play (not mp4v's MPEG-4 Part 2)
        assert c.streams.video[0].codec_context.name == "h264"
    cap = cv2.VideoCapture(str(video))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    assert n == 4
    # the overlay video is itself a valid source
    src = open_source(video)
    assert src.kind == "video" and sum(1 for _ in src.frames()) == 4


def test_detect_errors(tmp_path: Path, model: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["detect", str(tmp_path / "missing"), "--out", str(tmp_path / "d.csv"),
               "--model", str(model)])
    assert rc == 2 and "no such sequence" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no images"):
        open_source(tmp_path / "empty")
    bad = tmp_path / "bad.csv"
    bad.write_text("frame,class,score,x0,y0,x1,y1\n0,mug,0.9,1,2,x,4\n")
    with pytest.raises(InputError, match="non-numeric") as info:
        read_detections_csv(bad)
    assert info.value.line == 2
