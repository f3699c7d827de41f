"""The Ultralytics adapter is optional: without the package its error names the extra."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from raptor.errors import MissingExtraError
from raptor.frontend.detect import make_detector


@pytest.mark.skipif(importlib.util.find_spec("ultralytics") is not None,
                    reason="ultralytics is installed")
def test_pt_model_without_ultralytics_names_the_extra(tmp_path: Path) -> None:
    model = tmp_path / "yolo11n.pt"
    model.write_bytes(b"not really a model")
    with pytest.raises(MissingExtraError, match=r"raptor-tracker\[ultralytics\]") as info:
        make_detector(model)
    assert info.value.extra == "ultralytics"
