"""Hand-made keyframe labels of the real videos in ../shared/real (issue 19).

Skips when ../shared/real (next to the repository root) is absent. Checks the label files' format
and ranges, each video's frame count, and that each unoccluded cube box agrees with the image: the
image gradient inside the box (the textured cube) is stronger than in a band just outside it.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "real"
DATA = ROOT / "tests" / "data" / "real"
WIDTH, HEIGHT = 640, 480
# video folder -> frame count published in ../shared/real/README.md
VIDEOS = {"visp-cube-handheld": 989, "visp-cube-pillar": 261}
COLUMNS = ["frame", "object_id", "class", "visible", "occluded", "cx", "cy", "w", "h", "angle"]
MIN_CUBE_KEYFRAMES = 30
# median edge score the cube boxes of each video must exceed. The pillar cube is seen from above
# at an angle: its silhouette is a hexagon whose minimum-area rectangle touches it only near the
# vertices, so its scores are lower (median 1.28 with the labels, 1.02 with boxes moved by 25 px).
MEDIAN_EDGE = {"visp-cube-handheld": 1.3, "visp-cube-pillar": 1.15}
# unoccluded keyframes allowed to score <= 1.0, with the reason (checked by eye on overlays)
EDGE_EXEMPT = {
    "visp-cube-pillar": {
        50: "hexagonal silhouette turned about 40 degrees: the rectangle touches only its vertices",
        260: "the pillar's edge lies within 10 px of the cube's left side",
    },
}
# other classes: axis-aligned boxes (angle 0) around the visible outline
OTHER_CLASSES = {"mug": 2, "bottle": 3}

pytestmark = pytest.mark.skipif(
    not REAL.is_dir(), reason=f"real videos not found at {REAL} (../shared/real next to the repo)"
)


def load(name: str) -> list[dict[str, str]]:
    with (DATA / name / "keyframes.csv").open(newline="") as fh:
        reader = csv.DictReader(fh)
        assert reader.fieldnames is not None
        assert reader.fieldnames[: len(COLUMNS)] == COLUMNS
        return list(reader)


def corners(r: dict[str, str]) -> np.ndarray:
    cx, cy, w, h, a = (float(r[k]) for k in ("cx", "cy", "w", "h", "angle"))
    u = np.array([math.cos(a), math.sin(a)]) * w / 2
    v = np.array([-math.sin(a), math.cos(a)]) * h / 2
    c = np.array([cx, cy])
    return np.array([c - u - v, c + u - v, c + u + v, c - u + v])


def count_frames(path: Path) -> int:
    av = pytest.importorskip("av")
    with av.open(str(path)) as container:
        return sum(1 for _ in container.decode(video=0))


def check_rows(rows: list[dict[str, str]], n_frames: int) -> None:
    cubes = [r for r in rows if r["class"] == "cube" and float(r["visible"]) > 0]
    assert len(cubes) >= MIN_CUBE_KEYFRAMES, f"only {len(cubes)} cube keyframes"
    frames = [int(r["frame"]) for r in cubes]
    assert len(set(frames)) == len(frames), "duplicate cube keyframe"
    assert min(frames) == 0 and max(frames) >= n_frames - 30, "keyframes do not span the video"
    for r in rows:
        f = int(r["frame"])
        assert 0 <= f < n_frames, f"frame {f} outside the video"
        vis = float(r["visible"])
        assert 0.0 <= vis <= 1.0 and r["occluded"] in ("0", "1")
        if vis == 0:
            assert r["cx"] == "", f"frame {f}: box given for an invisible object"
            continue
        vals = [float(r[k]) for k in ("cx", "cy", "w", "h", "angle")]
        assert all(math.isfinite(x) for x in vals), f"frame {f}: non-finite value"
        assert vals[2] > 5 and vals[3] > 5, f"frame {f}: degenerate box"
        pts = corners(r)
        assert (pts[:, 0] >= -5).all() and (pts[:, 0] <= WIDTH - 1 + 5).all(), f"frame {f}: u"
        assert (pts[:, 1] >= -5).all() and (pts[:, 1] <= HEIGHT - 1 + 5).all(), f"frame {f}: v"


def outline_mean(mag: np.ndarray, r: dict[str, str], grow: float) -> float:
    """Mean of ``mag`` on a 3 px wide outline of the box grown by ``grow`` px on every side."""
    cv2 = pytest.importorskip("cv2")
    rr = dict(r, w=str(float(r["w"]) + 2 * grow), h=str(float(r["h"]) + 2 * grow))
    m = np.zeros(mag.shape, np.uint8)
    cv2.polylines(m, [np.round(corners(rr)).astype(np.int32)], True, 1, 3)
    return float(mag[m == 1].mean())


def edge_score(mag: np.ndarray, r: dict[str, str]) -> float:
    """Gradient on the box outline over that on the outlines 10 px inside and outside it.

    The cube's silhouette edges lie on the minimum-area rectangle, so a box that hugs the cube
    scores above 1; a box off the cube scores about 1 or below.
    """
    on = outline_mean(mag, r, 0.0)
    off = 0.5 * (outline_mean(mag, r, -10.0) + outline_mean(mag, r, 10.0))
    return on / max(off, 1e-6)


def scores(name: str, rows: list[dict[str, str]]) -> dict[int, float]:
    cv2 = pytest.importorskip("cv2")
    wanted = {int(r["frame"]): r for r in rows}
    cap = cv2.VideoCapture(str(REAL / name / "video.mp4"))
    out: dict[int, float] = {}
    i = 0
    while wanted and i <= max(wanted):
        ok, frame = cap.read()
        assert ok, f"could not read frame {i}"
        if i in wanted:
            g = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY).astype(np.float32)
            mag = np.hypot(cv2.Sobel(g, cv2.CV_32F, 1, 0), cv2.Sobel(g, cv2.CV_32F, 0, 1))
            out[i] = edge_score(mag, wanted[i])
        i += 1
    cap.release()
    return out


@pytest.mark.parametrize("name", sorted(VIDEOS))
def test_frame_count(name: str) -> None:
    assert count_frames(REAL / name / "video.mp4") == VIDEOS[name]


@pytest.mark.parametrize("name", sorted(VIDEOS))
def test_label_format_and_ranges(name: str) -> None:
    check_rows(load(name), VIDEOS[name])


def test_label_checks_can_fail() -> None:
    rows = load("visp-cube-handheld")
    bad = [dict(r) for r in rows]
    bad[0]["cx"] = "700"
    with pytest.raises(AssertionError):
        check_rows(bad, VIDEOS["visp-cube-handheld"])
    with pytest.raises(AssertionError):
        check_rows(rows[:10], VIDEOS["visp-cube-handheld"])
    with pytest.raises(AssertionError):
        check_rows(rows, 500)


@pytest.mark.parametrize("name", sorted(VIDEOS))
def test_cube_boxes_agree_with_image(name: str) -> None:
    rows = [r for r in load(name) if r["class"] == "cube" and float(r["visible"]) > 0]
    got = scores(name, rows)
    clear = {int(r["frame"]) for r in rows if r["occluded"] == "0"}
    exempt = EDGE_EXEMPT.get(name, {})
    low = {f: round(v, 2) for f, v in got.items() if f in clear and v <= 1.0 and f not in exempt}
    assert not low, f"unoccluded boxes whose outline is not on an edge: {low}"
    assert float(np.median(list(got.values()))) > MEDIAN_EDGE[name]


@pytest.mark.parametrize("name", sorted(VIDEOS))
def test_image_check_can_fail(name: str) -> None:
    rows = [r for r in load(name) if r["class"] == "cube" and float(r["visible"]) > 0]
    moved = [dict(r, cx=str(float(r["cx"]) - 25), cy=str(float(r["cy"]) + 25)) for r in rows]
    got = scores(name, moved)
    assert float(np.median(list(got.values()))) <= MEDIAN_EDGE[name]


def test_pillar_has_only_cube_rows() -> None:
    rows = load("visp-cube-pillar")
    assert {(r["object_id"], r["class"]) for r in rows} == {("1", "cube")}


def test_other_objects_handheld() -> None:
    """Mug and bottle rows: on cube keyframes, axis-aligned, inside the image, one a frame."""
    rows = load("visp-cube-handheld")
    cube_frames = {int(r["frame"]) for r in rows if r["class"] == "cube"}
    for cls, oid in OTHER_CLASSES.items():
        mine = [r for r in rows if r["class"] == cls]
        assert mine, f"no {cls} rows"
        frames = [int(r["frame"]) for r in mine]
        assert len(set(frames)) == len(frames), f"duplicate {cls} keyframe"
        assert set(frames) <= cube_frames, f"{cls} on a frame without a cube keyframe"
        for r in mine:
            f = int(r["frame"])
            assert r["object_id"] == str(oid)
            assert 0.0 < float(r["visible"]) <= 1.0 and r["occluded"] in ("0", "1")
            cx, cy, w, h, a = (float(r[k]) for k in ("cx", "cy", "w", "h", "angle"))
            assert a == 0.0, f"frame {f}: {cls} box not axis-aligned"
            assert w > 5 and h > 5, f"frame {f}: degenerate {cls} box"
            assert cx - w / 2 >= -0.5 and cx + w / 2 <= WIDTH - 0.5, f"frame {f}: {cls} u"
            assert cy - h / 2 >= -0.5 and cy + h / 2 <= HEIGHT - 0.5, f"frame {f}: {cls} v"
            pts = np.array([float(r[k]) for k in ("x1", "y1", "x2", "y2", "x3", "y3", "x4", "y4")])
            pts = pts.reshape(4, 2)
            assert np.allclose(pts.min(0), [cx - w / 2, cy - h / 2], atol=0.11)
            assert np.allclose(pts.max(0), [cx + w / 2, cy + h / 2], atol=0.11)
