"""ONNX YOLO decoding end to end: small ONNX graphs in each output layout, run by onnxruntime."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from onnx import TensorProto, helper, numpy_helper, save

from raptor.errors import InputError
from raptor.frontend.detect import (
    Detection,
    DetectorConfig,
    default_class_map,
    default_model_path,
    make_detector,
    map_class_name,
    register_detector,
    registered_detectors,
)
from raptor.frontend.detect.yolo_onnx import (
    YoloOnnxDetector,
    parse_names,
    read_names_file,
    resolve_layout,
)


def make_model(
    path: Path,
    output: np.ndarray,
    input_hw: tuple[int, int] | None = (320, 320),
    metadata: dict[str, str] | None = None,
    red_mask: np.ndarray | None = None,
) -> Path:
    """An ONNX model whose output is ``output`` (+ ``red_mask`` x max of the input's channel 0,
    i.e. the red channel after raptor's BGR->RGB swap). ``input_hw=None`` -> dynamic H, W."""
    dims: list[int | str] = [1, 3, *(input_hw or ("H", "W"))]
    inp = helper.make_tensor_value_info("images", TensorProto.FLOAT, dims)
    out = helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(output.shape))
    mask = red_mask if red_mask is not None else np.zeros_like(output)
    inits = [
        numpy_helper.from_array(output.astype(np.float32), "const"),
        numpy_helper.from_array(mask.astype(np.float32), "mask"),
        numpy_helper.from_array(np.array([0], np.int64), "c0"),
        numpy_helper.from_array(np.array([1], np.int64), "c1"),
    ]
    nodes = [
        helper.make_node("Slice", ["images", "c0", "c1", "c1"], ["red"]),
        helper.make_node("ReduceMax", ["red"], ["rmax"], axes=[1, 2, 3], keepdims=0),
        helper.make_node("Mul", ["mask", "rmax"], ["scaled"]),
        helper.make_node("Add", ["const", "scaled"], ["output0"]),
    ]
    graph = helper.make_graph(nodes, "yolo_stub", [inp], [out], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for k, v in (metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = k, v
    save(model, str(path))
    return path


COCO3 = "{0: 'cup', 1: 'airplane', 2: 'bottle'}"
# rows in network-input px (320 x 320 letterbox of a 640 x 480 image: scale 0.5, pad top 40)
V8_ROWS = np.array([
    # cx,   cy,  w,   h,  cup, airplane, bottle
    [60.0, 90.0, 40.0, 60.0, 0.90, 0.0, 0.1],   # cup -> mug: kept
    [62.0, 92.0, 40.0, 60.0, 0.80, 0.0, 0.0],   # overlaps the first, same class: suppressed
    [62.0, 92.0, 40.0, 60.0, 0.0, 0.0, 0.70],   # same place, bottle: kept (class-aware NMS)
    [200.0, 150.0, 30.0, 30.0, 0.0, 0.95, 0.0],  # airplane: unmapped, dropped
    [250.0, 200.0, 20.0, 20.0, 0.10, 0.0, 0.0],  # below the threshold
    *([[160.0, 160.0, 10.0, 10.0, 0.0, 0.0, 0.0]] * 15),  # empty anchors (realistic N >> A)
])


def _expected_source_box(cx: float, cy: float, w: float, h: float) -> list[float]:
    x0, y0, x1, y1 = cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2
    # undo scale 0.5 and the 40 px top pad, then inclusive = edges - [0, 0, 1, 1]
    return [x0 / 0.5, (y0 - 40) / 0.5, x1 / 0.5 - 1, (y1 - 40) / 0.5 - 1]


def _image(bgr: tuple[int, int, int] = (0, 0, 255)) -> np.ndarray:
    return np.full((480, 640, 3), bgr, np.uint8)


def _check_v8_result(dets: list[Detection]) -> None:
    assert [d.class_name for d in dets] == ["mug", "bottle"]
    np.testing.assert_allclose([d.score for d in dets], [0.9, 0.7], atol=1e-6)
    np.testing.assert_allclose(dets[0].box_xyxy, _expected_source_box(60, 90, 40, 60), atol=1e-4)
    np.testing.assert_allclose(dets[1].box_xyxy, _expected_source_box(62, 92, 40, 60), atol=1e-4)


def test_yolov8_layout_end_to_end(tmp_path: Path) -> None:
    out = V8_ROWS.T[None]  # (1, 4 + C, N)
    path = make_model(tmp_path / "v8.onnx", out, metadata={"names": COCO3, "task": "detect"})
    det = make_detector(path, DetectorConfig(conf_threshold=0.25))
    assert isinstance(det, YoloOnnxDetector)
    assert det.names == ("cup", "airplane", "bottle") and det.input_size == (320, 320)
    _check_v8_result(det.detect(_image()))
    layout = det.layout_for(out.shape)
    assert (layout.kind, layout.attributes_first, layout.n_classes) == ("v8", True, 3)


def test_yolov8_transposed_output_is_detected(tmp_path: Path) -> None:
    out = V8_ROWS[None]  # (1, N, 4 + C): some exports transpose
    path = make_model(tmp_path / "v8t.onnx", out, metadata={"names": COCO3, "task": "detect"})
    det = YoloOnnxDetector(path)
    _check_v8_result(det.detect(_image()))
    assert det.layout_for(out.shape).attributes_first is False


def test_yolov5_layout_with_objectness(tmp_path: Path) -> None:
    rows = np.array([
        # cx, cy, w, h, obj, cup, airplane, bottle
        [60.0, 90.0, 40.0, 60.0, 0.95, 0.9, 0.0, 0.1],   # 0.855 mug
        [62.0, 92.0, 40.0, 60.0, 0.90, 0.8, 0.0, 0.0],   # suppressed
        [62.0, 92.0, 40.0, 60.0, 0.90, 0.0, 0.0, 0.8],   # 0.72 bottle
        [150.0, 150.0, 40.0, 40.0, 0.40, 0.9, 0.0, 0.0],  # 0.36 < 0.5: dropped
    ])
    # YOLOv5 metadata: stride and names only (no task key)
    path = make_model(tmp_path / "v5.onnx", rows[None], metadata={"stride": "32", "names": COCO3})
    det = YoloOnnxDetector(path, DetectorConfig(conf_threshold=0.5))
    dets = det.detect(_image())
    assert det.layout_for((1, 4, 8)).kind == "v5"
    assert [d.class_name for d in dets] == ["mug", "bottle"]
    np.testing.assert_allclose([d.score for d in dets], [0.95 * 0.9, 0.9 * 0.8], atol=1e-6)
    np.testing.assert_allclose(dets[0].box_xyxy, _expected_source_box(60, 90, 40, 60), atol=1e-4)


def test_input_is_rgb_scaled_to_unit_range(tmp_path: Path) -> None:
    # the score of the single box is max(R channel of the network input)
    const = np.array([[[100.0], [100.0], [50.0], [50.0], [0.0]]])
    mask = np.array([[[0.0], [0.0], [0.0], [0.0], [1.0]]])
    path = make_model(tmp_path / "rgb.onnx", const, metadata={"names": "{0: 'mug'}"},
                      red_mask=mask)
    det = YoloOnnxDetector(path, DetectorConfig(conf_threshold=0.5))
    red = det.detect(_image((0, 0, 255)))  # BGR red
    assert len(red) == 1 and red[0].score == pytest.approx(1.0, abs=1e-6)
    assert det.detect(_image((255, 0, 0))) == []  # blue: only the grey pad (114/255) is red
    raw = det.detect_raw(_image((255, 0, 0)))
    assert raw.scores.size == 0


def test_names_file_overrides_metadata_and_keep_unmapped(tmp_path: Path) -> None:
    path = make_model(tmp_path / "v8.onnx", V8_ROWS.T[None])  # no metadata at all
    names = tmp_path / "coco.names"
    names.write_text("cup\nairplane\nbottle\n")
    det = YoloOnnxDetector(path, DetectorConfig(names_file=names))
    _check_v8_result(det.detect(_image()))
    yaml_names = tmp_path / "data.yaml"
    yaml_names.write_text("names:\n  0: cup\n  1: airplane\n  2: bottle\n")
    assert read_names_file(yaml_names) == ("cup", "airplane", "bottle")
    keep = YoloOnnxDetector(path, DetectorConfig(names_file=names, keep_unmapped=True))
    assert [d.class_name for d in keep.detect(_image())] == ["airplane", "mug", "bottle"]
    custom = YoloOnnxDetector(
        path, DetectorConfig(names_file=names, class_map={"airplane": "quadrotor"})
    )
    assert [d.class_name for d in custom.detect(_image())] == ["quadrotor"]


def test_without_names_ids_are_names(tmp_path: Path) -> None:
    path = make_model(tmp_path / "v8.onnx", V8_ROWS.T[None])
    det = YoloOnnxDetector(path, DetectorConfig(class_map={"0": "mug", "2": "bottle"}))
    assert det.names is None
    _check_v8_result(det.detect(_image()))


def test_input_size_static_dynamic_and_threads(tmp_path: Path) -> None:
    static = make_model(tmp_path / "s.onnx", V8_ROWS.T[None], input_hw=(320, 320))
    with pytest.raises(InputError, match="fixed 320x320"):
        YoloOnnxDetector(static, DetectorConfig(imgsz=640))
    dyn = make_model(tmp_path / "d.onnx", V8_ROWS.T[None], input_hw=None,
                     metadata={"names": COCO3, "imgsz": "[320, 320]"})
    assert YoloOnnxDetector(dyn).input_size == (320, 320)  # from metadata
    det = YoloOnnxDetector(dyn, DetectorConfig(imgsz=640, threads=1))
    assert det.input_size == (640, 640)
    blob, info = det.preprocess(_image())
    assert blob.shape == (1, 3, 640, 640) and blob.dtype == np.float32
    assert (info.scale_x, info.pad_top) == (1.0, 80)
    # the constant boxes are now read in a 640 input: scale 1, pad 80
    dets = det.detect(_image())
    np.testing.assert_allclose(dets[0].box_xyxy, [40, 0, 79, 119 - 80], atol=1e-4)  # y0 clipped


def test_resolve_layout_rules() -> None:
    assert resolve_layout((1, 84, 8400), 80).kind == "v8"
    assert resolve_layout((1, 25200, 85), 80).kind == "v5"
    assert resolve_layout((1, 8400, 84), 80).attributes_first is False
    # no names: the smaller axis holds the attributes; attributes first -> v8
    lay = resolve_layout((1, 84, 8400), None)
    assert (lay.kind, lay.n_classes) == ("v8", 80)
    lay = resolve_layout((1, 25200, 85), None)
    assert (lay.kind, lay.n_classes) == ("v5", 80)
    # metadata of an Ultralytics >= 8 export forces the anchor-free layout
    assert resolve_layout((1, 2100, 85), None, metadata={"task": "detect"}).n_classes == 81
    assert resolve_layout((1, 85, 2100), 80, requested="v5").kind == "v5"
    with pytest.raises(InputError, match="does not fit 3 classes"):
        resolve_layout((1, 10, 100), 3)
    with pytest.raises(InputError):
        resolve_layout((2, 3), None)


def test_parse_names() -> None:
    assert parse_names("{0: 'person', 1: 'bicycle'}") == ("person", "bicycle")
    assert parse_names("['a', 'b']") == ("a", "b")
    with pytest.raises(ValueError):
        parse_names("{1: 'a'}")


def test_registry_and_class_map(tmp_path: Path) -> None:
    assert "default" in registered_detectors()
    with pytest.raises(InputError, match="unknown detector"):
        make_detector("no-such-detector")
    with pytest.raises(InputError, match="not found"):
        make_detector(tmp_path / "missing.onnx")

    class Fixed:
        def detect(self, image: np.ndarray) -> list[Detection]:
            return [Detection(np.array([0, 0, 1, 1]), "mug", 1.0)]

    register_detector("fixed-test", lambda cfg: Fixed())
    assert make_detector("fixed-test").detect(_image())[0].class_name == "mug"
    cmap = default_class_map(("widget",))
    assert cmap["cup"] == "mug" and cmap["widget"] == "widget" and cmap["quadrotor"] == "quadrotor"
    assert "airplane" not in cmap
    assert map_class_name("airplane", DetectorConfig()) is None
    assert map_class_name("cup", DetectorConfig()) == "mug"


def test_default_detector_loads_or_says_how_to_train() -> None:
    if default_model_path().is_file():
        det = make_detector("default")
        assert isinstance(det, YoloOnnxDetector)
        assert det.detect(_image()) is not None
    else:
        with pytest.raises(InputError, match="train_default_detector"):
            make_detector("default")


def test_config_validation() -> None:
    with pytest.raises(InputError):
        DetectorConfig(conf_threshold=1.5)
    with pytest.raises(InputError):
        DetectorConfig(imgsz=100)
    with pytest.raises(InputError):
        DetectorConfig(layout="v9")
