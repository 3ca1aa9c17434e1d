"""Marvin's UV fire sensor (paper §2.1, §4.1.2): a photodiode limited to the [185, 260] nm band.

The output is a scalar proportional to the received radiation energy, every 2 s; it cannot tell
a big fire far away from a small one nearby and gives no position. Model, for each UV source
``j`` (fires and ``uv`` distractors) at distance ``d_j`` and at angles ``(α_j, β_j)`` off the
sensor axis (horizontal, vertical, in the sensor frame):

.. math::

    v = b + \\sum_j I_j(t)\\, g(\\alpha_j, \\beta_j)\\, \\frac{e^{-d_j / L}}{d_j^2} + \\epsilon,
    \\qquad g = \\Big[1 - \\big(\\tfrac{2|\\alpha|}{a_h}\\big)^4\\Big]_+
               \\Big[1 - \\big(\\tfrac{2|\\beta|}{a_v}\\big)^4\\Big]_+

with ``I_j(t)`` the source intensity (a fire flickers: ``I·max(0, 1 + f·N(0,1))``; a sun glint
is only bright near the mirror direction of the sun, a Gaussian lobe), ``L`` the UV-C
attenuation length of air, ``b`` the background and ``ε ~ N(0, σ²)`` the electronic noise. The
Boolean ``s`` of eqs. 5-6 is ``v > threshold``. So both the detection probability and the false
alarm rate fall with distance and with the off-axis angles, as the paper's grid model assumes.
Terrain occlusion of the sources is not modelled (the Lousã airfield is open ground).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from comets_core.frames import rot_y, rot_z, rotation_world_body

if TYPE_CHECKING:
    from uav_sim.scenario import Scenario

HeightFn = Callable[[np.ndarray, np.ndarray], np.ndarray]  # terrain height (e, n) -> h


@dataclass(frozen=True)
class FireSensorModel:
    """Parameters of the UV sensor and its fixed mounting on the body (rad, m)."""

    period: float = 2.0  # s between readings (paper §2.1)
    mount_yaw: float = 0.0  # axis azimuth in the body frame (0 = forward)
    mount_pitch: float = math.radians(-50.0)  # axis elevation in the body frame (< 0 down)
    max_range: float = 80.0
    h_aperture: float = math.radians(60.0)
    v_aperture: float = math.radians(30.0)
    threshold: float = 1.0
    noise_std: float = 0.12
    background: float = 0.05
    attenuation_length: float = 300.0  # m, UV-C absorption in air
    spike_rate: float = 0.0  # probability per reading of an electronic spike (a false positive)

    def __post_init__(self) -> None:
        for name in ("period", "max_range", "h_aperture", "v_aperture", "attenuation_length"):
            if not getattr(self, name) > 0:
                raise ValueError(f"FireSensorModel.{name} must be positive")
        if not 0.0 <= self.spike_rate <= 1.0:
            raise ValueError("FireSensorModel.spike_rate must be a probability")

    def rotation_body_sensor(self) -> np.ndarray:
        """Sensor (x along the axis, FLU) → body rotation, same pan/tilt form as the gimbal."""
        return rot_z(self.mount_yaw) @ rot_y(-self.mount_pitch)

    def axis_world(self, attitude: np.ndarray) -> tuple[float, float, np.ndarray]:
        """World ``(yaw, pitch)`` of the axis (yaw from east CCW, pitch < 0 down) and the
        world ← sensor rotation, for a body attitude ``[roll, pitch, yaw]``."""
        R = rotation_world_body(attitude) @ self.rotation_body_sensor()
        a = R[:, 0]
        return math.atan2(a[1], a[0]), math.asin(max(-1.0, min(1.0, a[2]))), R


@dataclass(frozen=True)
class UVSources:
    """Everything that radiates in the sensor's band: positions (M, 3) ENU, intensity (M,)."""

    positions: np.ndarray
    intensity: np.ndarray
    flicker: np.ndarray  # relative std (fires), 0 for steady sources
    lobe: np.ndarray  # glint lobe width (rad); inf = isotropic
    mirror: np.ndarray  # (M, 3) unit mirror direction of the sun (glints), else zeros
    start: np.ndarray  # time each source starts radiating
    names: tuple[str, ...]
    is_fire: np.ndarray  # bool (M,)


def uv_sources(scenario: Scenario, ground_height: HeightFn) -> UVSources:
    """Collect the UV sources of a scenario; ``ground_height(e, n)`` gives terrain heights."""
    sun = scenario.sun_direction
    mirror = np.array([-sun[0], -sun[1], sun[2]])  # sunlight reflected by a level surface
    pos, inten, flick, lobe, mir, start, names, fire = [], [], [], [], [], [], [], []
    for f in scenario.fires:
        z = float(ground_height(np.array([f.position[0]]), np.array([f.position[1]]))[0])
        pos.append([f.position[0], f.position[1], z + 0.5 * f.flame_height])
        inten.append(f.intensity)
        flick.append(f.flicker)
        lobe.append(np.inf)
        mir.append(np.zeros(3))
        start.append(f.start)
        names.append(f.name)
        fire.append(True)
    for d in scenario.distractors:
        if "uv" not in d.sensors:
            continue
        z = float(ground_height(np.array([d.position[0]]), np.array([d.position[1]]))[0])
        pos.append([d.position[0], d.position[1], z + d.height])
        inten.append(d.intensity)
        flick.append(0.05 if d.kind == "engine" else 0.0)
        glint = d.kind == "glint"
        lobe.append(d.lobe if glint else np.inf)
        mir.append(mirror if glint else np.zeros(3))
        start.append(-np.inf)
        names.append(d.name)
        fire.append(False)
    return UVSources(
        positions=np.asarray(pos, np.float64).reshape(-1, 3),
        intensity=np.asarray(inten, np.float64),
        flicker=np.asarray(flick, np.float64),
        lobe=np.asarray(lobe, np.float64),
        mirror=np.asarray(mir, np.float64).reshape(-1, 3),
        start=np.asarray(start, np.float64),
        names=tuple(names),
        is_fire=np.asarray(fire, bool),
    )


