"""Photographs for rendered scenes: scikit-image's bundled photos or a user's image folder.

:func:`load_photos` gives the photos of a source: ``"skimage"`` (the real photographs that
scikit-image ships inside its wheel, read straight from the installed package's data folder:
nothing is downloaded) or a folder of the user's images (.png, .jpg, .jpeg, .bmp, .tif, .tiff,
.webp; sorted by name). The texture builders turn them into scene textures: a wall with posters
and pictures (:func:`poster_wall`), a seamless floor (:func:`seamless_tile`) and an atlas of photo
crops for distractor objects (:func:`photo_atlas`). Everything is deterministic for the rng.
"""

from __future__ import annotations

import functools
import importlib.util
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from raptor.errors import InputError, MissingExtraError

__all__ = [
    "BUNDLED_PHOTOS",
    "GROUND_PHOTOS",
    "IMAGE_SUFFIXES",
    "SKIMAGE",
    "PhotoSet",
    "load_photos",
    "photo_atlas",
    "photo_crop",
    "poster_wall",
    "seamless_tile",
    "skimage_data_dir",
]

#: The source name of scikit-image's bundled photos.
SKIMAGE = "skimage"

#: The photographs of ``skimage.data`` that are files inside the scikit-image wheel (scenes,
#: people, animals, objects, surfaces and printed text; microscopy, astronomy and synthetic
#: images are left out).
BUNDLED_PHOTOS: tuple[str, ...] = (
    "astronaut.png", "brick.png", "camera.png", "chelsea.png", "coffee.png", "coins.png",
    "grass.png", "gravel.png", "motorcycle_left.png", "motorcycle_right.png", "page.png",
    "rocket.jpg", "text.png",
)
#: Bundled photos of surfaces, used for floors.
GROUND_PHOTOS: tuple[str, ...] = ("brick.png", "gravel.png", "grass.png")

#: File suffixes read from a user's folder.
IMAGE_SUFFIXES: tuple[str, ...] = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")

_MAX_SIDE = 512


@dataclass(frozen=True)
class PhotoSet:
    """Photos of one source.

    Attributes:
        images: (h, w, 3) uint8 RGB photos, longest side at most 512 px.
        grey: per photo, whether it was a greyscale image (tinted when used).
        ground: indices of the photos used for floors (all of them for a user's folder).
        source: ``"skimage"`` or the folder.
    """

    images: tuple[np.ndarray, ...]
    grey: tuple[bool, ...]
    ground: tuple[int, ...]
    source: str


def skimage_data_dir() -> Path:
    """The data folder inside the installed scikit-image package (not imported)."""
    spec = importlib.util.find_spec("skimage")
    if spec is None or spec.origin is None:
        raise MissingExtraError("scikit-image", "render", "photographic backgrounds; or give "
                                "--backgrounds DIR with your own images")
    return Path(spec.origin).parent / "data"


