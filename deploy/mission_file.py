"""Mission files (``deploy/missions/*.toml``, format in docs/deploy.md): which scenario, which
seed and times, and where each AIIP runs (``on_board``: in the vehicle's host, or on the ground
station). :func:`load_mission_file` reads one; :class:`MissionFileError` names what is wrong."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import tomllib


class MissionFileError(ValueError):
    """A mission file that cannot be used (the message names the file and the field)."""


@dataclass(frozen=True)
class MissionFile:
    """A parsed mission file (docs/deploy.md)."""

    path: Path
    name: str
    scenario: str  # built-in name or an absolute scenario path
    seed: int | None = None
    observe_time: float = 60.0
    max_time: float = 1800.0
    speed: float | None = None
    step: float = 1.0
    on_board: dict[tuple[str, str], bool] = field(default_factory=dict)


def load_mission_file(path: str | Path) -> MissionFile:
    """Read a mission file; :class:`MissionFileError` names what is wrong."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except OSError as exc:
        raise MissionFileError(f"cannot read mission file {path}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise MissionFileError(f"{path}: not valid TOML ({exc})") from None
    m = doc.get("mission")
    if not isinstance(m, dict):
        raise MissionFileError(f"{path}: missing [mission] table")
    unknown = set(doc) - {"mission", "aiip"}
    if unknown:
        raise MissionFileError(f"{path}: unknown table(s) {', '.join(sorted(unknown))}")
    known = {"name", "scenario", "seed", "observe_time", "max_time", "speed", "step"}
    if set(m) - known:
        raise MissionFileError(
            f"{path}: unknown [mission] key(s) {', '.join(sorted(set(m) - known))}"
        )

    def number(key: str, default: float | None, *, positive: bool = True) -> float | None:
        v = m.get(key, default)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (positive and not v > 0):
            raise MissionFileError(f"{path}: [mission] {key} must be a positive number, got {v!r}")
        return float(v)

    name = m.get("name", path.stem)
    if not isinstance(name, str) or not name or any(c in name for c in "/*?#$ "):
        raise MissionFileError(f"{path}: [mission] name must be a plain word, got {name!r}")
    scenario = m.get("scenario")
    if not isinstance(scenario, str) or not scenario:
        raise MissionFileError(f"{path}: [mission] scenario (name or TOML path) is required")
    if scenario.endswith(".toml"):
        sp = Path(scenario)
        scenario = str(sp if sp.is_absolute() else (path.parent / sp).resolve())
    seed = m.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise MissionFileError(f"{path}: [mission] seed must be an integer, got {seed!r}")
    on_board: dict[tuple[str, str], bool] = {}
    aiips = doc.get("aiip", [])
    if not isinstance(aiips, list):
        raise MissionFileError(f"{path}: aiip must be an array of tables ([[aiip]])")
    for i, a in enumerate(aiips):
        where = f"{path}: [[aiip]] #{i + 1}"
        if not isinstance(a, dict) or set(a) - {"uav", "cam", "on_board"}:
            raise MissionFileError(f"{where}: takes uav, cam and on_board only")
        uav, cam, ob = a.get("uav"), a.get("cam"), a.get("on_board", False)
        if not isinstance(uav, str) or not isinstance(cam, str):
            raise MissionFileError(f"{where}: uav and cam must be strings")
        if not isinstance(ob, bool):
            raise MissionFileError(f"{where}: on_board must be true or false, got {ob!r}")
        if (uav, cam) in on_board:
            raise MissionFileError(f"{where}: {uav}/{cam} is listed twice")
        on_board[(uav, cam)] = ob
    return MissionFile(
        path=path.resolve(),
        name=name,
        scenario=scenario,
        seed=seed,
        observe_time=number("observe_time", 60.0),
        max_time=number("max_time", 1800.0),
        speed=number("speed", None),
        step=number("step", 1.0),
        on_board=on_board,
    )
