"""``comets train`` and ``comets characterize`` on a generated folder of image/mask pairs."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from deploy.cli import main
from uav_sim.imagesets import make_set


def _write_pairs(folder: Path, sensor: str, n: int, seed: int) -> None:
    (folder / "images").mkdir(parents=True)
    (folder / "masks").mkdir()
    images, masks = make_set(n, sensor, seed=seed, jpeg_quality=None, fire_prob=0.8)
    for k, (img, m) in enumerate(zip(images, masks, strict=True)):
        out = cv2.cvtColor(img, cv2.COLOR_RGB2BGR) if img.ndim == 3 else img
        cv2.imwrite(str(folder / "images" / f"f{k:03d}.png"), out)
        cv2.imwrite(str(folder / "masks" / f"f{k:03d}.png"), m.astype(np.uint8) * 255)


@pytest.mark.parametrize("sensor", ["visual", "ir"])
def test_train_then_characterize_a_folder(tmp_path: Path, sensor: str, capsys) -> None:
    _write_pairs(tmp_path / "pairs", sensor, 24, seed=61)
    model = tmp_path / "m.npz"
    assert (
        main(
            [
                "train",
                "--sensor",
                sensor,
                "--images",
                str(tmp_path / "pairs"),
                "--out",
                str(model),
                "--jpeg-quality",
                "40",
                "80",
            ]
        )
        == 0
    )
    assert model.is_file()
    capsys.readouterr()
    assert (
        main(
            [
                "characterize",
                "--sensor",
                sensor,
                "--images",
                str(tmp_path / "pairs"),
                "--model",
                str(model),
                "--jpeg-quality",
                "30",
                "90",
                "--json",
            ]
        )
        == 0
    )
    cap = capsys.readouterr()
    assert "P_D" in cap.err and "P_F" in cap.err and "JPEG quality" in cap.err
    doc = json.loads(cap.out)  # stdout holds only the JSON document
    for key in ("sensor", "images", "pd", "pf", "pixel_precision", "pixel_recall", "pixel_f1"):
        assert key in doc
    assert doc["sensor"] == sensor and doc["images"] == 24
    assert [c["quality"] for c in doc["jpeg_curve"]] == [30, 90]
    assert 0 <= doc["pd"] <= 1 and 0 <= doc["pf"] <= 1


def test_characterize_simulated_default(tmp_path: Path, capsys) -> None:
    assert main(["characterize", "--sim", "12", "--jpeg-quality", "50", "--json"]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    assert [d["sensor"] for d in doc] == ["visual", "ir"]
    assert "Chen et al. 2004 colour rule" in doc[0]["baselines"]
    assert set(doc[1]["baselines"]) == {"Otsu threshold", "hottest 0.5 % of pixels"}
    assert "CHARACTERIZATION" in cap.err
    assert main(["characterize", "--sim", "6", "--sensor", "visual", "--jpeg-quality", "50"]) == 0
    text = capsys.readouterr().out
    assert "CHARACTERIZATION" in text and "Chen et al. 2004" in text


def test_cli_errors_are_clear(tmp_path: Path, capsys) -> None:
    (tmp_path / "p" / "images").mkdir(parents=True)
    (tmp_path / "p" / "masks").mkdir()
    cv2.imwrite(str(tmp_path / "p" / "images" / "a.png"), np.zeros((8, 8, 3), np.uint8))
    assert (
        main(
            [
                "train",
                "--sensor",
                "visual",
                "--images",
                str(tmp_path / "p"),
                "--out",
                str(tmp_path / "m.npz"),
            ]
        )
        == 2
    )
    assert "a.png: no mask" in capsys.readouterr().err
    cv2.imwrite(str(tmp_path / "p" / "masks" / "a.png"), np.zeros((9, 8), np.uint8))
    assert main(["characterize", "--sensor", "visual", "--images", str(tmp_path / "p")]) == 2
    assert "differs from image" in capsys.readouterr().err
    (tmp_path / "bad.npz").write_bytes(b"x")
    assert main(["characterize", "--sensor", "ir", "--model", str(tmp_path / "bad.npz")]) == 2
    assert "not a readable .npz" in capsys.readouterr().err


def test_corrupt_image_file_is_a_clear_error(tmp_path: Path, capsys) -> None:
    (tmp_path / "p" / "images").mkdir(parents=True)
    (tmp_path / "p" / "masks").mkdir()
    (tmp_path / "p" / "images" / "a.jpg").write_bytes(b"\xff\xd8 not really a jpeg")
    cv2.imwrite(str(tmp_path / "p" / "masks" / "a.png"), np.zeros((8, 8), np.uint8))
    assert main(["characterize", "--sensor", "visual", "--images", str(tmp_path / "p")]) == 2
    assert "a.jpg: not a readable image" in capsys.readouterr().err


def _write_yolo(folder: Path, n: int, seed: int) -> None:
    """IR frames with YOLO labels: each fire region's box (class 0) and a distractor box (1)."""
    (folder / "images").mkdir(parents=True)
    (folder / "labels").mkdir()
    images, masks = make_set(n, "ir", seed=seed, jpeg_quality=None, fire_prob=0.8)
    for k, (img, m) in enumerate(zip(images, masks, strict=True)):
        h, w = m.shape
        cv2.imwrite(str(folder / "images" / f"t{k:03d}.png"), img)
        n_lab, _, stats, _ = cv2.connectedComponentsWithStats(m.astype(np.uint8))
        lines = [
            f"0 {(x + bw / 2) / w:.6f} {(y + bh / 2) / h:.6f} {bw / w:.6f} {bh / h:.6f}"
            for x, y, bw, bh, _ in stats[1:]
        ]
        lines.append("1 0.05 0.05 0.05 0.05")
        if k % 4:  # a background image may lack its label file (the YOLO convention)
            (folder / "labels" / f"t{k:03d}.txt").write_text("\n".join(lines) + "\n")


def test_yolo_label_folder_characterize_and_train(tmp_path: Path, capsys) -> None:
    _write_yolo(tmp_path / "y", 16, seed=83)
    argv = ["characterize", "--sensor", "ir", "--images", str(tmp_path / "y")]
    assert main([*argv, "--jpeg-quality", "60", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["truth"] == "boxes" and doc["images"] == 16
    assert doc["pixel_f1"] is None and doc["distractor_flags"] is not None
    assert doc["fire_objects"] > 0 and 0 <= doc["pd"] <= 1
    assert set(doc["baselines"]) == {"Otsu threshold", "hottest 0.5 % of pixels"}
    # the baselines flag far more false blobs than the model on the same boxes
    assert doc["false_blobs"] < doc["baselines"]["Otsu threshold"]["false_blobs"]
    out = tmp_path / "m.npz"
    train = ["train", "--sensor", "ir", "--images", str(tmp_path / "y"), "--out", str(out)]
    assert main([*train, "--jpeg-quality", "60", "--no-characterize"]) == 0
    assert out.is_file()
    (tmp_path / "y" / "labels" / "t001.txt").write_text("0 0.5 0.5 1.5 0.1\n")
    assert main(argv) == 2
    assert "t001.txt:1: box values must be normalized" in capsys.readouterr().err