def _read(path: Path) -> tuple[np.ndarray, bool] | None:
    """An image file as (RGB uint8 with longest side <= 512, was greyscale); None if unreadable."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            grey = im.mode in ("1", "L", "I", "I;16", "F", "LA")
            rgb: np.ndarray = np.asarray(im.convert("RGB"), np.uint8)
    except (OSError, UnidentifiedImageError, ValueError):
        return None
    h, w = rgb.shape[:2]
    if min(h, w) < 8:
        return None
    s = _MAX_SIDE / max(h, w)
    if s < 1.0:
        rgb = cv2.resize(rgb, (max(8, round(w * s)), max(8, round(h * s))),
                         interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(rgb), grey


@functools.lru_cache(maxsize=4)
def load_photos(source: str) -> PhotoSet:
    """The photos of ``source``: ``"skimage"`` or an image folder (raises :class:`InputError`
    naming the folder when it is missing, not a folder, or holds no readable image)."""
    if source == SKIMAGE:
        folder = skimage_data_dir()
        files = [folder / name for name in BUNDLED_PHOTOS]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise InputError(f"scikit-image's bundled photos are missing: {', '.join(missing)}",
                             folder)
    else:
        folder = Path(source)
        if not folder.exists():
            raise InputError("background image folder not found (--backgrounds)", folder)
        if not folder.is_dir():
            raise InputError("--backgrounds expects a folder of images (or 'skimage')", folder)
        files = sorted(f for f in folder.iterdir()
                       if f.is_file() and f.suffix.lower() in IMAGE_SUFFIXES)
    images, grey, names = [], [], []
    for f in files:
        got = _read(f)
        if got is not None:
            images.append(got[0])
            grey.append(got[1])
            names.append(f.name)
    if not images:
        raise InputError("no readable image in the background folder (--backgrounds; "
                         f"looked for {', '.join(IMAGE_SUFFIXES)})", folder)
    ground = tuple(i for i, n in enumerate(names) if n in GROUND_PHOTOS) if source == SKIMAGE \
        else tuple(range(len(images)))
    return PhotoSet(tuple(images), tuple(grey), ground or tuple(range(len(images))), str(source))


def _tint(rng: np.random.Generator, img: np.ndarray, grey: bool) -> np.ndarray:
    """A colour cast for greyscale photos, a slight brightness/colour change for colour ones."""
    f = img.astype(np.float32)
    if grey:
        f *= rng.uniform(0.55, 1.0, 3).astype(np.float32)[None, None]
    else:
        f *= (rng.uniform(0.8, 1.1) * rng.uniform(0.93, 1.07, 3)).astype(np.float32)[None, None]
    return np.clip(f, 0, 255).astype(np.uint8)


def photo_crop(rng: np.random.Generator, photos: PhotoSet, width: int, height: int,
               index: int | None = None) -> np.ndarray:
    """A (height, width, 3) random crop of a random photo (or photo ``index``), scaled to fit,
    maybe mirrored, tinted."""
    i = int(rng.integers(0, len(photos.images))) if index is None else index
    img = photos.images[i]
    h, w = img.shape[:2]
    aspect = width / height
    # the largest crop of the target aspect, then a random share of it (60-100 %)
    ch = min(h, w / aspect) * rng.uniform(0.6, 1.0)
    cw = ch * aspect
    y0 = rng.uniform(0, h - ch)
    x0 = rng.uniform(0, w - cw)
    crop = img[int(y0):int(y0 + ch), int(x0):int(x0 + cw)]
    if rng.random() < 0.5:
        crop = crop[:, ::-1]
    out = cv2.resize(np.ascontiguousarray(crop), (width, height), interpolation=cv2.INTER_AREA)
    return _tint(rng, out, photos.grey[i])


def poster_wall(rng: np.random.Generator, photos: PhotoSet, base: np.ndarray, width: int,
                height: int, coverage: float = 0.6) -> np.ndarray:
    """A wall texture (height, width, 3): the (tiled) ``base`` texture with framed photo crops
    (posters, pictures, murals) of random sizes pasted on until about ``coverage`` of it is
    covered."""
    reps = (int(np.ceil(height / base.shape[0])), int(np.ceil(width / base.shape[1])), 1)
    wall = np.tile(base, reps)[:height, :width].copy()
    covered = np.zeros((height, width), bool)
    for _ in range(60):
        if covered.mean() >= coverage:
            break
        ph = int(height * rng.uniform(0.2, 0.75))
        pw = int(np.clip(ph * rng.uniform(0.6, 1.8), 8, width))
        y = int(rng.integers(0, max(1, height - ph)))
        x = int(rng.integers(0, max(1, width - pw)))
        frame = int(rng.integers(0, max(2, ph // 30)))
        poster = photo_crop(rng, photos, pw, ph)
        if frame > 0:
            # a neutral frame: black, white, grey or wood-brown
            colour = (rng.uniform(0.05, 0.95) * np.array([1.0, 1.0, 1.0]) if rng.random() < 0.7
                      else rng.uniform(0.3, 0.7) * np.array([0.55, 0.35, 0.18]) * 1.6)
            poster[:frame] = poster[-frame:] = poster[:, :frame] = poster[:, -frame:] = \
                np.clip(colour * 255, 0, 255).astype(np.uint8)
        wall[y:y + ph, x:x + pw] = poster
        covered[y:y + ph, x:x + pw] = True
    return wall


def seamless_tile(rng: np.random.Generator, photos: PhotoSet, size: int = 512) -> np.ndarray:
    """A (2 size, 2 size, 3) floor texture that tiles without seams: a crop of a ground photo
    and its mirror images."""
    i = int(photos.ground[int(rng.integers(0, len(photos.ground)))])
    tile = photo_crop(rng, photos, size, size, index=i)
    top = np.concatenate([tile, tile[:, ::-1]], axis=1)
    return np.ascontiguousarray(np.concatenate([top, top[::-1]], axis=0))


def photo_atlas(rng: np.random.Generator, photos: PhotoSet, cells: int = 4, cell_px: int = 256
                ) -> np.ndarray:
    """A (cells cell_px, cells cell_px, 3) atlas of ``cells x cells`` photo crops (one texture,
    so every distractor is drawn in one call); cell (i, j) spans rows i and columns j."""
    atlas = np.zeros((cells * cell_px, cells * cell_px, 3), np.uint8)
    order = rng.permutation(max(cells * cells, len(photos.images))) % len(photos.images)
    for k in range(cells * cells):
        i, j = divmod(k, cells)
        atlas[i * cell_px:(i + 1) * cell_px, j * cell_px:(j + 1) * cell_px] = photo_crop(
            rng, photos, cell_px, cell_px, index=int(order[k]))
    return atlas
