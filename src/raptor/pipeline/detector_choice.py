"""Which detector the image loop runs: a named or model-file detector, the oracle of a rendered
sequence, or ``auto`` (the shipped model when it finds the rendered objects, else the oracle).

:func:`choose_detector` returns a :class:`DetectorChoice` whose ``fallback`` says when and why
the oracle stands in for the requested model, so a front-end can announce it loudly.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from raptor.errors import InputError
from raptor.frontend.detect import Detector, DetectorConfig, default_model_path, make_detector
from raptor.pipeline.oracle import ORACLE_NAME, oracle_detector, probe_detector

#: ``auto`` keeps the shipped model when it finds at least this share of the probed objects.
AUTO_MIN_RECALL = 0.5


@dataclass(frozen=True)
class DetectorChoice:
    """The detector to run and what it is.

    Attributes:
        detector: the detector.
        description: one line naming it (and, for ``auto``, what the probe found).
        fallback: why the oracle (ground-truth boxes) stands in for the requested model, or
            None when it does not: detection quality is then not being measured.
    """

    detector: Detector
    description: str
    fallback: str | None = None


def rendered_root(source: str | Path, sequence_root: Path | None) -> Path | None:
    """The rendered sequence a source belongs to (the folder holding gt_boxes.csv): the
    sequence itself, or the parent of an ``images/`` folder given directly; else None."""
    if sequence_root is not None:
        return sequence_root
    parent = Path(source).parent
    return parent if (parent / "gt_boxes.csv").is_file() else None


def choose_detector(spec: str, root: Path | None) -> DetectorChoice:
    """The detector ``spec`` names: ``oracle`` (``root``'s gt_boxes.csv), ``default`` (the
    shipped model), ``auto`` or a registry name / model path (:func:`make_detector`).

    ``auto`` and ``default`` fall back to the oracle of a rendered ``root`` when the shipped
    model is not installed; ``auto`` also when a probe (:func:`probe_detector`) finds fewer than
    :data:`AUTO_MIN_RECALL` of the rendered objects.

    Raises:
        InputError: ``oracle`` without a rendered sequence, or ``auto`` without the shipped
            model and without a rendered sequence to fall back on.
    """
    if spec == ORACLE_NAME:
        if root is None:
            raise InputError("--detector oracle needs a rendered sequence directory")
        return DetectorChoice(oracle_detector(root),
                              f"ORACLE (ground-truth boxes from {root}/gt_boxes.csv)")
    rendered = root is not None and (root / "gt_boxes.csv").is_file()
    if spec in ("default", "auto") and not default_model_path().is_file():
        if rendered:
            assert root is not None
            return _fallback(root, f"the default detector model ({default_model_path()}) is "
                                   "not installed")
        if spec == "auto":
            raise InputError("--detector auto: the default model is not installed and the "
                             "input is not a rendered sequence")
    if spec != "auto":
        return DetectorChoice(make_detector(spec, DetectorConfig()), spec)
    det = make_detector("default", DetectorConfig())
    if not rendered:
        return DetectorChoice(det, "default (auto)")
    assert root is not None
    probe = probe_detector(det, root)
    text = f"finds {probe.found} of {probe.frames} fully visible objects (IoU >= {probe.iou:g})"
    if probe.frames and probe.recall >= AUTO_MIN_RECALL:
        return DetectorChoice(det, f"default model (auto: {text})")
    return _fallback(root, f"the default detector model {text}")


def _fallback(root: Path, why: str) -> DetectorChoice:
    return DetectorChoice(oracle_detector(root), f"ORACLE fallback ({why})", fallback=why)
