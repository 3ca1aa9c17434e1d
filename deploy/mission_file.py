"""Mission files (``deploy/missions/*.toml``, format in docs/deploy.md): which scenario, which
seed and times, and where each AIIP runs (``on_board``: in the vehicle's host, or on the ground
station). :func:`load_mission_file` reads one; :class:`MissionFileError` names what is wrong.

The file is declared once, as :class:`MissionDocument` (pydantic, ``extra="forbid"``): to add a
table, add a field there (a :class:`comets_core.config.StrictModel` with its keys, units and
docs) and carry what the launcher needs into :class:`MissionFile` in :func:`load_mission_file`;
the parsed document also stays on ``MissionFile.document``.

``[links.<uav>]`` and ``[[faults]]`` (each UAV's emulated link, the faults to inject)
are validated by :mod:`deploy.links` (a profile name with overrides needs the profile first).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

from pydantic import Field, StringConstraints, model_validator

from comets_core.config import (
    ConfigError,
    Flag,
    Integer,
    PositiveReal,
    StrictModel,
    Text,
    parse_document,
    read_toml,
)
from deploy.links import Fault, LinkConfigError, LinkSpec, parse_fault, parse_link

__all__ = ["AiipPlacement", "MissionDocument", "MissionFile", "MissionFileError", "MissionTable"]

#: A plain word: it becomes part of blackboard keys and folder names.
PlainName = Annotated[str, StringConstraints(strict=True, min_length=1, pattern=r"^[^/*?#$ ]+$")]


class MissionFileError(ConfigError):
    """A mission file that cannot be used (the message names the file, the table and the key)."""


class MissionTable(StrictModel):
    """``[mission]``: what to run and for how long."""

    name: PlainName | None = Field(
        None, description="mission name, used as-is by --role deployments (default: file stem)"
    )
    scenario: Text = Field(
        description="built-in scenario name, or a TOML path relative to the file"
    )
    seed: Integer | None = Field(None, description="default: the scenario's; --seed overrides")
    observe_time: PositiveReal = Field(
        60.0,
        description="s of observation of each confirmed fire, once no alarm is tentative "
        "(the observation round, docs/sim.md)",
    )
    max_time: PositiveReal = Field(1800.0, description="s: mission time limit")
    speed: PositiveReal | None = Field(
        None, description="real-time multiple (absent: as fast as the nodes go)"
    )
    step: PositiveReal = Field(1.0, description="simulated s per lockstep step")


class AiipPlacement(StrictModel):
    """``[[aiip]]``: where one camera's AIIP runs."""

    uav: Text = Field(description="vehicle name")
    cam: Text = Field(description="camera name of that vehicle")
    on_board: Flag = Field(
        False, description="true: in the vehicle's host; false: on the ground station"
    )


class MissionDocument(StrictModel):
    """A whole mission file."""

    mission: MissionTable
    aiip: list[AiipPlacement] = Field(default_factory=list, description="AIIP placements")
    links: dict[str, dict] = Field(
        default_factory=dict,
        description="[links.<uav>]: profile and/or rate_bps, delay_s, ... (deploy.links.LinkSpec)",
    )
    faults: list[dict] = Field(
        default_factory=list,
        description="[[faults]]: kill = NODE, t, restart_after | partition = [UAVs], t, until",
    )

    @model_validator(mode="after")
    def _each_camera_once(self) -> MissionDocument:
        seen: set[tuple[str, str]] = set()
        for a in self.aiip:
            if (a.uav, a.cam) in seen:
                raise ValueError(f"aiip: {a.uav}/{a.cam} is listed twice")
            seen.add((a.uav, a.cam))
        return self


@dataclass(frozen=True)
class MissionFile:
    """A parsed mission file (docs/deploy.md), as the launcher uses it."""

    path: Path
    name: str
    scenario: str  # built-in name or an absolute scenario path
    seed: int | None = None
    observe_time: float = 60.0
    max_time: float = 1800.0
    speed: float | None = None
    step: float = 1.0
    on_board: dict[tuple[str, str], bool] = field(default_factory=dict)
    document: MissionDocument | None = None  # the validated file, every table of it
    links: dict[str, LinkSpec] = field(default_factory=dict)
    faults: tuple[Fault, ...] = ()


def load_mission_file(path: str | Path) -> MissionFile:
    """Read a mission file; :class:`MissionFileError` names the file, the table and the key."""
    path = Path(path)
    try:
        doc = parse_document(MissionDocument, read_toml(path), str(path))
    except ConfigError as exc:
        raise MissionFileError(str(exc)) from None
    try:
        links = {u: parse_link(f"links.{u}", t) for u, t in doc.links.items()}
        faults = tuple(parse_fault(f"faults #{i + 1}", f) for i, f in enumerate(doc.faults))
    except LinkConfigError as exc:
        raise MissionFileError(f"{path}: {exc}") from None
    m = doc.mission
    scenario = m.scenario
    if scenario.endswith(".toml"):
        sp = Path(scenario)
        scenario = str(sp if sp.is_absolute() else (path.parent / sp).resolve())
    return MissionFile(
        path=path.resolve(),
        name=m.name if m.name is not None else path.stem,
        scenario=scenario,
        seed=m.seed,
        observe_time=m.observe_time,
        max_time=m.max_time,
        speed=m.speed,
        step=m.step,
        on_board={(a.uav, a.cam): a.on_board for a in doc.aiip},
        document=doc,
        links=links,
        faults=faults,
    )
