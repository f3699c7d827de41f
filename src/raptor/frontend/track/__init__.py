"""Angled-box visual trackers (front-end, Sec. 3.2 of the MSL-RAPTOR paper).

A tracker follows one object from its previous box through new images and reports an **angled**
box ``[cx, cy, w, h, angle]`` (pixels, radians, angle from +u toward +v) with a score in [0, 1].

* :class:`BoxTracker` is the protocol every tracker follows: ``init(image, box)`` then
  ``update(image, prior=None) -> TrackResult`` once per frame.
* :class:`TrackPrior` is the back-end's predicted box ``z_hat (5,)`` and its innovation
  covariance ``S (5, 5)``. A tracker may search around it, but reports what it sees.
* Trackers are chosen by name from a registry: :func:`register_tracker`,
  :func:`make_tracker`, :func:`tracker_names`. Built in: ``flow`` (the default, weight-free,
  :mod:`raptor.frontend.track.flow`), the OpenCV trackers ``csrt``, ``kcf``, ``mil``,
  ``medianflow``, ``mosse`` and, given ONNX model paths, ``nano``, ``vit``, ``dasiamrpn``
  (:mod:`raptor.frontend.track.opencv`), each followed by the shared silhouette step
  (:mod:`raptor.frontend.track.silhouette`) so it gives angled boxes. Mask trackers such as
  SiamMask plug in through :mod:`raptor.frontend.track.mask`.

Images are ``(H, W, 3) uint8`` BGR (as ``cv2.imread`` gives) or ``(H, W) uint8`` grey.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar, cast, runtime_checkable

import numpy as np

from raptor.errors import InputError
from raptor.geometry import canonical_box

__all__ = [
    "DEFAULT_TRACKER",
    "BoxTracker",
    "TrackPrior",
    "TrackResult",
    "TrackerFactory",
    "as_angled_box",
    "make_tracker",
    "options_from_mapping",
    "register_tracker",
    "tracker_names",
]

#: Name of the default tracker.
DEFAULT_TRACKER = "flow"


@dataclass(frozen=True, eq=False)
class TrackPrior:
    """The back-end's prediction of the next box.

    Attributes:
        z_hat: ``(5,)`` predicted angled box [cx, cy, w, h, angle] (px, rad).
        S: ``(5, 5)`` its innovation covariance (px^2, rad^2).
    """

    z_hat: np.ndarray
    S: np.ndarray

    def __post_init__(self) -> None:
        z = np.asarray(self.z_hat, dtype=np.float64).reshape(5)
        s = np.asarray(self.S, dtype=np.float64).reshape(5, 5)
        object.__setattr__(self, "z_hat", z)
        object.__setattr__(self, "S", s)

    @property
    def centre_std_px(self) -> float:
        """1-sigma uncertainty of the box centre (px): sqrt of the larger centre variance."""
        return float(np.sqrt(max(self.S[0, 0], self.S[1, 1], 0.0)))


@dataclass(frozen=True, eq=False)
class TrackResult:
    """One tracker step.

    Attributes:
        box: ``(5,)`` angled box [cx, cy, w, h, angle] seen in the image (canonical form).
        score: confidence in [0, 1]; low when the object is lost (occluded, out of view, drift).
        mask: optional ``(H, W) bool`` silhouette in full-image coordinates, or None.
    """

    box: np.ndarray
    score: float
    mask: np.ndarray | None = None


@runtime_checkable
class BoxTracker(Protocol):
    """Protocol of a single-object angled-box tracker."""

    def init(self, image: np.ndarray, box: np.ndarray) -> None:
        """Start tracking in ``image`` from ``box``: axis-aligned ``(4,)`` [x0, y0, x1, y1]
        (inclusive px) or angled ``(5,)`` [cx, cy, w, h, angle]."""
        ...

    def update(self, image: np.ndarray, prior: TrackPrior | None = None) -> TrackResult:
        """Follow the object into ``image`` (the next frame)."""
        ...


def as_angled_box(box: np.ndarray | Any) -> np.ndarray:
    """A box given as axis-aligned ``(4,)`` xyxy (inclusive px) or angled ``(5,)`` -> ``(5,)``
    canonical angled box. An inclusive box [x0, y0, x1, y1] covers pixel squares, so its width
    is ``x1 - x0 + 1``."""
    b = np.asarray(box, dtype=np.float64).reshape(-1)
    if b.shape == (4,):
        x0, y0, x1, y1 = b
        w, h = x1 - x0 + 1.0, y1 - y0 + 1.0
        out = np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1), w, h, 0.0])
    elif b.shape == (5,):
        out = b.copy()
    else:
        raise InputError(f"a box has 4 (x0,y0,x1,y1) or 5 (cx,cy,w,h,angle) values, got {b.size}")
    if not np.all(np.isfinite(out)):
        raise InputError("box values must be finite")
    if out[2] <= 0 or out[3] <= 0:
        raise InputError(f"box width and height must be > 0, got w={out[2]:g}, h={out[3]:g}")
    return canonical_box(out)


_Options = TypeVar("_Options")


def _option_group(f: dataclasses.Field[Any]) -> type[Any] | None:
    """The dataclass type of an option group field (one whose default is a dataclass), else
    None."""
    if f.default_factory is not dataclasses.MISSING and dataclasses.is_dataclass(
            f.default_factory):
        return cast(type[Any], f.default_factory)
    if f.default is not dataclasses.MISSING and dataclasses.is_dataclass(f.default):
        return type(f.default)
    return None


def options_from_mapping(kind: type[_Options], options: Mapping[str, Any], what: str,
                         _path: str = "") -> _Options:
    """Build the (frozen) options dataclass ``kind`` from ``options`` (option name -> value).

    A field whose default is itself a dataclass is an option group: it takes a nested mapping of
    the group's options (built the same way) or an instance. Options not given keep their
    defaults. ``what`` names the options in errors (e.g. ``"flow tracker"``).

    Raises:
        InputError: an unknown option (named with its group, e.g. ``flow.bogus``), a group given
            as something else than a mapping, or a value the dataclass rejects.
    """
    fields = {f.name: f for f in dataclasses.fields(cast(Any, kind))}
    unknown = sorted(set(options) - set(fields))
    if unknown:
        raise InputError(f"unknown {what} options: {', '.join(_path + u for u in unknown)} "
                         f"(known: {', '.join(_path + k for k in fields)})")
    kw = dict(options)
    for name, value in options.items():
        group = _option_group(fields[name])
        if group is None:
            continue
        if isinstance(value, Mapping):
            kw[name] = options_from_mapping(group, value, what, f"{_path}{name}.")
        elif not isinstance(value, group):
            raise InputError(f"bad {what} options: {_path}{name} must be a mapping of options")
    try:
        return kind(**kw)
    except (TypeError, ValueError) as exc:
        where = f" ({_path[:-1]})" if _path else ""
        raise InputError(f"bad {what} options{where}: {exc}") from exc


#: A factory builds a tracker from a config mapping (keyword options of that tracker).
TrackerFactory = Callable[[Mapping[str, Any]], BoxTracker]

_REGISTRY: dict[str, TrackerFactory] = {}
_BUILTIN_MODULES = ("raptor.frontend.track.flow", "raptor.frontend.track.opencv")
_loaded = False


def register_tracker(name: str, factory: TrackerFactory) -> None:
    """Register ``factory`` under ``name`` (lower case); a later registration replaces it."""
    if not name or not name.replace("_", "").isalnum():
        raise ValueError(f"tracker names are alphanumeric, got {name!r}")
    _REGISTRY[name.lower()] = factory


def _load_builtins() -> None:
    global _loaded
    if not _loaded:
        _loaded = True
        for mod in _BUILTIN_MODULES:
            importlib.import_module(mod)


def tracker_names() -> list[str]:
    """Registered tracker names, sorted."""
    _load_builtins()
    return sorted(_REGISTRY)


def make_tracker(name: str = DEFAULT_TRACKER,
                 config: Mapping[str, Any] | None = None) -> BoxTracker:
    """Build the tracker registered as ``name`` with options ``config``.

    Raises:
        InputError: unknown name, bad options, or (learned trackers) missing model files.
    """
    _load_builtins()
    factory = _REGISTRY.get(name.lower())
    if factory is None:
        raise InputError(f"unknown tracker {name!r}; known: {', '.join(tracker_names())}")
    return factory(dict(config or {}))
