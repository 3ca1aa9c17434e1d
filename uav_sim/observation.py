"""The observation round: every confirmed fire is orbited in turn (paper §5.3, extended).

The paper observes one fire (§5.3: both helicopters orbit it). With several confirmed fires,
one observer per fire, or none for a third, leaves a fire's position as its confirmation
approach saw it. That approach is short and from one side, and the navigation error is slow
(Heliv's height: σ 0.9 m, 30 s correlation), so every frame of it shifts the fire the same way
along the line of sight (docs/mission.md, "Where the position error comes from"). An orbit
points that shift every way round the circle, and a second vehicle brings an independent
navigation error. So the observers orbit each confirmed fire together for ``dwell`` s, then fly
on to the nearest one not yet orbited. The mission ends ``observe_time`` after the last fire's
observation began (``deploy.monitor``); the observers are sent on ``lead`` s before a dwell
ends, so the next fire's tasks are out before that end could fall.

Examples
--------
>>> import numpy as np
>>> rnd = ObservationRound(dwell=60.0)
>>> rnd.begin(100.0, 1)
>>> fires = {1: np.zeros(3), 2: np.array([300.0, 0, 0]), 3: np.array([100.0, 0, 0])}
>>> rnd.next_fire(120.0, fires) is None  # still orbiting fire 1
True
>>> rnd.next_fire(155.0, fires)  # 5 s before the dwell's end: the nearest other
3
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class ObservationRound:
    """Which confirmed fire the observers orbit now, and when they move to the next."""

    #: s each fire is orbited; 0: no round (the first confirmed fire only, paper §5.3)
    dwell: float
    #: s before a dwell's end at which the observers are sent to the next fire
    lead: float = 5.0
    #: the fire orbited now (an alarm id), None before the observation
    current: int | None = None
    #: mission time the current fire's observation began
    since: float = math.nan
    #: the fires orbited so far, in order
    visited: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.dwell >= 0 or not self.lead >= 0:
            raise ValueError(f"dwell {self.dwell} and lead {self.lead} must be >= 0 s")

    @property
    def enabled(self) -> bool:
        return self.dwell > 0

    def begin(self, t: float, alarm: int) -> None:
        """The observers start orbiting fire ``alarm`` at ``t``."""
        self.current, self.since = int(alarm), float(t)
        if alarm not in self.visited:
            self.visited.append(int(alarm))

    def due(self, t: float) -> bool:
        """Whether at ``t`` the observers are to leave the current fire."""
        if not self.enabled or self.current is None:
            return False
        return t >= self.since + self.dwell - min(self.lead, 0.5 * self.dwell)

    def next_fire(self, t: float, confirmed: dict[int, np.ndarray]) -> int | None:
        """The fire to fly to at ``t`` (nearest to the current one among those not orbited
        yet), or None to keep orbiting. ``confirmed``: alarm id → position (ENU m)."""
        if not self.due(t):
            return None
        left = {a: p for a, p in confirmed.items() if a not in self.visited}
        if not left:
            return None
        here = confirmed.get(self.current)
        if here is None:  # the current fire is no longer confirmed (merged): the lowest id
            return min(left)
        return min(left, key=lambda a: (float(np.hypot(*(left[a][:2] - here[:2]))), a))
