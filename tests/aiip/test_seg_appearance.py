"""uav_sim.appearance and uav_sim.imagesets: the simulated cameras the segmentation trains on."""

from __future__ import annotations

import numpy as np
import pytest

from uav_sim.appearance import (
    COVER_SKY,
    DISTRACTOR_HOT,
    DISTRACTOR_RED,
    SceneLayers,
    jpeg_roundtrip,
    render_ir,
    render_visual,
)
from uav_sim.imagesets import make_set, random_scene


def _scene() -> SceneLayers:
    base = SceneLayers.blank(48, 64)
    fire = np.zeros((48, 64), np.float32)
    fire[20:30, 10:20] = 1.0
    dis = np.zeros((48, 64), np.uint8)
    dis[5:15, 40:55] = DISTRACTOR_RED | DISTRACTOR_HOT
    cover = base.cover.copy()
    cover[:3] = COVER_SKY
    return SceneLayers(cover, base.texture, fire, dis, base.shade)


def test_render_shapes_dtypes_and_determinism() -> None:
    s = _scene()
    v1 = render_visual(s, np.random.default_rng(3))
    v2 = render_visual(s, np.random.default_rng(3))
    ir = render_ir(s, np.random.default_rng(3))
    assert v1.shape == (48, 64, 3) and v1.dtype == np.uint8
    assert ir.shape == (48, 64) and ir.dtype == np.uint8
    np.testing.assert_array_equal(v1, v2)


def test_flames_are_bright_yellow_red_and_saturate_ir() -> None:
    s = _scene()
    v = render_visual(s, np.random.default_rng(0), noise=0).astype(int)
    ir = render_ir(s, np.random.default_rng(0), noise=0, blur=0)
    core = v[23:27, 13:17].reshape(-1, 3)
    assert core[:, 0].min() > 220 and core[:, 0].mean() > 245
    assert (core[:, 0] >= core[:, 1]).all()
    assert (core[:, 1] >= core[:, 2]).all()
    assert (ir[22:28, 12:18] == 255).all()
    grass = ir[40:45, 30:35]
    assert grass.max() < 150


def test_distractors_fool_a_naive_red_rule_and_heat_ir() -> None:
    s = _scene()
    v = render_visual(s, np.random.default_rng(1), noise=0).astype(int)
    paint = v[6:14, 41:54].reshape(-1, 3)
    # a naive fire rule: R > 150 and R > G > B
    naive = (paint[:, 0] > 150) & (paint[:, 0] > paint[:, 1]) & (paint[:, 1] > paint[:, 2])
    assert naive.mean() > 0.9
    ir = render_ir(s, np.random.default_rng(1), noise=0, blur=0, sun=1.15)
    assert ir[6:14, 41:54].mean() > 200


def test_bad_layers_are_clear_errors() -> None:
    base = SceneLayers.blank(8, 8)
    with pytest.raises(ValueError, match="SceneLayers.fire: expected shape"):
        SceneLayers(
            base.cover, base.texture, np.zeros((8, 9), np.float32), base.distractor, base.shade
        )
    with pytest.raises(ValueError, match="SceneLayers.texture: expected dtype float32"):
        SceneLayers(
            base.cover, base.texture.astype(np.float64), base.fire, base.distractor, base.shade
        )
    with pytest.raises(TypeError, match="layers: expected SceneLayers"):
        render_visual("nope", np.random.default_rng(0))  # type: ignore[arg-type]


def test_jpeg_roundtrip_keeps_shape_and_rejects_bad_input() -> None:
    img = np.random.default_rng(0).integers(0, 256, (32, 40, 3), dtype=np.uint8)
    out = jpeg_roundtrip(img, 40)
    assert out.shape == img.shape and out.dtype == np.uint8
    assert not np.array_equal(out, img)
    assert jpeg_roundtrip(img[..., 0].copy(), 90).shape == (32, 40)
    with pytest.raises(ValueError, match="quality"):
        jpeg_roundtrip(img, 0)
    with pytest.raises(ValueError, match="uint8"):
        jpeg_roundtrip(img.astype(np.float32), 50)


def test_image_sets_are_seeded_and_mission_like() -> None:
    a, ma = make_set(12, "visual", seed=5)
    b, _ = make_set(12, "visual", seed=5)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert a[0].shape == (240, 320, 3)
    rng = np.random.default_rng(0)
    scenes = [random_scene(rng, fire_prob=1.0, distractor_prob=1.0) for _ in range(10)]
    assert all(s.fire_mask.any() for s in scenes)
    assert sum(bool(s.distractor.any()) for s in scenes) >= 8
    # fires seen from 20-120 m with a 50 deg lens span tens to thousands of pixels
    areas = [int(s.fire_mask.sum()) for s in scenes]
    assert min(areas) >= 9 and max(areas) < 0.3 * 240 * 320
    with pytest.raises(ValueError, match="sensor"):
        make_set(2, "uv", seed=0)
