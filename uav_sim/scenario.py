"""Scenario files: the simulated world of one mission, read from TOML (see docs/scenario.md).

A scenario gives the area and its UTM origin, the terrain (a DEM file or seeded generated relief),
land cover polygons (grass, trees, a concrete apron, bare rock), the fires (position, size,
intensity, flicker) and the distractors that fool each sensor the way real ones do (paper §5:
the Lousã fire-sensor sweep raised two false alarms besides the controlled fire):

- ``uv``: sun glint off metal surfaces and hot engines, seen by Marvin's UV fire sensor;
- ``ir``: sun-heated rocks and roofs, bright in the 7-14 µm non-thermal camera;
- ``visual``: red/orange objects whose colour overlaps flame edges.

Everything here is plain data (frozen dataclasses); the file's schema, with every table, key,
unit and bound, is :mod:`uav_sim.scenario_file`, and a bad file raises :class:`ScenarioError`
naming the file, the table and the key that is wrong (an unknown one included). All positions
are local ENU metres from the UTM origin; angles in the file are in degrees (the edge), radians
inside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, get_args

import numpy as np

from comets_core.config import ConfigError, parse_document, tomllib
from uav_sim.scenario_file import (
    CoverKind,
    DistractorKind,
    DistractorSensor,
    ScenarioDocument,
    VehicleType,
)

#: Land-cover kind → code in the cover raster (``uav_sim.appearance``), in the schema's order.
COVER_CODES = {kind: code for code, kind in enumerate(get_args(CoverKind))}
DISTRACTOR_SENSORS = get_args(DistractorSensor)
DISTRACTOR_KINDS = get_args(DistractorKind)
VEHICLE_TYPES = get_args(VehicleType)
_BUILTIN = Path(__file__).resolve().parent / "scenarios"  # shipped as package data


class ScenarioError(ConfigError):
    """A scenario file is invalid; the text names the file, the table, the key and the reason."""


# ----------------------------------------------------------------------------- data classes


@dataclass(frozen=True)
class Area:
    """The mission area: a rectangle in local ENU metres, and the UTM origin of (0, 0)."""

    utm_zone: int
    utm_north: bool
    origin_e: float  # UTM easting of local E = 0
    origin_n: float  # UTM northing of local N = 0
    e_min: float
    e_max: float
    n_min: float
    n_max: float

    @property
    def size(self) -> tuple[float, float]:
        return (self.e_max - self.e_min, self.n_max - self.n_min)

    def contains(self, e: np.ndarray | float, n: np.ndarray | float) -> np.ndarray:
        e, n = np.asarray(e), np.asarray(n)
        return (e >= self.e_min) & (e <= self.e_max) & (n >= self.n_min) & (n <= self.n_max)


@dataclass(frozen=True)
class Terrain:
    """Either ``dem_file`` (``.npz``/``.asc`` read by :func:`comets_core.dem.load_dem`) or relief.

    Generated relief: a seeded fractal surface of standard deviation ``relief_std`` metres and
    dominant wavelength ``relief_scale`` metres, plus a plane of slopes ``slope`` (dh/dE, dh/dN),
    shifted so the terrain under the first fire is at ``base_height``; polygons of cover
    ``flatten`` (the apron) are levelled. ``margin`` metres of terrain surround the area so
    oblique cameras see a horizon rather than a cliff.
    """

    dem_file: str | None = None
    base_height: float = 200.0
    relief_std: float = 4.0
    relief_scale: float = 150.0
    slope: tuple[float, float] = (0.0, 0.0)
    resolution: float = 1.0
    margin: float = 250.0
    height_std: float = 0.5  # DEM error (1 sigma, m) advertised to geolocation
    flatten: tuple[str, ...] = ("concrete",)


@dataclass(frozen=True)
class CoverPolygon:
    name: str
    kind: str  # key of COVER_CODES
    polygon: np.ndarray  # (N, 2) E, N


@dataclass(frozen=True)
class Fire:
    """A fire: base disc of ``radius`` m on the terrain, flames ``flame_height`` m tall.

    ``intensity`` scales UV radiation (fire-sensor units at 1 m on axis) and ``flicker`` is the
    relative standard deviation of its fluctuation (flame height and radiation).
    """

    name: str
    position: np.ndarray  # [E, N]; U comes from the terrain
    radius: float
    flame_height: float
    intensity: float
    flicker: float
    start: float = 0.0  # mission time at which it is burning


@dataclass(frozen=True)
class Distractor:
    """Something that is not a fire but fools one or more sensors.

    ``kind``: ``glint`` (specular sun reflection: seen only near the mirror direction, lobe of
    ``lobe`` rad around it), ``engine`` (isotropic hot exhaust), ``rock``/``roof`` (sun-heated,
    bright in IR), ``object`` (red/orange, visual). ``polygon`` (if given) is its footprint,
    else a disc of ``radius``.
    """

    name: str
    kind: str
    sensors: tuple[str, ...]
    position: np.ndarray  # [E, N]
    radius: float
    intensity: float = 0.0  # UV strength (fire-sensor units), used when "uv" in sensors
    lobe: float = math.radians(30.0)
    height: float = 1.0  # m above terrain (UV source height)
    polygon: np.ndarray | None = None


@dataclass(frozen=True)
class VehicleSpec:
    """A vehicle in the scenario: its preset ``type`` and where it starts (E, N, height AGL)."""

    name: str
    type: str
    start: np.ndarray  # [E, N, height above terrain]
    yaw: float = 0.0
    seed_offset: int = 0


@dataclass(frozen=True)
class Scenario:
    name: str
    seed: int
    area: Area
    terrain: Terrain
    cover: tuple[CoverPolygon, ...]
    fires: tuple[Fire, ...]
    distractors: tuple[Distractor, ...]
    vehicles: tuple[VehicleSpec, ...]
    sun_azimuth: float  # rad, clockwise from north (compass)
    sun_elevation: float  # rad
    wind: np.ndarray  # [vE, vN] m/s, the velocity of the air
    search_altitude: float = 30.0  # m AGL for the fire-sensor sweep (docs/sim.md)
    search_spacing: float = 30.0  # m between lawnmower legs
    sweep_first: bool = False  # confirm alarms only after the whole sweep (ControlCentre)
    patrol_budget: float = 0.0  # s of mission time during which new patrol sweeps start
    revisit_period: float = 0.0  # s between the starts of two patrol sweeps (0: back to back)
    priority_areas: tuple[tuple[float, float, float, float], ...] = ()  # (e0, e1, n0, n1) first
    patrol_stagger: float = 0.5  # fraction of the spacing every other pass shifts its legs east
    observe_each_fire: bool = True  # orbit every confirmed fire in turn (uav_sim.observation)
    observe_dwell: float = 60.0  # s per fire of that round; the mission sets its observe_time
    source: str = ""

    @property
    def sun_direction(self) -> np.ndarray:
        """Unit vector from the ground towards the sun, ENU."""
        az, el = self.sun_azimuth, self.sun_elevation
        return np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])

    def vehicle(self, name: str) -> VehicleSpec:
        for v in self.vehicles:
            if v.name == name:
                return v
        raise KeyError(f"scenario {self.name!r} has no vehicle {name!r}")


# ----------------------------------------------------------------------------- parsing


def parse_scenario(
    doc: dict[str, Any], *, source: str = "", base_dir: Path | None = None
) -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML document, validated against
    :class:`uav_sim.scenario_file.ScenarioDocument`; :class:`ScenarioError` names the file
    (``source``), the table and the key."""
    try:
        d = parse_document(ScenarioDocument, doc, source)
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from None
    a, t = d.area, d.terrain
    area = Area(
        utm_zone=a.utm_zone,
        utm_north=a.utm_hemisphere == "N",
        origin_e=a.origin_e,
        origin_n=a.origin_n,
        e_min=a.e_min,
        e_max=a.e_max,
        n_min=a.n_min,
        n_max=a.n_max,
    )
    dem_file = t.dem_file
    if dem_file is not None and base_dir is not None and not Path(dem_file).is_absolute():
        dem_file = str(base_dir / dem_file)
    terrain = Terrain(
        dem_file=dem_file,
        base_height=t.base_height,
        relief_std=t.relief_std,
        relief_scale=t.relief_scale,
        slope=t.slope,
        resolution=t.resolution,
        margin=t.margin,
        height_std=t.height_std,
        flatten=t.flatten,
    )
    cover = tuple(
        CoverPolygon(c.name if c.name is not None else c.kind, c.kind, np.array(c.polygon))
        for c in d.cover
    )
    fires = tuple(
        Fire(
            name=f.name if f.name is not None else f"fire{i}",
            position=np.array(f.position),
            radius=f.radius,
            flame_height=f.flame_height,
            intensity=f.intensity,
            flicker=f.flicker,
            start=f.start,
        )
        for i, f in enumerate(d.fires)
    )
    distractors = tuple(
        Distractor(
            name=x.name if x.name is not None else f"{x.kind}{i}",
            kind=x.kind,
            sensors=x.sensors,
            position=np.array(x.position),
            radius=x.radius,
            intensity=x.intensity,
            lobe=math.radians(x.lobe_deg),
            height=x.height,
            polygon=None if x.polygon is None else np.array(x.polygon),
        )
        for i, x in enumerate(d.distractors)
    )
    vehicles = tuple(
        VehicleSpec(
            name=v.name if v.name is not None else v.type,
            type=v.type,
            start=np.array(v.start),
            yaw=math.radians(v.yaw_deg),
            seed_offset=i,
        )
        for i, v in enumerate(d.vehicles)
    )
    wind_to = math.radians(d.wind.to_deg)  # compass direction it blows to
    return Scenario(
        name=d.scenario.name,
        seed=d.scenario.seed,
        area=area,
        terrain=terrain,
        cover=cover,
        fires=fires,
        distractors=distractors,
        vehicles=vehicles,
        sun_azimuth=math.radians(d.sun.azimuth_deg),
        sun_elevation=math.radians(d.sun.elevation_deg),
        wind=np.array([d.wind.speed * math.sin(wind_to), d.wind.speed * math.cos(wind_to)]),
        search_altitude=d.search.altitude,
        search_spacing=d.search.spacing,
        sweep_first=d.search.sweep_first,
        patrol_budget=d.search.patrol_budget,
        revisit_period=d.search.revisit_period,
        priority_areas=d.search.priority_areas,
        patrol_stagger=d.search.patrol_stagger,
        observe_each_fire=d.search.observe_each_fire,
        source=source,
    )


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Read a scenario TOML file, or a built-in scenario by name (e.g. ``"lousa"``)."""
    p = Path(path_or_name)
    if p.suffix != ".toml" and not p.exists():
        ref = _BUILTIN / f"{path_or_name}.toml"
        if not ref.is_file():
            raise ScenarioError(f"no scenario file or built-in scenario named {path_or_name!r}")
        text, base = ref.read_text(), None
        source = f"builtin:{path_or_name}"
    else:
        try:
            text = p.read_bytes().decode("utf-8")
        except OSError as exc:
            raise ScenarioError(f"cannot read scenario {p}: {exc}") from None
        except UnicodeDecodeError as exc:
            raise ScenarioError(f"{p}: not valid TOML (not UTF-8: {exc})") from None
        base, source = p.parent, str(p)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML ({exc})") from None
    return parse_scenario(doc, source=source, base_dir=base)


def builtin_scenarios() -> list[str]:
    return sorted(f.stem for f in _BUILTIN.glob("*.toml"))
