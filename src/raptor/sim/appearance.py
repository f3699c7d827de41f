"""Camera-side appearance of rendered images: lighting changes, lens blur, sensor noise.

These act on the rendered colour image only (appearance, not geometry): masks, visibility and
gt_boxes.csv do not change with them.

* :class:`LightingChanges` (``RenderConfig.lighting_change = S``): on top of the scene's smooth
  brightness drift of amplitude S (:func:`raptor.sim.scene.build_scene`'s gains), *exposure
  jumps* (a light switched on or off: the brightness steps by up to +-S and the camera's
  auto-exposure brings it back over 0.3-1 s; about one every 4 s) and a *moving light
  gradient* (the image brighter on one side than the other by up to S, its direction and
  strength drifting over seconds, as when a lamp or the sun through a window moves relative to
  the camera).
* :func:`apply_camera` applies them with a Gaussian lens blur (``lens_blur`` sigma, px) and the
  sensor's read and shot noise, in that order, and quantises to 8 bits.

Deterministic for the seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["LightingChanges", "apply_camera", "lighting_changes"]


@dataclass(frozen=True)
class LightingChanges:
    """Per-frame lighting changes of a sequence.

    Attributes:
        jump_gain: (m,) brightness multiplier of the exposure jumps.
        gradient: (m, 2) the light gradient's relative change across the image along u and v
            (the gain is ``1 + gx (u / W - 0.5) + gy (v / H - 0.5)``).
    """

    jump_gain: np.ndarray
    gradient: np.ndarray


def lighting_changes(timestamps: np.ndarray, strength: float, seed: int) -> LightingChanges:
    """The exposure jumps and light gradient of strength ``strength`` over ``timestamps`` (s)."""
    rng = np.random.default_rng([int(seed), 31337])
    t = np.asarray(timestamps, float) - float(timestamps[0])
    m = len(t)
    duration = float(t[-1]) if m else 0.0
    jump = np.ones(m)
    n_jumps = int(rng.poisson(max(duration, 1.0) / 4.0))
    for _ in range(n_jumps):
        t0 = rng.uniform(0.0, max(duration, 1e-6))
        amp = rng.uniform(0.4, 1.0) * strength * rng.choice([-1.0, 1.0])
        tau = rng.uniform(0.3, 1.0)
        after = t >= t0
        jump[after] *= 1.0 + amp * np.exp(-(t[after] - t0) / tau)
    freq = rng.uniform(0.03, 0.15, 2)
    phase = rng.uniform(0, 2 * np.pi, 2)
    amp = strength * rng.uniform(0.5, 1.0, 2)
    gradient = amp[None] * np.sin(2 * np.pi * freq[None] * t[:, None] + phase[None])
    return LightingChanges(np.clip(jump, 0.2, 3.0).astype(np.float32),
                           gradient.astype(np.float32))


def apply_camera(
    image: np.ndarray,
    gain: np.ndarray | None,
    lighting: LightingChanges | None,
    frame: int,
    lens_blur: float,
    noise_std: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """(H, W, 3) uint8 or float32 RGB -> uint8: lens blur, lighting (the scene's RGB ``gain``,
    then frame ``frame`` of ``lighting``), read + shot noise (as
    :class:`raptor.sim.renderer.FrameRenderer`: std ``noise_std + sqrt(noise_std value / 16)``).
    """
    f: np.ndarray = image.astype(np.float32)
    if lens_blur > 0:
        f = cv2.GaussianBlur(f, (0, 0), sigmaX=float(lens_blur), borderType=cv2.BORDER_REFLECT)
    if gain is not None:
        f *= np.asarray(gain, np.float32)[None, None, :]
    if lighting is not None:
        h, w = f.shape[:2]
        gx, gy = (float(x) for x in lighting.gradient[frame])
        u = (np.arange(w, dtype=np.float32) + 0.5) / w - 0.5
        v = (np.arange(h, dtype=np.float32) + 0.5) / h - 0.5
        field = float(lighting.jump_gain[frame]) * (1.0 + gx * u[None, :] + gy * v[:, None])
        f *= np.clip(field, 0.05, None)[..., None]
    if noise_std > 0:
        shot = np.sqrt(np.clip(f, 0, None) * (noise_std / 16.0))
        f += rng.standard_normal(f.shape, dtype=np.float32) * (noise_std + shot)
    return np.clip(f + 0.5, 0, 255).astype(np.uint8)
