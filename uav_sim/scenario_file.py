"""The scenario file's schema (docs/scenario.md): every table and key, with units and bounds.

A scenario TOML is validated against :class:`ScenarioDocument` (pydantic, ``extra="forbid"``),
so a misspelled table (``[[fire]]``) or key is refused with the file, the table and the key
named, instead of running a mission without the fire. :func:`uav_sim.scenario.parse_scenario`
then builds the in-memory :class:`uav_sim.scenario.Scenario` from it (local ENU metres, angles
converted from the file's degrees to radians).

Examples
--------
>>> from uav_sim.scenario_file import FireTable
>>> FireTable(position=(1.0, 2.0), radius=1.5, intensity=400.0).flame_height
0.0
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from comets_core.config import Flag, Integer, NonNegativeReal, PositiveReal, Real, StrictModel

__all__ = [
    "AreaTable",
    "CoverTable",
    "DistractorTable",
    "FireTable",
    "ScenarioDocument",
    "ScenarioTable",
    "SearchTable",
    "SunTable",
    "TerrainTable",
    "VehicleTable",
    "WindTable",
]

CoverKind = Literal["grass", "trees", "concrete", "rock"]
DistractorKind = Literal["glint", "engine", "rock", "roof", "object"]
DistractorSensor = Literal["uv", "ir", "visual"]
VehicleType = Literal["marvin", "heliv", "karma"]
#: [E, N] in local ENU metres.
Point2 = tuple[Real, Real]
#: A polygon: at least three [E, N] vertices, local ENU metres.
Polygon = Annotated[list[Point2], Field(min_length=3)]


class ScenarioTable(StrictModel):
    """``[scenario]``: the mission's name and seed."""

    name: Annotated[str, Field(min_length=1)] = Field("scenario", description="mission name")
    seed: Integer = Field(0, description="seeds every random stream of the simulated world")
    description: str = Field("", description="free text (shown nowhere but in the file)")


class AreaTable(StrictModel):
    """``[area]``: the search area, local ENU metres from the UTM origin."""

    utm_zone: Annotated[int, Field(ge=1, le=60, strict=True)] = Field(
        description="UTM zone of the origin (Lousã: 29)"
    )
    utm_hemisphere: Literal["N", "S"] = Field("N", description="UTM hemisphere")
    origin_e: Real = Field(description="m: UTM easting of local E = 0")
    origin_n: Real = Field(description="m: UTM northing of local N = 0")
    e_min: Real = Field(description="m: west edge of the area")
    e_max: Real = Field(description="m: east edge of the area")
    n_min: Real = Field(description="m: south edge of the area")
    n_max: Real = Field(description="m: north edge of the area")

    @model_validator(mode="after")
    def _not_empty(self) -> AreaTable:
        if self.e_max <= self.e_min or self.n_max <= self.n_min:
            raise ValueError("e_max/n_max must exceed e_min/n_min")
        return self


class TerrainTable(StrictModel):
    """``[terrain]``: a DEM file, or generated relief (docs/scenario.md)."""

    dem_file: str | None = Field(
        None, description=".npz/.asc DEM, relative to the scenario file; else generated relief"
    )
    base_height: Real = Field(200.0, description="m: terrain height under the first fire")
    relief_std: NonNegativeReal = Field(4.0, description="m: std of the fractal relief")
    relief_scale: PositiveReal = Field(150.0, description="m: dominant wavelength of the relief")
    slope: Point2 = Field((0.0, 0.0), description="(dh/dE, dh/dN): plane added to the relief")
    resolution: PositiveReal = Field(1.0, description="m: DEM cell")
    margin: NonNegativeReal = Field(250.0, description="m of terrain generated around the area")
    height_std: PositiveReal = Field(0.5, description="m: DEM error advertised to geolocation")
    flatten: tuple[CoverKind, ...] = Field(
        ("concrete",), description="cover kinds whose polygons are levelled"
    )


class SunTable(StrictModel):
    """``[sun]``: shading, IR heating and glint geometry."""

    azimuth_deg: Real = Field(180.0, description="deg, compass (clockwise from north)")
    elevation_deg: Annotated[float, Field(gt=0.0, le=90.0, strict=True)] = Field(
        45.0, description="deg above the horizon, in (0, 90]"
    )


class WindTable(StrictModel):
    """``[wind]``: the air's velocity."""

    speed: NonNegativeReal = Field(0.0, description="m/s")
    to_deg: Real = Field(0.0, description="deg, compass direction the air moves towards")