def angular_gain(alpha: np.ndarray, beta: np.ndarray, h_ap: float, v_ap: float) -> np.ndarray:
    """Flat-topped response ``g`` of the module docstring, 0 outside the apertures."""
    gh = np.clip(1.0 - (2.0 * np.abs(alpha) / h_ap) ** 4, 0.0, None)
    gv = np.clip(1.0 - (2.0 * np.abs(beta) / v_ap) ** 4, 0.0, None)
    return gh * gv


def expected_radiation(
    model: FireSensorModel,
    sensor_pos: np.ndarray,
    R_world_sensor: np.ndarray,
    sources: UVSources,
    t: float,
    intensity_factor: np.ndarray | None = None,
) -> np.ndarray:
    """Noise-free radiation received from each source, shape (M,) (sum it for the reading)."""
    if sources.positions.shape[0] == 0:
        return np.zeros(0)
    v = sources.positions - np.asarray(sensor_pos, np.float64)
    d = np.maximum(np.linalg.norm(v, axis=1), 0.5)
    local = v @ R_world_sensor  # source directions in the sensor frame (x along the axis)
    alpha = np.arctan2(local[:, 1], local[:, 0])
    beta = np.arctan2(local[:, 2], np.hypot(local[:, 0], local[:, 1]))
    g = angular_gain(alpha, beta, model.h_aperture, model.v_aperture)
    g = np.where(local[:, 0] > 0, g, 0.0)
    # Glints: only near the mirror direction (direction from the source to the sensor).
    to_sensor = -v / d[:, None]
    cosang = np.clip(np.sum(to_sensor * sources.mirror, axis=1), -1.0, 1.0)
    ang = np.arccos(cosang)
    with np.errstate(invalid="ignore"):
        lobe = np.where(np.isinf(sources.lobe), 1.0, np.exp(-0.5 * (ang / sources.lobe) ** 2))
    inten = sources.intensity * lobe * (t >= sources.start)
    if intensity_factor is not None:
        inten = inten * intensity_factor
    return inten * g * np.exp(-d / model.attenuation_length) / d**2


def read_sensor(
    model: FireSensorModel,
    sensor_pos: np.ndarray,
    R_world_sensor: np.ndarray,
    sources: UVSources,
    t: float,
    rng: np.random.Generator,
) -> tuple[float, bool, np.ndarray]:
    """One reading: ``(value, detection, per-source contributions)`` (module docstring)."""
    m = sources.positions.shape[0]
    factor = np.maximum(0.0, 1.0 + sources.flicker * rng.standard_normal(m))
    contrib = expected_radiation(model, sensor_pos, R_world_sensor, sources, t, factor)
    value = model.background + float(contrib.sum()) + model.noise_std * float(rng.standard_normal())
    if model.spike_rate and rng.random() < model.spike_rate:
        value += model.threshold * (1.0 + 2.0 * rng.random())
    return value, bool(value > model.threshold), contrib


def pass_reading(
    model: FireSensorModel,
    altitude: float,
    offset: float,
    intensity: float,
    *,
    spacing_along: float = 10.0,
    flame_centre: float = 0.5,
) -> float:
    """Best noise-free reading of a level pass over flat ground, ``offset`` m beside a fire.

    The sensor flies a straight leg at ``altitude`` m above the fire's base, wings level,
    reading every ``spacing_along`` m (Marvin: 5 m/s × 2 s); the value is the largest
    expected reading over the pass (every phase of the reading grid), background excluded.
    It is what the sweep planner needs (docs/sim.md, "Sweep altitude"): a fire is found on a
    pass when this clears the threshold with room for the flicker.

    Examples
    --------
    >>> m = FireSensorModel()
    >>> round(pass_reading(m, 40.0, 0.0, 2400.0), 2)  # 0.2 × Lousã's fire under a 40 m leg
    0.88
    >>> pass_reading(m, 30.0, 0.0, 2400.0) > 1.5 * m.threshold  # the same under a 30 m leg
    True
    """
    if altitude <= 0 or spacing_along <= 0:
        raise ValueError("altitude and spacing_along must be positive")
    reach = model.max_range + altitude
    along = np.arange(-reach, reach, spacing_along / 5.0)  # five phases of the reading grid
    # the sensor stays at the origin and the fire moves past it: one source per position
    rel = np.column_stack(
        [np.full(along.size, -float(offset)), -along, np.full(along.size, flame_centre - altitude)]
    )
    n = along.size
    sources = UVSources(
        positions=rel,
        intensity=np.full(n, float(intensity)),
        flicker=np.zeros(n),
        lobe=np.full(n, np.inf),
        mirror=np.zeros((n, 3)),
        start=np.full(n, -np.inf),
        names=("fire",) * n,
        is_fire=np.ones(n, bool),
    )
    _, _, R = model.axis_world(np.array([0.0, 0.0, math.pi / 2]))  # flying north
    return float(expected_radiation(model, np.zeros(3), R, sources, 0.0).max())
