"""Scripted, seeded inputs for DACLE: camera views, fire-sensor passes and the §5 story.

Pure generators of the messages DACLE consumes (no image processing, no blackboard): used by
the tests, the benchmarks and ``comets dacle --story``. The story follows paper §5: Marvin
searches the 310 × 400 m area with its fire sensor and three alarms appear (one true fire, two
hot spots that fool the fire sensor); then Heliv's infrared camera looks at each alarm and sees
only the true one (Figures 15-17).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from comets_core.dem import DEM
from comets_core.frames import camera_pose, pan_tilt_towards, pinhole_K, project
from comets_core.messages import CameraInfo, FireMeasure, FireSensorReading, Measures, View

IR_PD, IR_PF = 1.0, 0.089  # Table I, infrared


def ir_camera(width: int = 320, height: int = 240, hfov: float = math.radians(40.0)) -> CameraInfo:
    """A distortion-free infrared camera."""
    return CameraInfo("ir", width, height, pinhole_K(width, height, hfov), np.zeros(5))


def look_at_view(
    t: float,
    uav: str,
    cam: str,
    position: np.ndarray,
    target: np.ndarray,
    camera: CameraInfo | None = None,
    *,
    frame_seq: int = 0,
    max_range: float = 500.0,
    pd: float = IR_PD,
    pf: float = IR_PF,
) -> View:
    """The :class:`View` of a level vehicle at ``position`` whose camera points at ``target``."""
    camera = camera or ir_camera()
    pos = np.asarray(position, dtype=np.float64)
    att = np.zeros(3)
    pan, tilt = pan_tilt_towards(pos, att, np.asarray(target, dtype=np.float64))
    R, C = camera_pose(pos, att, float(pan), float(tilt))
    return View(t, uav, cam, frame_seq, camera, C, R, max_range, pd, pf)


def nadir_reading(
    t: float, uav: str, position: np.ndarray, heading: float, detection: bool, **kw: float
) -> FireSensorReading:
    """A fire-sensor reading looking straight down (``pitch = -π/2``)."""
    return FireSensorReading(
        t=t,
        uav=uav,
        value=1.0 if detection else 0.0,
        detection=detection,
        position=np.asarray(position, dtype=np.float64),
        yaw=heading,
        pitch=kw.get("pitch", -math.pi / 2),
        max_range=kw.get("max_range", 60.0),
        h_aperture=kw.get("h_aperture", math.radians(40.0)),
        v_aperture=kw.get("v_aperture", math.radians(40.0)),
        position_cov=np.eye(3) * kw.get("position_sigma", 1.0) ** 2,
    )


@dataclass
class Story:
    """The §5 story: its messages in sensing-time order, and the ground truth."""

    fire: np.ndarray
    hot_spots: list[np.ndarray]
    messages: list[object] = field(default_factory=list)  # readings, then (Measures, View)
    search_end: float = 0.0
    dem: DEM | None = None
    grid_origin: tuple[float, float] = (0.0, 0.0)
    grid_shape: tuple[int, int] = (400, 310)


def section5_story(
    seed: int | np.random.Generator = 0,
    *,
    altitude: float = 40.0,
    line_spacing: float = 20.0,
    speed: float = 5.0,
    sensor_rate: float = 1.0,
    frames_per_alarm: int = 20,
    measure_sigma: tuple[float, float, float] = (3.0, 3.0, 1.0),
    sensor_pd: float = 0.9,
    sensor_pf: float = 0.01,
) -> Story:
    """Build the §5 story (module docstring), deterministic for a seed.

    The fire sensor (nadir, 40° apertures) detects with probability ``sensor_pd`` when a hot
    source is in its view and ``sensor_pf`` otherwise. Heliv orbits each alarm on a 90° arc at
    45 m, 35 m up (the mission's viewpoint), one infrared frame a second; the true fire gives one
    geolocated measure per frame
    (``measure_sigma`` per axis), the hot spots none (the IR segmentation rejects them).
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    fire = np.array([160.0, 230.0, 0.0])
    hot = [np.array([80.0, 120.0, 0.0]), np.array([245.0, 330.0, 0.0])]
    sources = [fire, *hot]
    dem = DEM(np.zeros((81, 63)), (0.0, 0.0), 5.0, 0.3)
    story = Story(fire=fire, hot_spots=hot, dem=dem)
    # --- search: lawnmower lines south-north, readings at sensor_rate
    t = 0.0
    dt = 1.0 / sensor_rate
    half = math.tan(math.radians(20.0))
    for k, e in enumerate(np.arange(10.0, 310.0, line_spacing)):
        ns = np.arange(0.0, 400.0, speed * dt)
        heading = math.pi / 2
        if k % 2:
            ns, heading = ns[::-1], -math.pi / 2
        for n in ns:
            pos = np.array([e, n, altitude])
            seen = any(
                abs(s[0] - e) <= half * altitude and abs(s[1] - n) <= half * altitude
                for s in sources
            )
            det = bool(rng.random() < (sensor_pd if seen else sensor_pf))
            story.messages.append(nadir_reading(t, "marvin", pos, heading, det))
            t += dt
    story.search_end = t
    # --- confirmation: Heliv's IR camera looks at each alarm from an orbit arc
    camera = ir_camera()
    seq = 0
    sig = np.asarray(measure_sigma, dtype=np.float64)
    C_m = np.diag(sig**2)
    t += 20.0
    for target in (hot[0], fire, hot[1]):
        start = rng.uniform(0, 2 * math.pi)
        for a in np.linspace(start, start + math.pi / 2, frames_per_alarm):
            pos = target + np.array([45.0 * math.cos(a), 45.0 * math.sin(a), 35.0])
            view = look_at_view(t, "heliv", "ir", pos, target, camera, frame_seq=seq)
            uv, front = project(fire[None], view.R_world_cam, view.position, camera.K)
            measures = []
            if front[0] and 0 <= uv[0, 0] < camera.width and 0 <= uv[0, 1] < camera.height:
                x = fire + rng.normal(size=3) * sig
                measures.append(FireMeasure(x, C_m.copy(), uv[0].copy(), 12.0))
            story.messages.append(
                (Measures(t, "heliv", "ir", seq, IR_PD, IR_PF, tuple(measures)), view)
            )
            seq += 1
            t += 1.0
    return story


def story_records(story: Story) -> list[Any]:
    """The story as blackboard-like records (``dacle.core.Inbound``) in publication order."""
    from comets_core import keys
    from dacle.core import Inbound

    out: list[Any] = []
    seq: dict[str, int] = {}

    def nxt(writer: str) -> int:
        seq[writer] = seq.get(writer, -1) + 1
        return seq[writer]

    for m in story.messages:
        if isinstance(m, FireSensorReading):
            out.append(Inbound(keys.uav_firesensor(m.uav), m.to_dict(), m.uav, nxt(m.uav)))
        else:
            meas, view = m
            w = f"aiip-{meas.uav}-{meas.cam}"
            out.append(Inbound(keys.aiip_measures(meas.uav, meas.cam), meas.to_dict(), w, nxt(w)))
            out.append(Inbound(keys.aiip_view(view.uav, view.cam), view.to_dict(), w, nxt(w)))
    return out
