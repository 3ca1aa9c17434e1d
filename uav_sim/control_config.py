"""The control centre's configuration: one typed declaration of its mission-planning parameters.

:class:`ControlCentreConfig` is what :class:`uav_sim.control_centre.ControlCentre` takes besides
its area, terrain and fleet. It is a pydantic dataclass (``extra="forbid"``, frozen), so a
configuration built from a file or a mapping refuses unknown keys and names the bad one
(:func:`comets_core.config.parse_document`). Distances are metres, heights metres above the
terrain (AGL), times seconds of mission time, the turn in degrees.

Examples
--------
>>> from uav_sim.control_config import ControlCentreConfig
>>> ControlCentreConfig(search_spacing=40.0).search_spacing
40.0
>>> ControlCentreConfig(search_spacng=40.0)
Traceback (most recent call last):
...
pydantic_core._pydantic_core.ValidationError: 1 validation error for ControlCentreConfig
...
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field
from pydantic.dataclasses import dataclass as pydantic_dataclass

from comets_core.config import STRICT, Count, Flag, NonNegativeReal, PositiveReal, Real

__all__ = ["ControlCentreConfig"]


@pydantic_dataclass(frozen=True, config=STRICT)
class ControlCentreConfig:
    """Mission-planning parameters of the control centre (the stages of paper §5)."""

    search_altitude: PositiveReal = Field(30.0, description="m AGL of the lawnmower sweep")
    search_spacing: PositiveReal = Field(30.0, description="m between lawnmower legs")
    safe_distance: NonNegativeReal = Field(
        60.0, description="m the searcher holds from an alarm being confirmed"
    )
    view_distance: PositiveReal = Field(
        45.0, description="m (horizontal) from the alarm to the confirmer's viewpoint"
    )
    view_altitude: PositiveReal = Field(35.0, description="m AGL of the confirmer's viewpoint")
    observe_radius: PositiveReal = Field(50.0, description="m: radius of the observation circle")
    observe_altitude: PositiveReal = Field(35.0, description="m AGL of the observation circle")
    observe_orbit_points: Count = Field(
        12,
        description="waypoints of each observer's orbit round the fire (1: it hovers at one "
        "point of the circle); an orbit sees the fire from every side, so the along-ray errors "
        "of a depression or heading bias average out",
    )
    observe_separation: PositiveReal = Field(
        15.0,
        description="m the second observer's orbit lies above the first's: the two fly at "
        "their own speeds, so the faster one overtakes the other on the circle",
    )
    observe_dwell: NonNegativeReal = Field(
        60.0,
        description="s both observers orbit each confirmed fire before flying on to the "
        "nearest one not orbited yet (uav_sim.observation; the mission sets it to its "
        "observe_time); 0: the first confirmed fire only, and the nearest other for the second "
        "observer (paper §5.3)",
    )
    overview_altitude: PositiveReal = Field(100.0, description="m AGL of the airship's overview")
    rediscover_radius: NonNegativeReal = Field(
        20.0,
        description="m: a new alarm this close to one discarded less than rediscover_window "
        "ago does not interrupt the search (the grid raises the same false alarm again)",
    )
    rediscover_window: NonNegativeReal = Field(
        300.0, description="s after a discard during which rediscover_radius applies"
    )
    sweep_first: Flag = Field(
        False,
        description="true: queue the alarms until the sweep ends, then confirm them (Figure 15); "
        "false: the first alarm interrupts the search (§5.1)",
    )
    revisit_after: PositiveReal = Field(
        20.0, description="s a confirmer looks at a still-tentative alarm before moving round it"
    )
    revisit_turn_deg: Real = Field(
        45.0, description="deg the confirmer moves round the alarm for its next look"
    )
    max_looks: Count = Field(
        4,
        description="viewpoints per alarm that settle nothing (p moved less than "
        "look_progress) before it is left unresolved (tentative)",
    )
    look_progress: NonNegativeReal = Field(
        0.05,
        description="change of the alarm's p over one viewpoint's dwell that counts as "
        "progress: such a viewpoint does not count towards max_looks (0: every one counts)",
    )
    max_viewpoints: Count = Field(12, description="viewpoints per alarm at most, progress or not")
    patrol_budget: NonNegativeReal = Field(
        0.0, description="s of mission time during which new patrol sweeps start (0: one sweep)"
    )
    revisit_period: NonNegativeReal = Field(
        0.0, description="s between the starts of two patrol sweeps (0: back to back)"
    )
    patrol_stagger: Annotated[NonNegativeReal, Field(lt=1.0)] = Field(
        0.5,
        description="fraction of search_spacing by which every other patrol pass shifts its "
        "legs east (0.5: midway between the previous pass's legs; 0: the same legs each pass)",
    )
    max_image_period: PositiveReal = Field(
        16.0,
        description="s: the longest frame period the control centre allows a camera whose "
        "image channel cannot carry the quality floor (paper §2.2)",
    )
    priority_areas: tuple[tuple[Real, Real, Real, Real], ...] = Field(
        (), description="(e_min, e_max, n_min, n_max) m: rectangles swept first in every pass"
    )
