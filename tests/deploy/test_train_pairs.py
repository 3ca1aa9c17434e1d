"""Training pairs each image (and every JPEG copy of it) with its own mask."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aiip.labelled import LabelledImage, check_pairs, parse_yolo, with_jpeg_copies
from deploy.cli import main
from deploy.commands.train import load_pairs, training_pairs


def _photo(rng: np.random.Generator, h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """A fire-like blob on a textured background, and its mask (a different blob per seed)."""
    img = rng.integers(20, 110, (h, w, 3), dtype=np.uint8)
    mask = np.zeros((h, w), np.uint8)
    cy, cx = int(rng.integers(h // 4, 3 * h // 4)), int(rng.integers(w // 4, 3 * w // 4))
    cv2.ellipse(mask, (cx, cy), (max(2, w // 6), max(2, h // 5)), 0, 0, 360, 1, -1)
    img[mask > 0] = (250, 160, 40)
    return img, mask > 0


def _write_folder(folder: Path, sizes: list[tuple[int, int]], seed: int) -> list[np.ndarray]:
    (folder / "images").mkdir(parents=True)
    (folder / "masks").mkdir()
    rng = np.random.default_rng(seed)
    masks = []
    for k, (h, w) in enumerate(sizes):
        img, m = _photo(rng, h, w)
        # names sort differently from the creation order on purpose
        name = f"{'zyx'[k % 3]}{k}"
        cv2.imwrite(str(folder / "images" / f"{name}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(folder / "masks" / f"{name}.png"), m.astype(np.uint8) * 255)
        masks.append(m)
    return masks


def test_every_jpeg_copy_keeps_its_own_mask_with_images_of_different_sizes(tmp_path) -> None:
    # the failure: originals then copies by image, masks repeated as a block, so from
    # the third entry on a copy got another image's mask (a shape error, or silently wrong)
    sizes = [(40, 64), (64, 96), (40, 64), (52, 52)]
    _write_folder(tmp_path / "p", sizes, seed=3)
    items = load_pairs(tmp_path / "p", "visual")
    qualities = [40, 60, 80]
    images, masks = training_pairs(items, qualities, "visual")
    assert len(images) == len(masks) == len(items) * (1 + len(qualities))
    by_name = {it.name: it for it in items}
    pairs = with_jpeg_copies(items, qualities, lambda i, q: i)
    for img, m, p in zip(images, masks, pairs, strict=True):
        assert img.shape[:2] == m.shape
        assert np.array_equal(m, by_name[p.name].mask)
    # the two 40x64 images have different masks: the copies must not swap them
    same = [it for it in items if it.shape == (40, 64)]
    assert not np.array_equal(same[0].mask, same[1].mask)


def test_train_command_on_a_folder_of_mixed_sizes(tmp_path, capsys) -> None:
    _write_folder(tmp_path / "p", [(48, 64), (80, 120), (48, 64), (60, 60)], seed=5)
    out = tmp_path / "m.npz"
    argv = ["train", "--sensor", "visual", "--images", str(tmp_path / "p"), "--out", str(out)]
    assert main([*argv, "--jpeg-quality", "40", "70", "--no-characterize"]) == 0
    assert out.is_file()
    from aiip.detector import load_model

    meta = load_model(out).meta
    names = [r["name"] for r in meta["real_images"]]
    assert names == sorted(names) and len(names) == 4
    assert all(len(r["sha256"]) == 64 for r in meta["real_images"])


@settings(max_examples=25, deadline=None)
@given(
    sizes=st.lists(st.tuples(st.integers(8, 40), st.integers(8, 40)), min_size=1, max_size=5),
    qualities=st.lists(st.integers(10, 95), max_size=3),
    seed=st.integers(0, 2**16),
)
def test_property_every_training_pair_has_its_own_sources_mask(sizes, qualities, seed) -> None:
    rng = np.random.default_rng(seed)
    items = []
    for k, (h, w) in enumerate(sizes):
        img, m = _photo(rng, h, w)
        m = m.copy()
        m.flat[k % m.size] = True  # every source's mask differs from every other's
        items.append(LabelledImage(f"img{k}", img, m))
    images, masks = training_pairs(items, qualities, "visual")
    assert len(images) == len(masks) == len(items) * (1 + len(qualities))
    for j, (img, m) in enumerate(zip(images, masks, strict=True)):
        source = items[j // (1 + len(qualities))]
        assert img.shape[:2] == m.shape == source.shape
        assert np.array_equal(m, source.mask)


def test_check_pairs_names_the_bad_pair() -> None:
    with pytest.raises(ValueError, match="b: mask shape"):
        check_pairs([np.zeros((4, 4)), np.zeros((4, 5))], [np.zeros((4, 4))] * 2, ["a", "b"])
    with pytest.raises(ValueError, match="equal non-zero counts"):
        check_pairs([np.zeros((4, 4))], [])


def test_yolo_labels_parse_and_reject_garbage() -> None:
    b = parse_yolo("0 0.5 0.5 0.2 0.1\n\n1 0.1 0.9 0.05 0.05\n")
    assert b.shape == (2, 5) and b[1, 0] == 1
    for bad in ("0 0.5 0.5 0.2", "x 0.5 0.5 0.2 0.1", "0 1.5 0.5 0.2 0.1", "0 .5 .5 nan .1"):
        with pytest.raises(ValueError, match="labels:1"):
            parse_yolo(bad)
