"""Procedural, seeded image sets for training and characterizing fire segmentation (paper §3.1.3).

The paper characterizes its segmentation "with a large set of images, some of which present actual
fires" (§3.1.3). The P_D / P_F that DACLE uses only describe its inputs if that set looks like the
mission: 320x240 frames, fires seen from about 20-120 m (so a 1.5-6 m fire spans a few to a few
tens of pixels), red/orange objects and sun-heated roofs/rocks in the scene, and frames that went
through the channel's JPEG. :func:`random_scene` draws such :class:`SceneLayers` directly (a flat
stand-in for the geometric renderer: when that one lands it can feed :func:`render_set` too), and
:func:`make_set` renders and compresses them with their ground-truth masks.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from comets_core.pairs import check_pairs
from uav_sim.appearance import (
    COVER_CONCRETE,
    COVER_GRASS,
    COVER_SKY,
    COVER_SOIL,
    COVER_TREES,
    DISTRACTOR_BOTH,
    DISTRACTOR_HOT,
    DISTRACTOR_RED,
    JPEG_QUALITY_FLOOR,
    SceneLayers,
    jpeg_roundtrip,
    render_ir,
    render_visual,
)
from uav_sim.thermal import render_agc_ir

__all__ = [
    "MISSION_HFOV_RAD",
    "MISSION_IMAGE_SIZE",
    "MISSION_RANGE_M",
    "make_set",
    "random_scene",
    "render_set",
]

#: Mission frame size (rows, columns): the paper's 320x240 visual camera; the IR camera is
#: simulated at the same size.
MISSION_IMAGE_SIZE = (240, 320)
#: Slant range from camera to the ground seen in the mission (m): hovering helicopters and blimp.
MISSION_RANGE_M = (20.0, 120.0)
#: Horizontal field of view of the mission cameras (rad).
MISSION_HFOV_RAD = math.radians(50.0)


def _smooth_field(rng: np.random.Generator, shape: tuple[int, int], cells: int) -> np.ndarray:
    """Band-limited noise in [0, 1]: random cells x cells grid upsampled bicubically."""
    h, w = shape
    cy = max(2, int(round(cells * h / max(h, w))))
    cx = max(2, int(round(cells * w / max(h, w))))
    coarse = rng.random((cy, cx), dtype=np.float32)
    field = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    lo, hi = float(field.min()), float(field.max())
    return (field - lo) / (hi - lo + 1e-6)


def _draw_fire(
    fire: np.ndarray, rng: np.random.Generator, cx: float, cy: float, radius: float
) -> None:
    """Add one flame region: an upward-elongated turbulent blob, intensity falling to the edge."""
    h, w = fire.shape
    elong = rng.uniform(1.0, 1.8)  # flames are taller than wide in oblique views
    ry, rx = radius * elong, radius
    y0, y1 = max(0, int(cy - ry * 1.3) - 1), min(h, int(cy + ry * 1.3) + 2)
    x0, x1 = max(0, int(cx - rx * 1.3) - 1), min(w, int(cx + rx * 1.3) + 2)
    if y0 >= y1 or x0 >= x1:
        return
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float32)
    d = np.hypot((xx - cx) / rx, (yy - cy) / ry)
    ang = np.arctan2(yy - cy, xx - cx)
    k = rng.integers(3, 7)
    wobble = 1.0 + 0.22 * np.sin(k * ang + rng.uniform(0, 2 * np.pi))
    wobble += 0.12 * np.sin((k + 2) * ang + rng.uniform(0, 2 * np.pi))
    d = d / wobble
    inten = np.clip(1.0 - d, 0.0, 1.0) ** 0.6
    inten *= rng.uniform(0.7, 1.0)
    region = fire[y0:y1, x0:x1]
    np.maximum(region, inten.astype(np.float32), out=region)


def _draw_distractor(
    dis: np.ndarray, rng: np.random.Generator, code: int, gsd: float, shape_kind: int
) -> None:
    h, w = dis.shape
    size_m = rng.uniform(1.5, 10.0)
    half = max(1.5, 0.5 * size_m / gsd)
    cx, cy = rng.uniform(0, w), rng.uniform(0, h)
    ax = (int(round(half * rng.uniform(0.5, 1.5))), int(round(half * rng.uniform(0.5, 1.5))))
    layer = np.zeros_like(dis)
    if shape_kind == 0:  # roof / vehicle / tarp: a rotated rectangle
        box = cv2.boxPoints(((cx, cy), (2 * ax[0], 2 * ax[1]), rng.uniform(0, 180)))
        cv2.fillPoly(layer, [np.round(box).astype(np.int32)], 1)
    else:  # rock / round tank
        cv2.ellipse(layer, (int(cx), int(cy)), ax, rng.uniform(0, 180), 0, 360, 1, -1)
    dis[layer > 0] |= np.uint8(code)


def random_scene(
    rng: np.random.Generator,
    *,
    size: tuple[int, int] = MISSION_IMAGE_SIZE,
    fire_prob: float = 0.5,
    distractor_prob: float = 0.6,
    range_m: tuple[float, float] = MISSION_RANGE_M,
    hfov: float = MISSION_HFOV_RAD,
    fire_size_m: tuple[float, float] = (1.5, 6.0),
) -> SceneLayers:
    """Draw the scene layers of one mission frame.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of every random choice.
    size : (rows, columns)
        Frame size.
    fire_prob, distractor_prob : float
        Probability that the frame shows at least one fire / at least one distractor (red/orange
        objects for the visual camera, sun-heated rocks/roofs for the infrared one, or both).
    range_m : (min, max)
        Slant range to the ground (m); with ``hfov`` it sets the ground sample distance, hence
        the blob sizes.
    fire_size_m : (min, max)
        Fire diameter range (m).
    """
    h, w = size
    if h < 8 or w < 8:
        raise ValueError(f"size: expected at least 8x8 pixels, got {size}")
    focal = 0.5 * w / math.tan(0.5 * hfov)
    rng_m = rng.uniform(*range_m)
    gsd = rng_m / focal  # metres per pixel at the ground point

    veg = _smooth_field(rng, size, int(rng.integers(3, 8)))
    cover = np.where(veg < 0.45, COVER_GRASS, COVER_TREES).astype(np.uint8)
    cover[_smooth_field(rng, size, 5) > 0.8] = COVER_SOIL
    if rng.random() < 0.3:  # an apron or road
        x0 = int(rng.integers(0, w))
        cover[:, x0 : x0 + int(rng.integers(6, max(7, w // 4)))] = COVER_CONCRETE
    if rng.random() < 0.25:  # oblique view with the horizon in frame
        cover[: int(rng.integers(1, h // 3)), :] = COVER_SKY

    texture = 0.6 * _smooth_field(rng, size, 40) + 0.4 * _smooth_field(rng, size, 12)
    sun = rng.uniform(0.8, 1.1)
    shade = sun * (0.85 + 0.3 * _smooth_field(rng, size, 4))
    shade = np.clip(shade, 0.5, 1.2).astype(np.float32)

    distractor = np.zeros(size, np.uint8)
    if rng.random() < distractor_prob:
        for _ in range(int(rng.integers(1, 5))):
            code = int(rng.choice((DISTRACTOR_RED, DISTRACTOR_HOT, DISTRACTOR_BOTH)))
            _draw_distractor(distractor, rng, code, gsd, int(rng.integers(0, 2)))
    distractor[cover == COVER_SKY] = 0

    fire = np.zeros(size, np.float32)
    if rng.random() < fire_prob:
        for _ in range(int(rng.choice((1, 1, 2, 3)))):
            radius = max(1.5, 0.5 * rng.uniform(*fire_size_m) / gsd)
            cx, cy = rng.uniform(0.05 * w, 0.95 * w), rng.uniform(0.1 * h, 0.95 * h)
            _draw_fire(fire, rng, cx, cy, radius)
        fire[cover == COVER_SKY] = 0.0
    return SceneLayers(
        cover=cover,
        texture=texture.astype(np.float32),
        fire=fire,
        distractor=distractor,
        shade=shade,
    )


def render_set(
    scenes: Sequence[SceneLayers],
    sensor: str,
    *,
    seed: int | np.random.Generator,
    jpeg_quality: int | Sequence[int] | None = JPEG_QUALITY_FLOOR,
    agc: bool = False,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Render scenes for ``sensor`` ("visual" or "ir") and pass them through the channel's JPEG.

    ``jpeg_quality`` is one quality, a sequence to draw from per frame (training on the qualities
    the link adapts between), or ``None`` for uncompressed frames. Returns the images (RGB uint8
    or grey uint8) and the ground-truth masks (bool, ``fire > 0``), checked pair by pair
    (:func:`comets_core.pairs.check_pairs`). ``agc`` (infrared only) renders the frames of a
    thermal camera with automatic gain (:func:`uav_sim.thermal.render_agc_ir`) instead of the
    mission's fixed-gain one.
    """

    if sensor not in ("visual", "ir"):
        raise ValueError(f"sensor: expected 'visual' or 'ir', got {sensor!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    render = render_visual if sensor == "visual" else render_agc_ir if agc else render_ir
    qualities = None if jpeg_quality is None else np.atleast_1d(np.asarray(jpeg_quality, int))
    images, masks = [], []
    for scene in scenes:
        img = render(scene, rng)
        if qualities is not None:
            img = jpeg_roundtrip(img, int(rng.choice(qualities)))
        images.append(img)
        masks.append(scene.fire_mask)
    check_pairs(images, masks)
    return images, masks


def make_set(
    n: int,
    sensor: str,
    *,
    seed: int,
    jpeg_quality: int | Sequence[int] | None = JPEG_QUALITY_FLOOR,
    agc: bool = False,
    **scene_kwargs: object,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``n`` seeded mission frames for ``sensor`` with masks (see :func:`random_scene`);
    ``agc``: infrared frames of the AGC thermal camera (:mod:`uav_sim.thermal`)."""
    if n < 1:
        raise ValueError(f"n: expected at least 1 image, got {n}")
    rng = np.random.default_rng(seed)
    scenes = [random_scene(rng, **scene_kwargs) for _ in range(n)]  # type: ignore[arg-type]
    return render_set(scenes, sensor, seed=rng, jpeg_quality=jpeg_quality, agc=agc)
