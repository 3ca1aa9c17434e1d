"""Appearance model of the simulated cameras: per-pixel scene layers to visual / infrared pixels.

The geometric renderer (ray casting on the DEM) fills a :class:`SceneLayers` for every frame;
:func:`render_visual` and :func:`render_ir` turn it into the pixels a camera of the paper's §2
would deliver (a 320x240 colour camera and a low-cost *non-thermal* 7-14 µm micro-camera), and
:func:`jpeg_roundtrip` applies the compression of the image channel (paper §6: the images reach
AIIP as JPEG, so segmentation is trained and characterized on compressed frames).

Everything here is vectorized and cheap (about 1 ms per 320x240 frame), because the renderer's
budget is 5 ms per frame. Stochastic parts draw from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

__all__ = [
    "COVER_CONCRETE",
    "COVER_GRASS",
    "COVER_SKY",
    "COVER_SOIL",
    "COVER_TREES",
    "DISTRACTOR_BOTH",
    "DISTRACTOR_HOT",
    "DISTRACTOR_NONE",
    "DISTRACTOR_RED",
    "JPEG_QUALITY_FLOOR",
    "SceneLayers",
    "hot_surface_radiance",
    "jpeg_roundtrip",
    "render_ir",
    "render_visual",
]

COVER_GRASS, COVER_TREES, COVER_CONCRETE, COVER_SOIL, COVER_SKY = 0, 1, 2, 3, 255
DISTRACTOR_NONE, DISTRACTOR_RED, DISTRACTOR_HOT, DISTRACTOR_BOTH = 0, 1, 2, 3

#: Lowest JPEG quality the image channel uses when it adapts to the link (DESIGN §3, paper §6).
#: Segmentation is characterized down to this floor; below it P_D / P_F are extrapolated only.
JPEG_QUALITY_FLOOR = 40

# Cover classes index these palettes through _COVER_INDEX (sky is row 4; unknown codes draw as
# soil rather than failing in the renderer's hot path).
_COVER_INDEX = np.full(256, 3, dtype=np.intp)
_COVER_INDEX[[COVER_GRASS, COVER_TREES, COVER_CONCRETE, COVER_SOIL, COVER_SKY]] = [0, 1, 2, 3, 4]

# Visual RGB at texture 0 (dark) and the span added at texture 1 (light); sunlit reflectances.
_VIS_DARK = np.array(
    [[55, 80, 30], [25, 45, 22], [120, 118, 112], [95, 75, 55], [135, 165, 205]], np.float32
)
_VIS_SPAN = np.array(
    [[55, 60, 25], [35, 45, 25], [70, 70, 70], [70, 60, 45], [60, 50, 35]], np.float32
)
# Paints of red/orange objects (cars, tarps, roofs): hues of flame edges, but reflective, so they
# follow the illumination; bright ones saturate red exactly as flame edges do.
_PAINTS = np.array(
    [[195, 40, 30], [225, 105, 35], [210, 70, 35], [235, 150, 45], [180, 55, 50]], np.float32
)
# Flame colour ramp over intensity 0..1: red edge -> orange -> yellow -> yellow-white core.
_RAMP_KNOTS = np.array([0.0, 0.3, 0.55, 0.8, 1.0], np.float32)
_RAMP_RGB = np.array(
    [[175, 55, 22], [232, 102, 28], [255, 160, 42], [255, 222, 112], [255, 250, 215]], np.float32
)
_SMOKE = np.array([130, 120, 115], np.float32)
_RAMP_LEVELS = 256
_RAMP = np.stack(
    [np.interp(np.linspace(0, 1, _RAMP_LEVELS), _RAMP_KNOTS, _RAMP_RGB[:, c]) for c in range(3)],
    axis=1,
).astype(np.float32)
# Low-intensity flame pixels are seen through smoke: tint them towards grey.
_RAMP += (_SMOKE - _RAMP) * (0.35 * (1 - np.linspace(0, 1, _RAMP_LEVELS)) ** 2)[:, None]

# Infrared radiance (0..255 digital level of the non-thermal camera) per cover, dark and span.
_IR_BASE = np.array([78, 68, 112, 100, 22], np.float32)
_IR_SPAN = np.array([28, 22, 30, 35, 10], np.float32)

_NOISE_PAD = 64


def _cover_lut(rows: np.ndarray) -> np.ndarray:
    # 256x1xC uint8 table for cv2.LUT indexed by the cover code: saturating uint8 OpenCV
    # arithmetic is several times cheaper than float numpy on whole frames.
    table = np.clip(np.rint(rows[_COVER_INDEX]), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(table.reshape(256, 1, -1))


_LUT_VIS_DARK = _cover_lut(_VIS_DARK)
_LUT_VIS_SPAN = _cover_lut(_VIS_SPAN)
_LUT_IR_BASE = _cover_lut(_IR_BASE[:, None])[:, :, 0]
_LUT_IR_SPAN = _cover_lut(_IR_SPAN[:, None])[:, :, 0]


@dataclass(frozen=True)
class SceneLayers:
    """Per-pixel maps of one frame, filled by the geometric renderer.

    Attributes
    ----------
    cover
        uint8 HxW
        Land cover at the ground point: 0 grass, 1 trees, 2 concrete/apron, 3 bare soil/rock,
        255 sky / no terrain hit.
    texture
        float32 HxW in [0, 1]
        Terrain texture sampled at the ground point (brightness variation within a cover class).
    fire
        float32 HxW in [0, 1]
        Flame occupancy / intensity; ``fire > 0`` is the ground-truth fire mask.
    distractor
        uint8 HxW
        0 none, 1 red/orange object (visual), 2 sun-heated rock/roof (infrared), 3 both.
    shade
        float32 HxW, about [0.5, 1.2]
        Illumination factor (sun incidence and shadows); it also heats surfaces in infrared.
    """

    cover: np.ndarray
    texture: np.ndarray
    fire: np.ndarray
    distractor: np.ndarray
    shade: np.ndarray

    def __post_init__(self) -> None:
        cover = self.cover
        if not isinstance(cover, np.ndarray) or cover.ndim != 2 or cover.size == 0:
            raise ValueError("SceneLayers.cover: expected a non-empty 2-D uint8 array")
        shape = cover.shape
        for name, dtype in (
            ("cover", np.uint8),
            ("texture", np.float32),
            ("fire", np.float32),
            ("distractor", np.uint8),
            ("shade", np.float32),
        ):
            arr = getattr(self, name)
            if not isinstance(arr, np.ndarray) or arr.shape != shape:
                got = getattr(arr, "shape", type(arr).__name__)
                raise ValueError(f"SceneLayers.{name}: expected shape {shape}, got {got}")
            if arr.dtype != dtype:
                raise ValueError(
                    f"SceneLayers.{name}: expected dtype {np.dtype(dtype)}, got {arr.dtype}"
                )

    @property
    def shape(self) -> tuple[int, int]:
        """Image size (rows, columns)."""
        return self.cover.shape  # type: ignore[return-value]

    @property
    def fire_mask(self) -> np.ndarray:
        """Ground-truth fire mask (bool HxW): every pixel with flame occupancy."""
        return self.fire > 0

    @classmethod
    def blank(cls, height: int, width: int, cover: int = COVER_GRASS) -> SceneLayers:
        """Uniform, shaded-neutral layers of the given size (a starting point for tests)."""
        return cls(
            cover=np.full((height, width), cover, np.uint8),
            texture=np.full((height, width), 0.5, np.float32),
            fire=np.zeros((height, width), np.float32),
            distractor=np.zeros((height, width), np.uint8),
            shade=np.ones((height, width), np.float32),
        )


@lru_cache(maxsize=16)
def _noise_bank(height: int, width: int, channels: int, sigma: float) -> tuple[np.ndarray, ...]:
    # A fixed field of Gaussian noise, sliced at random offsets per frame: drawing 230 000
    # normals per frame would cost more than the whole appearance budget. Stored as its positive
    # and negative parts in uint8 so that two saturating cv2 ops apply it.
    rng = np.random.default_rng(0x5EED)
    shape = (height + _NOISE_PAD, width + _NOISE_PAD) + ((channels,) if channels > 1 else ())
    field = np.rint(sigma * rng.standard_normal(shape, dtype=np.float32))
    pos = np.clip(field, 0, 255).astype(np.uint8)
    neg = np.clip(-field, 0, 255).astype(np.uint8)
    unit = rng.standard_normal(shape[:2], dtype=np.float32)
    for arr in (pos, neg, unit):
        arr.setflags(write=False)
    return pos, neg, unit


def _add_noise(img: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    h, w = img.shape[:2]
    c = img.shape[2] if img.ndim == 3 else 1
    pos, neg, _ = _noise_bank(h, w, c, round(float(sigma), 2))
    oy, ox = rng.integers(0, _NOISE_PAD, size=2)
    p, n = pos[oy : oy + h, ox : ox + w], neg[oy : oy + h, ox : ox + w]
    if rng.random() < 0.5:  # random sign: more distinct fields from one bank
        p, n = n, p
    return cv2.subtract(cv2.add(img, p), n)


def _unit_noise(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    _, _, unit = _noise_bank(shape[0], shape[1], 1, 1.0)
    oy, ox = rng.integers(0, _NOISE_PAD, size=2)
    return unit[oy : oy + shape[0], ox : ox + shape[1]]


def _check_layers(layers: object) -> SceneLayers:
    if not isinstance(layers, SceneLayers):
        raise TypeError(f"layers: expected SceneLayers, got {type(layers).__name__}")
    return layers


def render_visual(
    layers: SceneLayers,
    rng: np.random.Generator,
    *,
    noise: float = 3.0,
    flicker: float = 0.15,
) -> np.ndarray:
    """Colour image (RGB uint8 HxWx3) of the scene as the visual camera sees it (paper §2, §3.1.1).

    Terrain is a per-cover palette modulated by texture and illumination; red/orange objects are
    reflective paints whose hues overlap flame edges (so a naive "red and bright" rule fires on
    them); flames are emissive (not shaded), coloured by a ramp from red edges through orange and
    yellow to a yellow-white core, with smoke tint at low intensity and per-frame/per-pixel flicker.

    Parameters
    ----------
    layers : SceneLayers
        Per-pixel maps of the frame.
    rng
        numpy.random.Generator
        Source of flicker, paint choice and sensor noise.
    noise : float
        Standard deviation of the additive sensor noise, in digital levels.
    flicker : float
        Relative amplitude of the per-pixel flame-intensity flicker.
    """
    layers = _check_layers(layers)
    h, w = layers.shape
    cover3 = cv2.merge([layers.cover] * 3)
    tex8 = cv2.convertScaleAbs(layers.texture, alpha=255.0)
    shade8 = cv2.convertScaleAbs(layers.shade, alpha=128.0)
    img = cv2.multiply(cv2.LUT(cover3, _LUT_VIS_SPAN), cv2.merge([tex8] * 3), scale=1 / 255)
    img = cv2.add(img, cv2.LUT(cover3, _LUT_VIS_DARK))
    img = cv2.multiply(img, cv2.merge([shade8] * 3), scale=1 / 128)

    dis = np.nonzero(layers.distractor & DISTRACTOR_RED)
    if dis[0].size:
        pa, pb = _PAINTS[rng.choice(len(_PAINTS), size=2, replace=False)]
        t = layers.texture[dis][:, None]
        paint = (pa + (pb - pa) * t) * (0.8 + 0.35 * t) * layers.shade[dis][:, None]
        img[dis] = np.clip(paint, 0, 255)

    fy, fx = np.nonzero(layers.fire)
    if fy.size:
        f = layers.fire[fy, fx]
        jitter = _unit_noise((h, w), rng)[fy, fx]
        f = f * rng.uniform(0.85, 1.1) * (1 + flicker * jitter)
        np.clip(f, 0.0, 1.0, out=f)
        flame = _RAMP[(f * (_RAMP_LEVELS - 1)).astype(np.intp)]
        # Thin flame edges are partly transparent: blend with the background behind them.
        alpha = np.minimum(f * 3.0 + 0.25, 1.0)[:, None]
        behind = img[fy, fx].astype(np.float32)
        img[fy, fx] = np.clip(behind + (flame - behind) * alpha, 0, 255)

    if noise > 0:
        img = _add_noise(img, noise, rng)
    return img


def hot_surface_radiance(texture: np.ndarray, shade: np.ndarray, sun: float) -> np.ndarray:
    """Infrared radiance (digital levels of the fixed-gain camera) of sun-heated rocks/roofs:
    150 plus up to 100 x ``sun``, by texture and illumination (strong sun: above 255)."""
    return 150.0 + 100.0 * sun * (0.6 + 0.4 * texture) * shade / 1.2


def render_ir(
    layers: SceneLayers,
    rng: np.random.Generator,
    *,
    noise: float = 2.0,
    blur: float = 0.7,
    sun: float | None = None,
) -> np.ndarray:
    """Infrared image (uint8 HxW) of a non-thermal 7-14 µm camera (paper §2, §3.1.2).

    The camera gives radiation intensity, not temperature: terrain is dark to mid grey and warms
    with illumination; fire saturates (255) over its whole body with a hot fringe; sun-heated
    rocks/roofs (distractor code 2 or 3) are bright and, in strong sun, saturate too, which is
    what a fixed threshold cannot tell from fire. Per-frame automatic gain, sensor noise and an
    optional optical blur complete it.

    Parameters
    ----------
    layers : SceneLayers
        Per-pixel maps of the frame.
    rng
        numpy.random.Generator
        Source of gain, flicker, sun level and noise.
    noise : float
        Standard deviation of the sensor noise, in digital levels.
    blur : float
        Gaussian blur sigma in pixels (0 disables it).
    sun : float, optional
        Heating level of sun-exposed surfaces, about 0.5 (hazy) to 1.15 (strong sun: hot roofs
        saturate); drawn from ``rng`` when not given.
    """
    layers = _check_layers(layers)
    h, w = layers.shape
    tex8 = cv2.convertScaleAbs(layers.texture, alpha=255.0)
    # Sun heating: illumination 0.5..1.2 scales radiance by 0.925..1.1.
    heat8 = cv2.convertScaleAbs(layers.shade, alpha=0.25 * 128.0, beta=0.8 * 128.0)
    img = cv2.multiply(cv2.LUT(layers.cover, _LUT_IR_SPAN), tex8, scale=1 / 255)
    img = cv2.add(img, cv2.LUT(layers.cover, _LUT_IR_BASE))
    gain = rng.uniform(0.95, 1.05)  # automatic gain control of the camera, per frame
    img = cv2.multiply(img, heat8, scale=gain / 128)
    offset = int(rng.integers(-6, 7))  # and its offset
    img = cv2.add(img, offset) if offset >= 0 else cv2.subtract(img, -offset)

    dis = np.nonzero(layers.distractor & DISTRACTOR_HOT)
    if dis[0].size:
        level = rng.uniform(0.5, 1.15) if sun is None else float(sun)
        hot = hot_surface_radiance(layers.texture[dis], layers.shade[dis], level)
        img[dis] = np.clip(hot * gain + offset, 0, 255)

    fy, fx = np.nonzero(layers.fire)
    if fy.size:
        f = layers.fire[fy, fx] * rng.uniform(0.85, 1.1)
        # Flames saturate the non-thermal sensor from low occupancy on; only the fringe is grey.
        img[fy, fx] = np.clip(np.maximum(img[fy, fx], 205.0 + 450.0 * f + offset), 0, 255)

    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    if noise > 0:
        # the converter clips after the noise: saturated pixels stay exactly 255
        saturated = cv2.compare(img, 254, cv2.CMP_GE)
        img = cv2.max(_add_noise(img, noise, rng), saturated)
    return img


def jpeg_roundtrip(img: np.ndarray, quality: int) -> np.ndarray:
    """Encode and decode ``img`` as the image channel does: baseline JPEG, 4:2:0 chroma.

    Parameters
    ----------
    img
        uint8 HxWx3 RGB or uint8 HxW grey
        Frame to compress.
    quality : int
        JPEG quality 1..100.

    Returns
    -------
    numpy.ndarray
        The decoded frame, same shape and dtype (RGB stays RGB).
    """
    if not isinstance(img, np.ndarray) or img.dtype != np.uint8:
        raise ValueError(f"img: expected a uint8 array, got {getattr(img, 'dtype', type(img))}")
    if not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)) or img.size == 0:
        raise ValueError(f"img: expected HxW or HxWx3, got shape {img.shape}")
    if isinstance(quality, bool) or not isinstance(quality, (int, np.integer)):
        raise ValueError(f"quality: expected an integer 1..100, got {quality!r}")
    if not 1 <= int(quality) <= 100:
        raise ValueError(f"quality: expected an integer 1..100, got {quality}")
    params = [
        cv2.IMWRITE_JPEG_QUALITY,
        int(quality),
        cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
        cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420,
    ]
    colour = img.ndim == 3
    src = cv2.cvtColor(img, cv2.COLOR_RGB2BGR) if colour else img
    ok, buf = cv2.imencode(".jpg", src, params)
    if not ok:  # pragma: no cover - OpenCV only fails on impossible inputs
        raise ValueError("img: JPEG encoding failed")
    out = cv2.imdecode(buf, cv2.IMREAD_COLOR if colour else cv2.IMREAD_GRAYSCALE)
    return cv2.cvtColor(out, cv2.COLOR_BGR2RGB) if colour else out
