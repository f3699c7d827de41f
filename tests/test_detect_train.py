"""Training the built-in detector on a tiny synthetic dataset; YOLO dataset reading; CLI."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from raptor.errors import InputError

torch = pytest.importorskip("torch")

from raptor.frontend.detect import DetectorConfig, make_detector  # noqa: E402
from raptor.frontend.detect.train.data import augment, load_yolo_dataset  # noqa: E402

NAMES = ("square", "disc")


def make_shapes_dataset(root: Path, n_train: int = 32, n_val: int = 8, seed: int = 0,
                        size: tuple[int, int] = (128, 96)) -> Path:
    """Red squares and yellow discs on dark noise, YOLO format."""
    rng = np.random.default_rng(seed)
    w, h = size
    for split, n in (("train", n_train), ("val", n_val)):
        (root / "images" / split).mkdir(parents=True, exist_ok=True)
        (root / "labels" / split).mkdir(parents=True, exist_ok=True)
        for i in range(n):
            img = rng.integers(0, 70, (h, w, 3), dtype=np.uint8)
            rows = []
            for _ in range(int(rng.integers(1, 3))):
                c = int(rng.integers(0, 2))
                s = int(rng.integers(20, 40))
                x0, y0 = int(rng.integers(0, w - s)), int(rng.integers(0, h - s))
                if c == 0:
                    cv2.rectangle(img, (x0, y0), (x0 + s - 1, y0 + s - 1), (40, 40, 230), -1)
                else:
                    cv2.circle(img, (x0 + s // 2, y0 + s // 2), s // 2, (40, 220, 230), -1)
                rows.append(f"{c} {(x0 + s / 2) / w:.6f} {(y0 + s / 2) / h:.6f} "
                            f"{s / w:.6f} {s / h:.6f}")
            cv2.imwrite(str(root / "images" / split / f"{i:04d}.png"), img)
            (root / "labels" / split / f"{i:04d}.txt").write_text("\n".join(rows) + "\n")
    (root / "data.yaml").write_text(
        "path: .\ntrain: images/train\nval: images/val\nnames:\n  0: square\n  1: disc\n"
    )
    return root


@pytest.fixture(scope="module")
def shapes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_shapes_dataset(tmp_path_factory.mktemp("shapes"))


def test_short_training_lowers_the_loss_and_exports_a_working_onnx(
    shapes: Path, tmp_path: Path
) -> None:
    from raptor.frontend.detect.train import TrainConfig, train_detector

    out = tmp_path / "det.onnx"
    seen: list[int] = []
    res = train_detector(
        TrainConfig(shapes, out, epochs=6, imgsz=128, batch=4, width=8, threads=2, lr=4e-3,
                    augment=False),
        on_epoch=lambda s: seen.append(s.epoch),
    )
    assert seen == [1, 2, 3, 4, 5, 6] and len(res.epochs) == 6
    losses = [e.loss for e in res.epochs]
    assert max(losses[-2:]) < 0.7 * losses[0], losses
    assert all(0.0 <= e.val_map50 <= 1.0 for e in res.epochs)
    assert res.names == NAMES and out.is_file() and out.stat().st_size < 2_000_000
    det = make_detector(out, DetectorConfig(conf_threshold=0.05, keep_unmapped=True))
    assert det.names == NAMES  # type: ignore[attr-defined]
    assert det.metadata["task"] == "detect"  # type: ignore[attr-defined]
    img = cv2.imread(str(shapes / "images" / "val" / "0000.png"))
    dets = det.detect(img)
    assert all(d.class_name in NAMES for d in dets)
    assert all(0 <= d.box_xyxy[0] <= d.box_xyxy[2] <= 127 for d in dets)


def test_dataset_reader(shapes: Path, tmp_path: Path) -> None:
    ds = load_yolo_dataset(shapes / "data.yaml")
    assert ds.names == NAMES
    assert len(ds.train.image_paths) == 32 and len(ds.val.image_paths) == 8
    assert all(lab.shape[1] == 5 for lab in ds.train.labels)
    bad = make_shapes_dataset(tmp_path / "bad", n_train=2, n_val=1)
    (bad / "labels" / "train" / "0001.txt").write_text("0 0.5 0.5 0.1 0.1\n7 0.5 0.5 0.1 0.1\n")
    with pytest.raises(InputError, match="class id 7") as info:
        load_yolo_dataset(bad)
    assert info.value.line == 2
    with pytest.raises(InputError, match=r"data\.yaml not found"):
        load_yolo_dataset(tmp_path / "nowhere")


def test_augment_keeps_boxes_on_the_objects() -> None:
    rng = np.random.default_rng(3)
    img = np.zeros((128, 128, 3), np.uint8)
    img[30:60, 40:90] = 255  # edges [40, 30, 90, 60]
    boxes = np.array([[40.0, 30.0, 90.0, 60.0]])
    for _ in range(10):
        out, b, c = augment(img, boxes, np.array([1]), rng, colour=0.0)
        if b.shape[0] == 0:
            continue
        ys, xs = np.nonzero(out[..., 0] > 127)
        np.testing.assert_allclose(b[0], [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1],
                                   atol=1.5)
        assert c.tolist() == [1]


def test_train_detector_cli(shapes: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
                            ) -> None:
    from raptor.cli import main

    out = tmp_path / "cli.onnx"
    rc = main(["train-detector", str(shapes), "--out", str(out), "--epochs", "1", "--imgsz", "64",
               "--batch", "16", "--width", "4", "--max-images", "16"])
    assert rc == 0 and out.is_file()
    text = capsys.readouterr().out
    assert "epoch 1/1" in text and "val mAP@0.5" in text and "exported epoch 1" in text


def test_assignment_gives_every_box_positives_and_prefers_small_boxes() -> None:
    from raptor.frontend.detect.train.model import RaptorDetNet, assign, make_anchors

    net = RaptorDetNet(2, width=4)
    feats = net(torch.zeros(1, 3, 128, 128))
    anchors, strides, levels = make_anchors(feats)
    assert anchors.shape == (32 * 32 + 16 * 16 + 8 * 8 + 4 * 4, 2)
    assert anchors[0].tolist() == [2.0, 2.0] and strides[0] == 4 and strides[-1] == 32
    gt = torch.tensor([[[9.0, 9.0, 13.0, 12.0],       # tiny (4 x 3 px): still gets an anchor
                        [20.0, 20.0, 120.0, 120.0],   # large
                        [40.0, 40.0, 60.0, 60.0],     # small box inside the large one
                        [0.0, 0.0, 0.0, 0.0]]])       # padding row
    mask = torch.tensor([[True, True, True, False]])
    fg, idx = assign(anchors, strides, levels, gt, mask)
    assigned = set(idx[fg].tolist())
    assert assigned == {0, 1, 2}
    # an anchor at (52, 52) (stride 8) lies in both the large and the small box: the small wins
    k = int(torch.nonzero((anchors == torch.tensor([52.0, 52.0])).all(1) & (strides == 8))[0])
    assert fg[0, k] and idx[0, k] == 2
    # the tiny box is learnt at stride 4, the large one not there
    assert set(strides[fg[0] & (idx[0] == 0)].tolist()) == {4.0}
    assert 4.0 not in set(strides[fg[0] & (idx[0] == 1)].tolist())


def test_sampling_weights_favour_images_with_small_boxes() -> None:
    from raptor.frontend.detect.train.trainer import sampling_weights

    boxes = [np.array([[0.0, 0.0, 10.0, 5.0]]),              # small (10 px)
             np.array([[0.0, 0.0, 100.0, 80.0]]),            # large
             np.zeros((0, 4)),                               # background
             np.array([[0.0, 0.0, 90.0, 90.0], [5.0, 5.0, 20.0, 12.0]])]  # large + small
    p = sampling_weights(boxes, 24.0, 3.0)
    assert np.allclose(p, np.array([3.0, 1.0, 1.0, 3.0]) / 8.0)
    assert np.allclose(sampling_weights(boxes, 24.0, 1.0), 0.25)


def test_coarse_only_model_keeps_the_three_level_layout() -> None:
    from raptor.frontend.detect.train.model import ExportModel, RaptorDetNet, make_anchors

    net = RaptorDetNet(3, width=4, fine_level=False).eval()
    feats = net(torch.zeros(1, 3, 64, 96))
    anchors, strides, _ = make_anchors(feats)
    assert anchors.shape == (8 * 12 + 4 * 6 + 2 * 3, 2)
    assert strides[0] == 8 and anchors[0].tolist() == [4.0, 4.0]
    out = ExportModel(net)(torch.zeros(1, 3, 64, 96))
    assert out.shape == (1, 4 + 3, 8 * 12 + 4 * 6 + 2 * 3)
    fine = ExportModel(RaptorDetNet(3, width=4).eval())(torch.zeros(1, 3, 64, 96))
    assert fine.shape == (1, 4 + 3, 16 * 24 + 8 * 12 + 4 * 6 + 2 * 3)
