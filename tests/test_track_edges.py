"""The silhouette's outline at half coverage (raptor.frontend.track.silhouette, step 4).

Images here are drawn at 8x and area-averaged (exact pixel coverage, like a renderer's
antialiasing or a sensor's pixel integration), then blurred a little (optics), so an object's
outline is spread over 1-2 px and its true min-area box is known exactly.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from raptor.frontend.track.silhouette import (
    ColourModel,
    SilhouetteConfig,
    coverage_alpha,
    extract_silhouette,
    half_coverage_outline,
)
from raptor.geometry import box_corners, box_residual

SS = 8  # supersampling


def _draw(box: np.ndarray, size: tuple[int, int], seed: int, blur: float = 0.7) -> np.ndarray:
    """A two-colour object (dark body, red stripe) filling angled ``box`` over a smooth green
    textured background, area-averaged from 8x and Gaussian-blurred (``blur`` px)."""
    w, h = size
    rng = np.random.default_rng(seed)
    noise = rng.uniform(-1, 1, size=(h // 10 + 2, w // 10 + 2)).astype(np.float32)
    tex = cv2.resize(noise, (w * SS, h * SS), interpolation=cv2.INTER_CUBIC)
    big = np.empty((h * SS, w * SS, 3), np.float32)
    big[..., 0], big[..., 1], big[..., 2] = 60 + 8 * tex, 120 + 12 * tex, 70 + 8 * tex
    b = box.copy()
    b[:2] = (b[:2] + 0.5) * SS - 0.5
    b[2:4] *= SS
    pts = np.round(box_corners(b) * 16).astype(np.int32)
    cv2.fillConvexPoly(big, pts, (30, 25, 35), lineType=cv2.LINE_8, shift=4)
    stripe = b.copy()
    stripe[3] *= 0.3
    cv2.fillConvexPoly(big, np.round(box_corners(stripe) * 16).astype(np.int32), (40, 40, 200),
                       lineType=cv2.LINE_8, shift=4)
    img = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA)
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    img += rng.normal(0, 1.5, img.shape).astype(np.float32)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def test_coverage_of_a_blended_edge_and_its_half_coverage_crossing() -> None:
    # a vertical edge at u = 20.3 (object left of it); pixel j covers [j - 0.5, j + 0.5)
    h, w = 9, 40
    edge = 20.3
    j = np.arange(w, dtype=np.float64)
    cover = np.clip(edge - (j - 0.5), 0.0, 1.0)
    F, B = np.array([30.0, 25.0, 35.0]), np.array([60.0, 120.0, 70.0])
    row = cover[:, None] * F + (1 - cover[:, None]) * B
    img = np.round(np.broadcast_to(row, (h, w, 3))).astype(np.uint8)
    mask = np.zeros((h, w), np.uint8)
    mask[:, :22] = 1                             # classified mask one pixel too wide
    a = coverage_alpha(img, mask)
    assert np.allclose(a[4, 17:24], cover[17:24], atol=0.03)
    pts = half_coverage_outline(a)
    right = pts[(pts[:, 0] > 10) & (pts[:, 1] >= 0) & (pts[:, 1] <= h - 1)]
    assert len(right) == h
    # alpha crosses 0.5 at the edge: pixel 20 (coverage 0.8) to 21 (0): 20 + 0.3 / 0.8
    assert np.allclose(right[:, 0], 20.0 + 0.3 / 0.8, atol=0.05)


def test_halo_beyond_the_background_gets_no_coverage() -> None:
    # a sharpening / compression halo: brighter than the background, on the far side from F
    img = np.zeros((7, 20, 3), np.uint8)
    img[:] = (60, 120, 70)
    img[:, :10] = (30, 25, 35)
    img[:, 10] = (75, 140, 85)
    mask = np.zeros((7, 20), np.uint8)
    mask[:, :11] = 1
    a = coverage_alpha(img, mask)
    assert np.all(a[:, 10] == 0.0)
    assert np.all(a[:, 9] == 1.0)


def _box_error(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    r = box_residual(found, truth)
    return np.abs(r[2:4])


def test_silhouette_box_of_a_blurred_object_is_its_outline() -> None:
    """The classified mask of a blurred outline is about one pixel too large all round (its
    blended colours are in the object's histogram); the half-coverage outline is not."""
    errs_on, errs_off, sizes_off = [], [], []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        truth = np.array([80 + rng.uniform(-3, 3), 60 + rng.uniform(-3, 3),
                          rng.uniform(24, 34), rng.uniform(14, 20), rng.uniform(-0.5, 0.5)])
        img = _draw(truth, (160, 120), seed)
        for refine, errs in ((True, errs_on), (False, errs_off)):
            cfg = SilhouetteConfig(edge_refine=refine)
            model = ColourModel.from_image(img, truth, cfg)
            sil = extract_silhouette(img, truth, model)
            assert sil is not None and sil.box is not None
            errs.append(_box_error(sil.box, truth))
            if not refine:
                sizes_off.append(box_residual(sil.box, truth)[2:4])
    on, off = np.array(errs_on), np.array(errs_off)
    assert np.median(on) < 0.4, on                      # within a fraction of a pixel
    assert np.median(np.array(sizes_off)) > 0.8         # the classified mask: ~1 px per side
    assert np.median(on) < 0.5 * np.median(off)


def test_refinement_drops_background_specks_beside_the_mask() -> None:
    from raptor.frontend.track.silhouette import Roi, _refine_outline

    img = np.zeros((30, 40, 3), np.uint8)
    img[:] = (60, 120, 70)
    img[10:20, 10:25] = (30, 25, 35)
    img[14, 27] = (30, 25, 35)          # a dark speck 2 px right of the object, in the band
    mask = np.zeros((30, 40), np.uint8)
    mask[10:20, 10:25] = 1
    box, refined = _refine_outline(img, mask, Roi(0, 0, 40, 30, 1.0), SilhouetteConfig())
    assert refined[14, 27] == 0
    assert np.array_equal(refined, mask)
    assert np.allclose(box_residual(box, np.array([17.0, 14.5, 15.0, 10.0, 0.0])), 0, atol=1e-3)


def test_compiled_coverage_matches_the_numpy_reference(monkeypatch: pytest.MonkeyPatch) -> None:
    from raptor.frontend.track import silhouette as S

    if S._alpha_kernel_compiled() is None:
        pytest.skip("numba is not available")
    rng = np.random.default_rng(5)
    img = np.full((60, 70, 3), (90, 120, 80), np.float64)
    cv2.ellipse(img, (35, 30), (18, 9), 20, 0, 360, (30, 30, 170), -1)
    cv2.line(img, (12, 45), (58, 47), (10, 10, 10), 1)  # a thin dark part
    img = cv2.GaussianBlur(img, (0, 0), 0.8) + rng.normal(0, 2, img.shape)
    crop = np.clip(img, 0, 255).astype(np.uint8)
    mask = np.zeros((60, 70), np.uint8)
    cv2.ellipse(mask, (35, 30), (19, 10), 20, 0, 360, 1, -1)
    cv2.line(mask, (12, 45), (58, 47), 1, 2)
    compiled = S.coverage_alpha(crop, mask)
    monkeypatch.setattr(S, "_alpha_kernel_compiled", lambda: None)
    reference = S.coverage_alpha(crop, mask)
    np.testing.assert_allclose(compiled, reference, atol=1e-4)
    assert np.any((reference > 0.05) & (reference < 0.95))  # the band has blended pixels


def test_area_resize_is_close_to_inter_area() -> None:
    from raptor.frontend.track.silhouette import area_resize

    rng = np.random.default_rng(1)
    img = cv2.GaussianBlur(rng.integers(0, 256, (301, 333, 3)).astype(np.uint8), (0, 0), 3)
    for size in ((128, 116), (200, 181), (64, 58)):
        ref = cv2.resize(img, size, interpolation=cv2.INTER_AREA).astype(float)
        out = area_resize(img, size)
        assert out.shape == ref.shape
        assert float(np.mean(np.abs(out.astype(float) - ref))) < 2.0  # of 0-255 DN
