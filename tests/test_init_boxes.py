"""Starting from given boxes (issue 19, item 1): ``--init-box`` text and init_box.csv parsing and
validation, the image loop starting an object from a box without a detector (and its tracker
re-acquiring it), and ``raptor track`` / ``raptor measure`` with init boxes on a synthetic video,
image folder and sequence directory (a textured tile moving over a noisy background)."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from raptor.camera import Camera, save_camera
from raptor.cli import main
from raptor.errors import InputError
from raptor.frontend.track import TrackPrior, TrackResult
from raptor.io import (
    FrameTable,
    InitBox,
    init_boxes_from_option,
    parse_init_box,
    read_init_boxes,
    resolve_init_boxes,
    write_sequence,
)
from raptor.objects import load_objects
from raptor.pipeline.config import LoopConfig
from raptor.pipeline.loop import ImageLoop, Source
from raptor.pipeline.sources import Frame
from raptor.pipeline.track import Status

W, H, N, FPS = 320, 240, 30, 30.0
FX = 300.0
TILE = 60  # px side of the synthetic tile
X0, Y0, DX, DY = 80, 70, 2, 1  # its top-left corner in frame 0 and its motion per frame
OBJECTS_YAML = "classes:\n  tile:\n    size: [0.2, 0.2, 0.02]\n    symmetry: none\n"
CAMERA = Camera.from_intrinsics(FX, FX, 159.5, 119.5, W, H)
INIT = f"{X0},{Y0},{X0 + TILE - 1},{Y0 + TILE - 1}"  # inclusive corners of the tile in frame 0


def _images(n: int = N) -> tuple[list[np.ndarray], np.ndarray]:
    """Frames of a red / yellow checkered tile moving over a dull noisy background, and the
    tile's centre (px) in each."""
    rng = np.random.default_rng(0)
    bg = cv2.resize(rng.integers(0, 256, (H // 4, W // 4, 3), dtype=np.uint8), (W, H))
    bg = (bg * 0.5 + 40).astype(np.uint8)
    bg[..., 2] //= 3
    yy, xx = np.mgrid[0:TILE, 0:TILE]
    chk = ((yy // 10 + xx // 10) % 2) == 0
    tex = np.zeros((TILE, TILE, 3), np.uint8)
    tex[chk], tex[~chk] = (0, 220, 255), (30, 30, 230)
    images, centres = [], []
    for i in range(n):
        x0, y0 = X0 + DX * i, Y0 + DY * i
        img = bg.copy()
        img[y0:y0 + TILE, x0:x0 + TILE] = tex
        images.append(img)
        centres.append((x0 + (TILE - 1) / 2, y0 + (TILE - 1) / 2))
    return images, np.array(centres)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The same clip as a lossless video, an image folder and a sequence directory, plus
    camera.yaml and objects.yaml."""
    from raptor.pipeline.video import write_video

    root = tmp_path_factory.mktemp("initbox")
    images, _ = _images()
    save_camera(CAMERA, root / "camera.yaml")
    (root / "objects.yaml").write_text(OBJECTS_YAML)
    write_video(root / "clip.mkv", images, FPS)
    folder = root / "folder"
    folder.mkdir()
    for i, img in enumerate(images):
        assert cv2.imwrite(str(folder / f"img_{i:04d}.png"), img)
    seq = root / "seq"
    write_sequence(seq, CAMERA, load_objects(root / "objects.yaml"),
                   FrameTable.uniform(N, FPS, t0=0.0))
    (seq / "images").mkdir()
    for i, img in enumerate(images):
        assert cv2.imwrite(str(seq / "images" / f"{i:06d}.png"), img)
    return {"root": root, "video": root / "clip.mkv", "folder": folder, "seq": seq,
            "camera": root / "camera.yaml", "objects": root / "objects.yaml"}


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# ------------------------------------------------------------------------------ parsing


def test_text_forms() -> None:
    b = parse_init_box("10,20,29,49")
    assert b.box == (19.5, 34.5, 20.0, 30.0, 0.0)  # inclusive corners: w = x1 - x0 + 1
    assert (b.frame, b.object_id, b.class_name) == (0, None, None)
    assert parse_init_box(" 10, 20, 29, 49 , mug").class_name == "mug"
    a = parse_init_box("100,50,40,30,0.2")  # five numbers: an angled box
    assert a.box == (100.0, 50.0, 40.0, 30.0, 0.2) and a.class_name is None
    assert parse_init_box("100,50,40,30,-0.2,mug").class_name == "mug"
    assert parse_init_box("5,5,5,5").box[2:4] == (1.0, 1.0)  # a one-pixel box


@pytest.mark.parametrize("text, words", [
    ("1,2,3", "expects"), ("1,2,3,x,y", "expects"), ("a,b,c,d", "expects"),
    ("1,2,3,4,", "expects"), ("1,2,3,4,5,6,7", "expects"), ("1,2,3,4,mug,x", "expects"),
    ("10,20,5,39", "x0 <= x1"), ("10,20,30,5,mug", "y0 <= y1"),
    ("100,50,0,30,0", "width and height"), ("nan,1,2,3", "finite"),
])
def test_bad_text_names_the_option(text: str, words: str) -> None:
    with pytest.raises(InputError) as e:
        parse_init_box(text)
    assert str(e.value).startswith("--init-box") and words in str(e.value), str(e.value)


def test_file_with_and_without_angle(tmp_path: Path) -> None:
    p = tmp_path / "init_box.csv"
    p.write_text("frame,object_id,class,x0,y0,x1,y1\n0,1,tile,10,20,29,49\n5,3,mug,0,0,9,9\n")
    boxes = read_init_boxes(p)
    assert [(b.frame, b.object_id, b.class_name) for b in boxes] == [(0, 1, "tile"), (5, 3, "mug")]
    assert boxes[0].box == (19.5, 34.5, 20.0, 30.0, 0.0) and boxes[1].line == 3
    p.write_text("frame,object_id,class,x0,y0,x1,y1,angle\n0,1,tile,10,20,29,49,0.3\n")
    assert read_init_boxes(p)[0].box == (19.5, 34.5, 20.0, 30.0, 0.3)
    assert init_boxes_from_option(str(p))[0].path == p  # a path is a file, text a box
    assert init_boxes_from_option("10,20,29,49")[0].path is None


@pytest.mark.parametrize("body, line, words", [
    ("frame,object_id,x0,y0,x1,y1\n0,1,1,2,3,4\n", 1, "missing column(s) class"),
    ("frame,object_id,class,x0,y0,x1,y1\n", 1, "only a header"),
    ("frame,object_id,class,x0,y0,x1,y1\n0,1,tile,1,2,3,4\n0,2,tile,1,x,3,4\n", 3,
     "column 'y0' must be a number"),
    ("frame,object_id,class,x0,y0,x1,y1\n0,1,tile,9,2,3,4\n", 2, "x0 <= x1"),
    ("frame,object_id,class,x0,y0,x1,y1\n0,1,tile,1,2,3,4\n2,1,tile,1,2,3,4\n", 3,
     "first given on line 2"),
    ("frame,object_id,class,x0,y0,x1,y1\n-1,1,tile,1,2,3,4\n", 2, "frame must be >= 0"),
    ("frame,object_id,class,x0,y0,x1,y1\n0,1.5,tile,1,2,3,4\n", 2, "integer"),
    ("frame,object_id,class,x0,y0,x1,y1\n0,1,tile,1,2,3\n", 2, "fields"),
    ("frame,object_id,class,x0,y0,x1,y1\n0,1,boat,1,2,3,4\n", 2, "unknown class 'boat'"),
    ("frame,object_id,class,x0,y0,x1,y1,angle\n0,1,tile,1,2,3,4,inf\n", 2, "non-finite"),
])
def test_file_errors_name_the_file_and_line(tmp_path: Path, body: str, line: int,
                                            words: str) -> None:
    p = tmp_path / "init_box.csv"
    p.write_text(body)
    with pytest.raises(InputError) as e:
        read_init_boxes(p, classes=["tile"])
    assert e.value.path == p and e.value.line == line and words in e.value.problem, str(e.value)


def test_missing_file_or_bad_value_names_the_option(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"--init-box expects .*no such file"):
        init_boxes_from_option(str(tmp_path / "nope.csv"))


def test_resolve_classes_and_ids() -> None:
    a, b = parse_init_box("1,1,9,9"), parse_init_box("20,20,29,29,mug")
    out = resolve_init_boxes([a, b], ["mug", "tile"], "mug")
    assert [(x.object_id, x.class_name) for x in out] == [(0, "mug"), (1, "mug")]
    assert resolve_init_boxes([a], ["tile"])[0].class_name == "tile"  # the only class
    with pytest.raises(InputError, match="--init-box: give the box's class"):
        resolve_init_boxes([a], ["mug", "tile"])
    with pytest.raises(InputError, match="contradicts --class tile"):
        resolve_init_boxes([b], ["mug", "tile"], "tile")
    with pytest.raises(InputError, match="--class: unknown class 'boat'"):
        resolve_init_boxes([a], ["mug"], "boat")
    with pytest.raises(InputError, match="unknown class 'mug'"):
        resolve_init_boxes([b], ["tile"])
    given = InitBox((5.0, 5.0, 4.0, 4.0, 0.0), 0, 0, "tile", Path("f.csv"), 2)
    free = resolve_init_boxes([given, a], ["tile"])
    assert [x.object_id for x in free] == [0, 1]  # ids not taken
    with pytest.raises(InputError) as e:
        resolve_init_boxes([given, InitBox((5.0, 5.0, 4.0, 4.0, 0.0), 3, 0, "tile",
                                           Path("f.csv"), 4)], ["tile"])
    assert e.value.line == 4 and "f.csv, line 2" in e.value.problem


# ------------------------------------------------------------------------------ the loop


def _frame(i: int, images: list[np.ndarray]) -> Frame:
    return Frame(i, i / FPS, images[i])


def test_filter_starts_from_the_box_with_the_papers_depth() -> None:
    """The first pose of an init box: depth ~ fx * size / box side (the paper's single-box
    rule), centre on the box's ray; the box is frame 0's measurement."""
    images, centres = _images(3)
    classes = load_objects_text()
    box = parse_init_box(INIT)
    loop = ImageLoop(CAMERA, classes, LoopConfig(), None,
                     init_boxes=resolve_init_boxes([box], classes))
    res = loop.step(_frame(0, images))
    (m,) = res.measurements
    assert (m.source, m.outcome, m.updated) == (Source.INIT_BOX, "initialised", True)
    (est,) = res.record.estimates
    assert est.status == Status.TRACKING and est.frame == 0
    depth = FX * 0.2 / TILE
    assert est.position[2] == pytest.approx(depth, rel=0.05)
    u = FX * est.position[0] / est.position[2] + 159.5
    assert u == pytest.approx(centres[0][0], abs=1.0)
    assert loop.undetectable_classes == ("tile",)  # no detector: the tracker alone


def load_objects_text() -> dict[str, object]:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "objects.yaml"
        p.write_text(OBJECTS_YAML)
        return dict(load_objects(p))  # type: ignore[arg-type]


class _Scripted:
    """A tracker that reports the tile's true box, with score 0 in ``blind`` frames."""

    def __init__(self, centres: np.ndarray, blind: range) -> None:
        self.centres, self.blind, self.k = centres, blind, 0

    def init(self, image: np.ndarray, box: np.ndarray) -> None:
        self.k = 0

    def update(self, image: np.ndarray, prior: TrackPrior | None = None) -> TrackResult:
        self.k += 1
        c = self.centres[self.k]
        return TrackResult(np.array([c[0], c[1], TILE, TILE, 0.0]),
                           0.0 if self.k in self.blind else 0.9)


def test_lost_init_box_object_is_reacquired_by_its_tracker() -> None:
    """No detector: the object is dropped after lost_after_s without boxes, keeps its tracker,
    and the tracker's next confident box re-acquires it (filter restarted from that box)."""
    n = 60
    _, centres = _images(n)
    images = [np.zeros((H, W, 3), np.uint8)] * n
    classes = load_objects_text()
    loop = ImageLoop(CAMERA, classes, LoopConfig(), None,
                     tracker_factory=lambda: _Scripted(centres, range(5, 45)),  # type: ignore[arg-type, return-value]
                     init_boxes=resolve_init_boxes([parse_init_box(INIT)], classes))
    result = loop.run(_frame(i, images) for i in range(n))
    status = result.poses.status
    assert status is not None
    assert status[0] == "tracking" and "lost" in set(status[30:45].tolist())
    assert set(status[45:].tolist()) == {"tracking"}
    assert result.summary.events.get("reacquired") == 1
    assert result.summary.reacquired_by_tracker == 1
    assert result.summary.detect_frames == 0
    assert "re-acquired by their own tracker 1 time(s)" in result.summary.text()


def test_loop_refuses_bad_init_boxes() -> None:
    classes = load_objects_text()
    with pytest.raises(InputError, match="needs an object_id and a class"):
        ImageLoop(CAMERA, classes, LoopConfig(), None, init_boxes=[parse_init_box(INIT)])
    box = InitBox((100.0, 100.0, 50.0, 50.0, 0.0), 0, 0, "mug")
    with pytest.raises(InputError, match="unknown class 'mug'"):
        ImageLoop(CAMERA, classes, LoopConfig(), None, init_boxes=[box])


# ------------------------------------------------------------------------------ raptor track


def _check_track_outputs(out: Path) -> None:
    _, centres = _images()
    poses = _rows(out / "poses.csv")
    assert [int(r["frame"]) for r in poses] == list(range(N))
    assert {r["object_id"] for r in poses} == {"0"} and poses[0]["status"] == "tracking"
    assert sum(r["status"] == "tracking" for r in poses) >= N - 2
    assert float(poses[0]["tz"]) == pytest.approx(FX * 0.2 / TILE, rel=0.05)
    boxes = _rows(out / "boxes.csv")
    assert (boxes[0]["frame"], boxes[0]["source"], boxes[0]["outcome"]) == (
        "0", "init_box", "initialised")
    err = [np.hypot(float(b["cx"]) - centres[int(b["frame"])][0],
                    float(b["cy"]) - centres[int(b["frame"])][1]) for b in boxes]
    assert len(boxes) >= N - 2 and max(err) < 3.0, max(err)
    tz = np.array([float(r["tz"]) for r in poses])
    assert np.all(np.abs(tz / (FX * 0.2 / TILE) - 1) < 0.15)


@pytest.mark.parametrize("kind", ["video", "folder", "seq", "bag"])
def test_track_from_an_init_box(inputs: dict[str, Path], tmp_path: Path, kind: str,
                                capsys: pytest.CaptureFixture[str]) -> None:
    """``raptor track INPUT --init-box x0,y0,x1,y1`` tracks a class the detector does not know,
    from frame 0 on, for a video, an image folder, a sequence directory and a ROS 1 bag."""
    out = tmp_path / "out"
    extra = [] if kind == "seq" else ["--objects", str(inputs["objects"])]
    if kind == "bag":
        pytest.importorskip("rosbags")
        from raptor.pipeline.rosbag import write_image_bag

        images, _ = _images()
        inputs = {**inputs, "bag": write_image_bag(
            tmp_path / "clip.bag", [_frame(i, images) for i in range(N)], CAMERA)}
    elif kind != "seq":
        extra += ["--camera", str(inputs["camera"])]
    assert main(["-q", "track", str(inputs[kind]), *extra, "--init-box", f"{INIT},tile",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "init boxes: #0 tile in frame 0" in text
    assert "no detection for class(es) tile" in text and "detection ran on 0" in text
    _check_track_outputs(out)


def test_track_from_an_init_box_file_without_detector(inputs: dict[str, Path],
                                                      tmp_path: Path) -> None:
    f = tmp_path / "init_box.csv"
    f.write_text(f"frame,object_id,class,x0,y0,x1,y1\n0,7,tile,{INIT}\n")
    out = tmp_path / "out"
    assert main(["-q", "track", str(inputs["video"]), "--camera", str(inputs["camera"]),
                 "--objects", str(inputs["objects"]), "--init-box", str(f),
                 "--detector", "none", "--out", str(out)]) == 0
    poses = _rows(out / "poses.csv")
    assert {r["object_id"] for r in poses} == {"7"} and len(poses) == N


def test_select_draws_on_the_first_frame(inputs: dict[str, Path], tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """``--select``: a clear error without a display; with one, cv2.selectROI's rectangle
    (x, y, w, h) on frame 0 starts the object there (class: the only one)."""
    args = ["-q", "track", str(inputs["video"]), "--camera", str(inputs["camera"]),
            "--objects", str(inputs["objects"]), "--select"]
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main([*args, "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "--select" in err and "no display" in err and "--init-box" in err
    shown: list[tuple[int, ...]] = []

    def select_roi(title: str, image: np.ndarray, **kw: object) -> tuple[int, int, int, int]:
        shown.append(image.shape)
        return (X0, Y0, TILE, TILE)

    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(cv2, "selectROI", select_roi)
    monkeypatch.setattr(cv2, "destroyWindow", lambda title: None)
    out = tmp_path / "b"
    assert main([*args, "--out", str(out)]) == 0
    assert shown == [(H, W, 3)]
    assert f"--select: box {INIT} in frame 0" in capsys.readouterr().out
    _check_track_outputs(out)


@pytest.mark.parametrize("flags, words", [
    (["--init-box", INIT, "--select"], "--select draws the first box"),
    (["--class", "tile"], "--class names the class"),
    (["--init-box", "1,2,3"], "--init-box expects"),
    (["--init-box", f"{INIT},boat"], "unknown class 'boat'"),
    (["--init-box", f"{INIT}", "--class", "boat"], "--class: unknown class 'boat'"),
    (["--init-box", "FILE", "--class", "tile"], "--class does not apply to --init-box FILE"),
    (["--init-box", "FILE", "--init-box", INIT], "do not repeat --init-box"),
    (["--init-box", "LATE"], "frame 40 is not in the input"),
    (["--init-box", INIT, "--protocol"], "--protocol"),
    (["--detector", "none"], "--detector none: nothing would start"),
])
def test_track_init_box_errors(inputs: dict[str, Path], tmp_path: Path, flags: list[str],
                               words: str, capsys: pytest.CaptureFixture[str]) -> None:
    good = tmp_path / "good.csv"
    good.write_text(f"frame,object_id,class,x0,y0,x1,y1\n0,0,tile,{INIT}\n")
    late = tmp_path / "late.csv"
    late.write_text(f"frame,object_id,class,x0,y0,x1,y1\n0,0,tile,{INIT}\n40,1,tile,{INIT}\n")
    flags = [str(good) if f == "FILE" else str(late) if f == "LATE" else f for f in flags]
    out = tmp_path / "out"
    assert main(["-q", "track", str(inputs["video"]), "--camera", str(inputs["camera"]),
                 "--objects", str(inputs["objects"]), *flags, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert words in err, err
    if words.startswith("frame 40"):
        assert "late.csv, line 3" in err
    assert not (out / "poses.csv").exists()


def test_boxes_mode_refuses_init_box(tiny_sequence: object, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    seq = tiny_sequence()  # type: ignore[operator]
    assert main(["track", str(seq), "--out", str(tmp_path / "o"), "--init-box", INIT]) == 2
    assert "--init-box only apply to the image loop" in capsys.readouterr().err


# ------------------------------------------------------------------------------ raptor measure


@pytest.mark.parametrize("kind", ["video", "folder", "seq"])
def test_measure_from_an_init_box(inputs: dict[str, Path], tmp_path: Path, kind: str) -> None:
    _, centres = _images()
    out = tmp_path / "boxes.csv"
    extra = [] if kind == "seq" else ["--camera", str(inputs["camera"]),
                                      "--objects", str(inputs["objects"])]
    assert main(["-q", "measure", str(inputs[kind]), *extra, "--init-box", INIT,
                 "--out", str(out)]) == 0
    rows = _rows(out)
    assert [int(r["frame"]) for r in rows] == list(range(N))
    assert rows[0]["class"] == "tile" and rows[0]["object_id"] == "0"
    assert [float(rows[0][k]) for k in ("cx", "cy", "w", "h", "angle")] == [
        X0 + 29.5, Y0 + 29.5, TILE, TILE, 0.0]
    err = [np.hypot(float(r["cx"]) - centres[int(r["frame"])][0],
                    float(r["cy"]) - centres[int(r["frame"])][1]) for r in rows]
    assert max(err) < 3.0, max(err)


def test_measure_file_and_angled_forms(inputs: dict[str, Path], tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "init_box.csv"
    f.write_text(f"frame,object_id,class,x0,y0,x1,y1,angle\n3,5,tile,{INIT},0\n")
    out = tmp_path / "a.csv"
    cam = ["--camera", str(inputs["camera"]), "--objects", str(inputs["objects"])]
    assert main(["-q", "measure", str(inputs["video"]), *cam, "--init-box", str(f),
                 "--out", str(out)]) == 0
    rows = _rows(out)
    assert rows[0]["frame"] == "3" and {r["object_id"] for r in rows} == {"5"}
    assert len(rows) == N - 3
    out = tmp_path / "b.csv"
    assert main(["-q", "measure", str(inputs["folder"]), *cam, "--init-box",
                 f"{X0 + 29.5},{Y0 + 29.5},{TILE},{TILE},0,tile", "--out", str(out)]) == 0
    assert len(_rows(out)) == N
    assert main(["-q", "measure", str(inputs["video"]), *cam, "--out", str(out)]) == 2
    assert "give the first box" in capsys.readouterr().err
    assert main(["-q", "measure", str(inputs["video"]), "--camera", str(inputs["camera"]),
                 "--init-box", INIT, "--out", str(out)]) == 2
    assert "give the box's class" in capsys.readouterr().err  # built-in classes: several


def test_detector_classes_maps_the_model_names() -> None:
    from raptor.frontend.detect import DetectorConfig, detector_classes

    class _Model:
        names = ("cup", "quadrotor", "zebra")
        config = DetectorConfig()

    assert detector_classes(_Model()) == {"mug", "quadrotor"}  # COCO cup -> mug; zebra dropped
    assert detector_classes(object()) is None  # unknown: may report any class