class SearchTable(StrictModel):
    """``[search]``: the fire-sensor sweep (see :class:`uav_sim.control_config`)."""

    altitude: PositiveReal = Field(30.0, description="m AGL of the sweep")
    spacing: PositiveReal = Field(30.0, description="m between lawnmower legs")
    sweep_first: Flag = Field(False, description="confirm alarms only after the whole sweep")
    patrol_budget: NonNegativeReal = Field(
        0.0, description="s of mission time during which new patrol sweeps start (0: one sweep)"
    )
    revisit_period: NonNegativeReal = Field(
        0.0, description="s between the starts of two patrol sweeps (0: back to back)"
    )
    priority_areas: tuple[tuple[Real, Real, Real, Real], ...] = Field(
        (), description="[[e_min, e_max, n_min, n_max], …] m: swept first in every pass"
    )
    patrol_stagger: Annotated[NonNegativeReal, Field(lt=1.0)] = Field(
        0.5, description="fraction of the spacing every other patrol pass shifts its legs east"
    )
    observe_each_fire: Flag = Field(
        True,
        description="orbit every confirmed fire in turn, the mission's observe_time each; "
        "false: the first confirmed fire only (paper §5.3)",
    )


class CoverTable(StrictModel):
    """``[[cover]]``: a land-cover polygon, painted in file order over grass."""

    name: str | None = Field(None, description="default: the kind")
    kind: CoverKind = Field(description="grass, trees, concrete or rock")
    polygon: Polygon = Field(description="[[E, N], …] m")


class FireTable(StrictModel):
    """``[[fires]]``: a fire, a burning disc on the terrain with flames above it."""

    name: str | None = Field(None, description="default: fireN")
    position: Point2 = Field(description="[E, N] m of the base centre (height: the terrain)")
    radius: PositiveReal = Field(description="m: burning base disc")
    flame_height: NonNegativeReal = Field(0.0, description="m: flame cone above the base")
    intensity: PositiveReal = Field(description="UV radiation at 1 m on the sensor axis")
    flicker: NonNegativeReal = Field(0.0, description="relative std of the fluctuation")
    start: Real = Field(0.0, description="s: mission time it starts burning")


class DistractorTable(StrictModel):
    """``[[distractors]]``: something that is not a fire but fools one or more sensors."""

    name: str | None = Field(None, description="default: kind + index")
    kind: DistractorKind = Field(description="glint, engine, rock, roof or object")
    sensors: Annotated[tuple[DistractorSensor, ...], Field(min_length=1)] = Field(
        description="the sensors it fools: uv, ir, visual"
    )
    position: Point2 = Field(description="[E, N] m")
    radius: PositiveReal = Field(1.0, description="m: footprint disc (unless polygon)")
    polygon: Polygon | None = Field(None, description="footprint instead of the disc")
    intensity: NonNegativeReal = Field(0.0, description="UV strength, needed when uv is fooled")
    lobe_deg: PositiveReal = Field(30.0, description="deg: a glint's lobe around the mirror ray")
    height: NonNegativeReal = Field(1.0, description="m: UV source height above the terrain")

    @model_validator(mode="after")
    def _uv_needs_intensity(self) -> DistractorTable:
        if "uv" in self.sensors and self.intensity <= 0:
            raise ValueError("intensity: a 'uv' distractor needs intensity > 0")
        return self


class VehicleTable(StrictModel):
    """``[[vehicles]]``: a vehicle of the fleet and where it starts."""

    name: str | None = Field(None, description="vehicle and node name (default: the type)")
    type: VehicleType = Field(description="preset: marvin, heliv or karma")
    start: tuple[Real, Real, Real] = Field(description="[E, N, height AGL] m")
    yaw_deg: Real = Field(0.0, description="deg: initial heading, from east counter-clockwise")

    @model_validator(mode="after")
    def _name_is_identifier(self) -> VehicleTable:
        if self.name is not None and not self.name.isidentifier():
            raise ValueError(f"name: expected an identifier-like name, got {self.name!r}")
        return self


class ScenarioDocument(StrictModel):
    """A whole scenario file: its tables (``[area]`` is required, the rest have defaults)."""

    scenario: ScenarioTable = Field(default_factory=ScenarioTable)
    area: AreaTable
    terrain: TerrainTable = Field(default_factory=TerrainTable)
    sun: SunTable = Field(default_factory=SunTable)
    wind: WindTable = Field(default_factory=WindTable)
    search: SearchTable = Field(default_factory=SearchTable)
    cover: list[CoverTable] = Field(default_factory=list)
    fires: list[FireTable] = Field(default_factory=list)
    distractors: list[DistractorTable] = Field(default_factory=list)
    vehicles: list[VehicleTable] = Field(default_factory=list)

    @model_validator(mode="after")
    def _consistent(self) -> ScenarioDocument:
        names = [v.name or v.type for v in self.vehicles]
        if len(set(names)) != len(names):
            raise ValueError("vehicles: names must be unique")
        a = self.area
        for i, (e0, e1, n0, n1) in enumerate(self.search.priority_areas):
            if not (a.e_min <= e0 < e1 <= a.e_max and a.n_min <= n0 < n1 <= a.n_max):
                raise ValueError(f"search.priority_areas[{i}]: not a rectangle inside the area")
        return self
