"""Options of the ``flow`` tracker (:class:`~raptor.frontend.track.flow.FlowTracker`): a few
small frozen dataclasses, one per step, grouped in :class:`FlowTrackerConfig`.

As a mapping (``make_tracker("flow", {...})``, ``LoopConfig.tracker_config``) every group is a
nested mapping of its own options, parsed by
:func:`~raptor.frontend.track.options_from_mapping`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from raptor.frontend.track import options_from_mapping
from raptor.frontend.track.silhouette import SilhouetteConfig

__all__ = [
    "AcceptConfig",
    "FlowConfig",
    "FlowTrackerConfig",
    "LimitsConfig",
    "ScoreConfig",
    "SearchConfig",
]


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


@dataclass(frozen=True)
class FlowConfig:
    """The optical-flow step (:func:`~raptor.frontend.track.flow.flow_step`) and the motion prior.

    Attributes:
        max_features: corners tracked per frame.
        side: the flow ROI is downscaled so its longer side is at most this (px).
        extent: the flow ROI extends this share of the box's larger side around it.
        win: Lucas-Kanade window (px, in the ROI).
        levels: pyramid levels beyond the base.
        fb_max_px: forward-backward error bound (ROI px).
        ransac_px: RANSAC reprojection threshold (full-image px).
        min_points: fewer tracked points or inliers than this and the flow step fails.
        motion_prior: start the flow search at the position predicted by the object's image
            velocity (constant velocity from the last confident frames), for fast image motion,
            and try that position when the flow's silhouette is rejected.
        velocity_gain: smoothing gain of that velocity (1 = last displacement only).
        side_gate: a side of the silhouette box may grow beyond the propagated box (within
            ``limits.max_side_growth``) only in proportion to how much of a band around that
            side changed otherwise than the object's motion
            (:mod:`~raptor.frontend.track.side_gate`); only for objects with a surface texture
            (``SilhouetteConfig.texture_min``).
        change_band: the band reaches this share of the box's larger side inside and outside
            each side.
        change_dn: a pixel changed where the new frame and the previous one moved by the fit
            differ by more than this (grey DN).
        change_full: a changed share of at least this gives the full growth limit.
    """

    max_features: int = 40
    side: int = 128
    extent: float = 1.0
    win: int = 15
    levels: int = 3
    fb_max_px: float = 1.0
    ransac_px: float = 2.0
    min_points: int = 4
    motion_prior: bool = True
    velocity_gain: float = 0.6
    side_gate: bool = True
    change_band: float = 0.08
    change_dn: float = 12.0
    change_full: float = 0.1

    def __post_init__(self) -> None:
        _require(self.max_features >= 1, "max_features must be >= 1")
        _require(self.side >= 16, "side must be >= 16")
        _require(self.extent >= 0, "extent must be >= 0")
        _require(self.win >= 3, "win must be >= 3")
        _require(self.levels >= 0, "levels must be >= 0")
        _require(self.fb_max_px > 0, "fb_max_px must be > 0")
        _require(self.ransac_px > 0, "ransac_px must be > 0")
        _require(self.min_points >= 2, "min_points must be >= 2")
        _require(0.0 <= self.velocity_gain <= 1.0, "velocity_gain must be in [0, 1]")
        _require(self.change_band > 0, "change_band must be > 0")
        _require(self.change_dn >= 0, "change_dn must be >= 0")
        _require(self.change_full > 0, "change_full must be > 0")


@dataclass(frozen=True)
class LimitsConfig:
    """Per-frame limits on the box's change.

    Attributes:
        max_scale_step: the flow's scale change per frame is clipped to ``1 +- this``.
        max_turn_step: the flow's rotation per frame is clipped to ``+- this`` (rad).
        max_side_growth, max_side_growth_px: per-side growth limit (both 0 disable it). Each
            side of an accepted silhouette box may lie at most ``max_side_growth_px +
            max_side_growth x`` the larger side of the flow-propagated box outside that box's
            side; a side beyond it is put back at the limit (the other sides are kept). The
            flow's similarity carries real motion and scale change; a side that jumps out alone
            is the silhouette taking in background of the object's colours (a dark pillar beside
            a dark body), which a min-area rectangle follows to its outermost pixel. It bounds
            the jump per frame; a neighbour of the object's colours that stays is still taken in
            over a few frames (the limit is relative to the previous box).
    """

    max_scale_step: float = 0.15
    max_turn_step: float = 0.15
    max_side_growth: float = 0.04
    max_side_growth_px: float = 1.5

    def __post_init__(self) -> None:
        for name in ("max_scale_step", "max_turn_step", "max_side_growth", "max_side_growth_px"):
            _require(getattr(self, name) >= 0, f"{name} must be >= 0")


@dataclass(frozen=True)
class AcceptConfig:
    """The tracking acceptance test of a silhouette box
    (:func:`~raptor.frontend.track.flow.accepts`).

    Attributes:
        max_area_ratio: silhouette box area / propagated box area outside
            ``[1 / max_area_ratio, max_area_ratio]`` rejects the silhouette box.
        max_ref_ratio: a silhouette box larger than this times the object's slowly updated
            reference area is rejected (drift into the background).
        max_centre_shift: silhouette centre farther than this share of the box's larger side from
            the propagated centre rejects it.
    """

    max_area_ratio: float = 1.4
    max_ref_ratio: float = 1.6
    max_centre_shift: float = 0.35

    def __post_init__(self) -> None:
        _require(self.max_area_ratio > 1.0, "max_area_ratio must be > 1")
        _require(self.max_ref_ratio > 0, "max_ref_ratio must be > 0")
        _require(self.max_centre_shift > 0, "max_centre_shift must be > 0")


@dataclass(frozen=True)
class SearchConfig:
    """Loss and re-acquisition.

    Attributes:
        lost_score: below this score the frame counts as lost (and nothing is learned from it).
        lost_after: frames lost in a row before searching.
        global_search: when searching and the local search finds nothing of the object's size,
            search the whole image (downscaled to ``global_side``) for colour blobs of that size.
        global_side: longer side of the downscaled image of the whole-image search (px).
        reacquire_similarity: a candidate of the whole-image search is taken only if its
            silhouette's Bhattacharyya coefficient with the object's colour histogram is at
            least this (far from the last box, similar-looking background is likelier than the
            object).
    """

    lost_score: float = 0.3
    lost_after: int = 2
    global_search: bool = True
    global_side: int = 320
    reacquire_similarity: float = 0.5

    def __post_init__(self) -> None:
        _require(0.0 <= self.lost_score <= 1.0, "lost_score must be in [0, 1]")
        _require(self.lost_after >= 1, "lost_after must be >= 1")
        _require(self.global_side >= 16, "global_side must be >= 16")
        _require(0.0 <= self.reacquire_similarity <= 1.0,
                 "reacquire_similarity must be in [0, 1]")


@dataclass(frozen=True)
class ScoreConfig:
    """The score (:meth:`~raptor.frontend.track.flow.FlowTracker._score`).

    Attributes:
        border_px: a box corner within this of the image border halves the score.
        reject_decay: each further frame in a row without an accepted silhouette multiplies the
            colour term by this (the object is not seen: the score falls and a search starts).
        min_similarity, similarity_span: the colour term is multiplied by ``(BC -
            min_similarity) / similarity_span`` clipped to [0, 1], BC being the Bhattacharyya
            coefficient of the silhouette's colour histogram and the object's (a blob of the
            object's size but not its colours, e.g. a dark background patch, scores low).
        max_init_ring_share: when more than this share of a ring around the first box has the
            object's colours (:func:`~raptor.frontend.track.silhouette.ring_foreground_share`),
            the first box shows no distinct object (e.g. it is hidden behind a wall at init):
            the tracker follows the box but scores 0, so a detector can take over.
    """

    border_px: float = 2.0
    reject_decay: float = 0.7
    min_similarity: float = 0.0
    similarity_span: float = 0.1
    max_init_ring_share: float = 0.2

    def __post_init__(self) -> None:
        _require(self.border_px >= 0, "border_px must be >= 0")
        _require(0.0 <= self.reject_decay <= 1.0, "reject_decay must be in [0, 1]")
        _require(0.0 <= self.min_similarity <= 1.0, "min_similarity must be in [0, 1]")
        _require(self.similarity_span >= 0, "similarity_span must be >= 0")
        _require(0.0 <= self.max_init_ring_share <= 1.0, "max_init_ring_share must be in [0, 1]")


@dataclass(frozen=True)
class FlowTrackerConfig:
    """Options of :class:`FlowTracker`, in groups (each a frozen dataclass with defaults).

    As a mapping (``make_tracker("flow", {...})``, ``tracker_config``) every group is a nested
    mapping of its own options, e.g. ``{"flow": {"motion_prior": False}, "limits":
    {"max_side_growth": 0.0}}``; options not given keep their defaults.

    Attributes:
        flow: the optical-flow step and the motion prior.
        limits: per-frame limits on the box's change (flow scale / turn, side growth).
        accept: the tracking acceptance test of a silhouette box.
        search: loss and re-acquisition.
        score: the score.
        silhouette: the silhouette step's options.
    """

    flow: FlowConfig = field(default_factory=FlowConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    accept: AcceptConfig = field(default_factory=AcceptConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    score: ScoreConfig = field(default_factory=ScoreConfig)
    silhouette: SilhouetteConfig = field(default_factory=SilhouetteConfig)

    @classmethod
    def from_mapping(cls, config: Mapping[str, Any]) -> FlowTrackerConfig:
        """Build from a mapping of groups, each a nested mapping of options (or an instance).

        Raises:
            InputError: an unknown group or option, or a bad value.
        """
        return options_from_mapping(cls, config, "flow tracker")
