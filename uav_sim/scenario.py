"""Scenario files: the simulated world of one mission, read from TOML (see docs/scenario.md).

A scenario gives the area and its UTM origin, the terrain (a DEM file or seeded generated relief),
land cover polygons (grass, trees, a concrete apron, bare rock), the fires (position, size,
intensity, flicker) and the distractors that fool each sensor the way real ones do (paper §5:
the Lousã fire-sensor sweep raised two false alarms besides the controlled fire):

- ``uv``: sun glint off metal surfaces and hot engines, seen by Marvin's UV fire sensor;
- ``ir``: sun-heated rocks and roofs, bright in the 7-14 µm non-thermal camera;
- ``visual``: red/orange objects whose colour overlaps flame edges.

Everything here is plain data (frozen dataclasses) plus validation: a bad file raises
:class:`ScenarioError` naming the table and field that is wrong. All positions are local ENU
metres from the UTM origin; angles in the file are in degrees (the edge), radians inside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the same parser as a package
    import tomli as tomllib  # type: ignore[no-redef]

COVER_CODES = {"grass": 0, "trees": 1, "concrete": 2, "rock": 3}
DISTRACTOR_SENSORS = ("uv", "ir", "visual")
DISTRACTOR_KINDS = ("glint", "engine", "rock", "roof", "object")
VEHICLE_TYPES = ("marvin", "heliv", "karma")
_BUILTIN = Path(__file__).resolve().parent / "scenarios"  # shipped as package data


class ScenarioError(ValueError):
    """A scenario file is invalid; the text names the table/field and the reason."""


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
    search_altitude: float = 40.0  # m AGL for the fire-sensor sweep
    search_spacing: float = 40.0  # m between lawnmower legs
    sweep_first: bool = False  # confirm alarms only after the whole sweep (ControlCentre)
    patrol_budget: float = 0.0  # s of mission time during which new patrol sweeps start
    revisit_period: float = 0.0  # s between the starts of two patrol sweeps (0: back to back)
    priority_areas: tuple[tuple[float, float, float, float], ...] = ()  # (e0, e1, n0, n1) first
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


def _num(d: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    if key not in d:
        if default is None:
            raise ScenarioError(f"{where}: missing field {key!r}")
        return float(default)
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ScenarioError(f"{where}.{key}: expected a finite number, got {v!r}")
    return float(v)


def _positive(d: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    v = _num(d, key, where, default)
    if v <= 0:
        raise ScenarioError(f"{where}.{key}: must be positive, got {v}")
    return v


def _nonneg(d: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    v = _num(d, key, where, default)
    if v < 0:
        raise ScenarioError(f"{where}.{key}: must be >= 0, got {v}")
    return v


def _flag(d: dict[str, Any], key: str, where: str, default: bool = False) -> bool:
    v = d.get(key, default)
    if not isinstance(v, bool):
        raise ScenarioError(f"{where}.{key}: expected true or false, got {v!r}")
    return v


def _point(d: dict[str, Any], key: str, where: str, n: int = 2) -> np.ndarray:
    if key not in d:
        raise ScenarioError(f"{where}: missing field {key!r}")
    try:
        arr = np.asarray(d[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise ScenarioError(f"{where}.{key}: expected {n} numbers") from None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ScenarioError(f"{where}.{key}: expected {n} finite numbers, got {d[key]!r}")
    return arr


def _polygon(value: Any, where: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ScenarioError(f"{where}.polygon: expected a list of [E, N] pairs") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 3 or not np.all(np.isfinite(arr)):
        raise ScenarioError(f"{where}.polygon: expected at least 3 finite [E, N] pairs")
    return arr


def _priority_areas(value: Any, area: Area) -> tuple[tuple[float, float, float, float], ...]:
    """``[search] priority_areas = [[e_min, e_max, n_min, n_max], ...]`` inside the area."""
    out = []
    if not isinstance(value, list):
        raise ScenarioError(
            "search.priority_areas: expected a list of [e_min, e_max, n_min, n_max]"
        )
    for i, r in enumerate(value):
        try:
            e0, e1, n0, n1 = (float(x) for x in r)
        except (TypeError, ValueError):
            raise ScenarioError(f"search.priority_areas[{i}]: expected 4 numbers") from None
        if not (area.e_min <= e0 < e1 <= area.e_max and area.n_min <= n0 < n1 <= area.n_max):
            raise ScenarioError(f"search.priority_areas[{i}]: not a rectangle inside the area")
        out.append((e0, e1, n0, n1))
    return tuple(out)


def _table(doc: dict[str, Any], key: str) -> dict[str, Any]:
    v = doc.get(key, {})
    if not isinstance(v, dict):
        raise ScenarioError(f"[{key}]: expected a table")
    return v


def _tables(doc: dict[str, Any], key: str) -> list[dict[str, Any]]:
    v = doc.get(key, [])
    if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
        raise ScenarioError(f"[[{key}]]: expected an array of tables")
    return v


def parse_scenario(
    doc: dict[str, Any], *, source: str = "", base_dir: Path | None = None
) -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML document, validating every field."""
    head = _table(doc, "scenario")
    name = head.get("name", "scenario")
    if not isinstance(name, str) or not name:
        raise ScenarioError("scenario.name: expected a non-empty string")
    seed = head.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise ScenarioError("scenario.seed: expected an integer")

    a = _table(doc, "area")
    zone = a.get("utm_zone")
    if not isinstance(zone, int) or not 1 <= zone <= 60:
        raise ScenarioError("area.utm_zone: expected an integer 1..60")
    hemi = a.get("utm_hemisphere", "N")
    if hemi not in ("N", "S"):
        raise ScenarioError("area.utm_hemisphere: expected 'N' or 'S'")
    area = Area(
        utm_zone=zone,
        utm_north=hemi == "N",
        origin_e=_num(a, "origin_e", "area"),
        origin_n=_num(a, "origin_n", "area"),
        e_min=_num(a, "e_min", "area"),
        e_max=_num(a, "e_max", "area"),
        n_min=_num(a, "n_min", "area"),
        n_max=_num(a, "n_max", "area"),
    )
    if area.e_max <= area.e_min or area.n_max <= area.n_min:
        raise ScenarioError("area: e_max/n_max must exceed e_min/n_min")

    t = _table(doc, "terrain")
    dem_file = t.get("dem_file")
    if dem_file is not None:
        if not isinstance(dem_file, str):
            raise ScenarioError("terrain.dem_file: expected a path string")
        if base_dir is not None and not Path(dem_file).is_absolute():
            dem_file = str(base_dir / dem_file)
    slope = t.get("slope", [0.0, 0.0])
    slope_arr = _point({"slope": slope}, "slope", "terrain")
    flatten = t.get("flatten", ["concrete"])
    if not isinstance(flatten, list) or any(f not in COVER_CODES for f in flatten):
        raise ScenarioError(f"terrain.flatten: expected cover kinds among {sorted(COVER_CODES)}")
    terrain = Terrain(
        dem_file=dem_file,
        base_height=_num(t, "base_height", "terrain", 200.0),
        relief_std=_nonneg(t, "relief_std", "terrain", 4.0),
        relief_scale=_positive(t, "relief_scale", "terrain", 150.0),
        slope=(float(slope_arr[0]), float(slope_arr[1])),
        resolution=_positive(t, "resolution", "terrain", 1.0),
        margin=_nonneg(t, "margin", "terrain", 250.0),
        height_std=_positive(t, "height_std", "terrain", 0.5),
        flatten=tuple(flatten),
    )

    cover = []
    for i, c in enumerate(_tables(doc, "cover")):
        where = f"cover[{i}]"
        kind = c.get("kind")
        if kind not in COVER_CODES:
            raise ScenarioError(f"{where}.kind: {kind!r} not one of {', '.join(COVER_CODES)}")
        cover.append(
            CoverPolygon(str(c.get("name", kind)), kind, _polygon(c.get("polygon"), where))
        )

    fires = []
    for i, f in enumerate(_tables(doc, "fires")):
        where = f"fires[{i}]"
        fires.append(
            Fire(
                name=str(f.get("name", f"fire{i}")),
                position=_point(f, "position", where),
                radius=_positive(f, "radius", where),
                flame_height=_nonneg(f, "flame_height", where, 0.0),
                intensity=_positive(f, "intensity", where),
                flicker=_nonneg(f, "flicker", where, 0.0),
                start=_num(f, "start", where, 0.0),
            )
        )

    distractors = []
    for i, d in enumerate(_tables(doc, "distractors")):
        where = f"distractors[{i}]"
        kind = d.get("kind")
        if kind not in DISTRACTOR_KINDS:
            raise ScenarioError(f"{where}.kind: {kind!r} not one of {', '.join(DISTRACTOR_KINDS)}")
        sensors = d.get("sensors")
        if (
            not isinstance(sensors, list)
            or not sensors
            or any(s not in DISTRACTOR_SENSORS for s in sensors)
        ):
            raise ScenarioError(
                f"{where}.sensors: expected a non-empty list of {DISTRACTOR_SENSORS}"
            )
        poly = d.get("polygon")
        distractors.append(
            Distractor(
                name=str(d.get("name", f"{kind}{i}")),
                kind=kind,
                sensors=tuple(sensors),
                position=_point(d, "position", where),
                radius=_positive(d, "radius", where, 1.0),
                intensity=_nonneg(d, "intensity", where, 0.0),
                lobe=math.radians(_positive(d, "lobe_deg", where, 30.0)),
                height=_nonneg(d, "height", where, 1.0),
                polygon=None if poly is None else _polygon(poly, where),
            )
        )
        if "uv" in sensors and distractors[-1].intensity <= 0:
            raise ScenarioError(f"{where}.intensity: a 'uv' distractor needs intensity > 0")

    vehicles = []
    for i, v in enumerate(_tables(doc, "vehicles")):
        where = f"vehicles[{i}]"
        vtype = v.get("type")
        if vtype not in VEHICLE_TYPES:
            raise ScenarioError(f"{where}.type: {vtype!r} not one of {', '.join(VEHICLE_TYPES)}")
        vname = v.get("name", vtype)
        if not isinstance(vname, str) or not vname.isidentifier():
            raise ScenarioError(f"{where}.name: expected an identifier-like name")
        vehicles.append(
            VehicleSpec(
                name=vname,
                type=vtype,
                start=_point(v, "start", where, 3),
                yaw=math.radians(_num(v, "yaw_deg", where, 0.0)),
                seed_offset=i,
            )
        )
    if len({v.name for v in vehicles}) != len(vehicles):
        raise ScenarioError("vehicles: names must be unique")

    sun = _table(doc, "sun")
    wind = _table(doc, "wind")
    wind_speed = _nonneg(wind, "speed", "wind", 0.0)
    wind_to = math.radians(_num(wind, "to_deg", "wind", 0.0))  # compass direction it blows to
    search = _table(doc, "search")
    elevation = _num(sun, "elevation_deg", "sun", 45.0)
    if not 0.0 < elevation <= 90.0:
        raise ScenarioError("sun.elevation_deg: expected a value in (0, 90]")
    return Scenario(
        name=name,
        seed=seed,
        area=area,
        terrain=terrain,
        cover=tuple(cover),
        fires=tuple(fires),
        distractors=tuple(distractors),
        vehicles=tuple(vehicles),
        sun_azimuth=math.radians(_num(sun, "azimuth_deg", "sun", 180.0)),
        sun_elevation=math.radians(elevation),
        wind=np.array([wind_speed * math.sin(wind_to), wind_speed * math.cos(wind_to)]),
        search_altitude=_positive(search, "altitude", "search", 40.0),
        search_spacing=_positive(search, "spacing", "search", 40.0),
        sweep_first=_flag(search, "sweep_first", "search"),
        patrol_budget=_nonneg(search, "patrol_budget", "search", 0.0),
        revisit_period=_nonneg(search, "revisit_period", "search", 0.0),
        priority_areas=_priority_areas(search.get("priority_areas", []), area),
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
            text = p.read_text()
        except OSError as exc:
            raise ScenarioError(f"cannot read scenario {p}: {exc}") from None
        base, source = p.parent, str(p)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML ({exc})") from None
    return parse_scenario(doc, source=source, base_dir=base)


def builtin_scenarios() -> list[str]:
    return sorted(f.stem for f in _BUILTIN.glob("*.toml"))
