"""The plan of a launched mission: which node processes run, and on which host.

One vehicle process per UAV (its blackboard node ``<uav>`` and its simulator node ``sim-<uav>``),
one per AIIP (on the vehicle's host when the mission file says ``on_board``, else on the ground
station), one for DACLE and one for the control centre, both on the ground station."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from deploy.mission_file import MissionFile, MissionFileError

GROUND = "ground"
ROUTER = "router"


@dataclass(frozen=True)
class NodeSpec:
    """One node process of the mission: its name (``comets node`` KIND) and its host."""

    name: str
    host: str  # GROUND or a vehicle name
    clock: bool = False  # the one vehicle process that writes the mission clock

    @property
    def boards(self) -> tuple[str, ...]:
        """The blackboard node names this process opens."""
        if self.name.startswith("sim-"):
            return (self.name[4:], self.name)
        return (self.name,)

    @property
    def is_vehicle(self) -> bool:
        return self.name.startswith("sim-")


def plan(mission: MissionFile, scenario: Any) -> list[NodeSpec]:
    """Every node process of ``mission`` (vehicles first, then AIIPs, DACLE, control centre).

    Raises :class:`MissionFileError` for an ``[[aiip]]`` that names no fire camera of the
    scenario.
    """
    from deploy import nodes

    vehicles = [v.name for v in scenario.vehicles]
    cameras = [(u, c) for u, c in nodes.FIRE_CAMERAS if u in vehicles]
    for uav, cam in mission.on_board:
        if (uav, cam) not in cameras:
            have = ", ".join(f"{u}/{c}" for u, c in cameras) or "none"
            raise MissionFileError(
                f"{mission.path}: [[aiip]] {uav}/{cam} is not a fire camera of scenario "
                f"{scenario.name!r} (cameras: {have})"
            )
    specs = [NodeSpec(f"sim-{uav}", uav, clock=i == 0) for i, uav in enumerate(vehicles)]
    for uav, cam in cameras:
        host = uav if mission.on_board.get((uav, cam), False) else GROUND
        specs.append(NodeSpec(nodes.aiip_name(uav, cam), host))
    specs += [NodeSpec(nodes.DACLE, GROUND), NodeSpec(nodes.CONTROL, GROUND)]
    return specs


def hosts_of(specs: Sequence[NodeSpec]) -> list[str]:
    """The hosts of a plan: the ground station, then each vehicle."""
    out = [GROUND]
    for s in specs:
        if s.host not in out:
            out.append(s.host)
    return out
