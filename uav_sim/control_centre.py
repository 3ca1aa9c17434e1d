"""The control centre: DACLE's replanning events become vehicle tasks (paper §5, pure logic).

The mission has three stages (paper §5.1):

- **search**: the searcher (Marvin, the fire-sensor carrier) flies a lawnmower path over the
  area at the search altitude;
- **confirmation** (on a ``detected`` event): the searcher holds at a safe distance from the
  alarm, looking at it, while the confirmer (Heliv, infrared camera) flies to a viewpoint and
  points its cameras at it; further alarms queue up. A ``discarded`` event drops the alarm;
  with none left, the search resumes where it stopped;
- **observation** (on a ``confirmed`` event): two camera vehicles hover about 120° apart around
  the fire, pointing at it (synchronized stabilized images), and the airship (Karma) flies an
  overview pattern for the mosaic.

Roles go to vehicles by capability, so a vehicle that leaves (liveliness) is replanned around:
another vehicle takes its role (e.g. Heliv searches with its infrared camera if Marvin is gone)
and the stage's tasks are reissued. Every method returns the list of
:class:`~comets_core.messages.Task` to send; nothing here does I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from comets_core.messages import ChannelCommand, ChannelStatus, Event, Pose, Task
from uav_sim.control_config import ControlCentreConfig
from uav_sim.observation import ObservationRound
from uav_sim.scenario import Area, Scenario

CAPABILITIES = {
    "marvin": ("firesensor", "photo"),
    "heliv": ("ir", "visual"),
    "karma": ("stereo", "overview"),
}
SEARCH_PREFERENCE = ("firesensor", "ir", "visual", "photo")
CONFIRM_PREFERENCE = ("ir", "visual", "photo")
OBSERVE_PREFERENCE = ("ir", "visual", "photo")


def lawnmower(
    area: Area,
    spacing: float,
    altitude: float,
    ground_height: Callable[[np.ndarray, np.ndarray], np.ndarray],
    *,
    start: np.ndarray | None = None,
    step: float = 50.0,
    offset: float = 0.0,
) -> np.ndarray:
    """Boustrophedon search path over ``area`` at ``altitude`` m above the terrain, (N, 3).

    Legs run north-south, ``spacing`` m apart, inset by half a spacing from the edges and
    shifted east by ``offset`` m (modulo the spacing; never past the east edge); points every
    ``step`` m along the legs let the vehicle follow the terrain. The sweep starts from the
    west or east side, whichever is nearer ``start``.

    Examples
    --------
    >>> from uav_sim.scenario import Area
    >>> area = Area(29, True, 0.0, 0.0, e_min=0.0, e_max=120.0, n_min=0.0, n_max=100.0)
    >>> flat = lambda e, n: 0.0 * e
    >>> np.unique(lawnmower(area, 30.0, 40.0, flat)[:, 0]).tolist()
    [15.0, 45.0, 75.0, 105.0]
    >>> np.unique(lawnmower(area, 30.0, 40.0, flat, offset=15.0)[:, 0]).tolist()
    [30.0, 60.0, 90.0, 120.0]
    """
    if spacing <= 0 or altitude <= 0:
        raise ValueError("spacing and altitude must be positive")
    e0, e1 = area.e_min + spacing / 2, area.e_max - spacing / 2
    n0, n1 = area.n_min + spacing / 2, area.n_max - spacing / 2
    shift = float(offset) % spacing
    last = min(e1 + shift, area.e_max)
    n_legs = max(1, int(math.floor((last - e0 - shift) / spacing + 1e-9)) + 1)
    es = e0 + shift + spacing * np.arange(n_legs)
    if start is not None and abs(start[0] - e1) < abs(start[0] - e0):
        es = es[::-1]
    south_first = start is None or abs(start[1] - n0) <= abs(start[1] - n1)
    n_pts = max(2, int(math.ceil((n1 - n0) / step)) + 1)
    leg = np.linspace(n0, n1, n_pts)
    pts = []
    for i, e in enumerate(es):
        ns = leg if (i % 2 == 0) == south_first else leg[::-1]
        pts.append(np.column_stack([np.full(ns.size, e), ns]))
    xy = np.concatenate(pts)
    z = np.asarray(ground_height(xy[:, 0], xy[:, 1]), np.float64) + altitude
    return np.column_stack([xy, z])


@dataclass
class AlarmInfo:
    id: int
    position: np.ndarray
    status: str  # tentative | confirmed | discarded | merged | ignored | unresolved
    p: float = math.nan  # DACLE's last probability (its alarm record or event)


class ControlCentre:
    """Mission planner reacting to DACLE events and to vehicles joining/leaving.

    Parameters
    ----------
    area
        the search area.
    ground_height
        terrain height function ``(e, n) -> h``.
    vehicles
        vehicle name → type (``marvin``/``heliv``/``karma``), those present at start.
    config
        the planning parameters (:class:`uav_sim.control_config.ControlCentreConfig`,
        units and defaults there).

    Notes
    -----
    ``sweep_first``: alarms found during the search are queued and confirmed only once the
    searcher has finished its lawnmower (all of Figure 15's alarms come from one sweep); without
    it the first alarm interrupts the search, as §5.1 words it. ``rediscover_radius`` and
    ``rediscover_window``: a new alarm this close to one discarded this recently is noted but
    does not interrupt the search: the fire-sensor grid tends to raise the same false alarm again
    right after the images discarded it, and re-sending the confirmer there would waste the
    mission's time. ``revisit_after`` and ``revisit_turn_deg``: a confirmer that has looked at a
    still-tentative alarm from its viewpoint for this long moves this far around it and looks
    again: DACLE counts one camera's frames from one viewpoint as one witness, so a second
    viewpoint is what can settle an alarm one look left undecided. A viewpoint whose dwell moved
    the alarm's ``p`` (DACLE's alarm records, :meth:`on_alarm`) by ``look_progress`` or more is
    progress: the evidence is coming in, only slowly (a small fire, frames degraded for a slow
    link), so the confirmer goes on. After ``max_looks`` viewpoints without progress, or
    ``max_viewpoints`` in all, the alarm is left ``unresolved`` (it stays tentative in DACLE) and
    the mission goes on.
    ``patrol_budget``, ``revisit_period``, ``priority_areas``: continuous surveillance. After a
    sweep, while the mission time is below ``patrol_budget``, the searcher sweeps the area again,
    a pass starting ``revisit_period`` after the previous one started (or as soon as it ends, if
    later); every pass sweeps the ``priority_areas`` rectangles ``(e_min, e_max, n_min, n_max)``
    first. With a budget, observation waits until the patrol is over (a fire starting late is
    still found) and a mission with no confirmed fire ends (stage ``done``, every vehicle idle)
    once the last pass is over and nothing is pending. ``patrol_budget = 0``: one sweep, the
    paper's mission.
    """

    def __init__(
        self,
        area: Area,
        ground_height: Callable[[np.ndarray, np.ndarray], np.ndarray],
        vehicles: dict[str, str],
        config: ControlCentreConfig | None = None,
    ) -> None:
        for name, vtype in vehicles.items():
            if vtype not in CAPABILITIES:
                raise ValueError(f"vehicle {name!r}: unknown type {vtype!r}")
        self.area = area
        self.ground_height = ground_height
        self.types = dict(vehicles)
        self.present = set(vehicles)
        self.config = config = config or ControlCentreConfig()
        self.search_altitude = config.search_altitude
        self.search_spacing = config.search_spacing
        self.safe_distance = config.safe_distance
        self.view_distance = config.view_distance
        self.view_altitude = config.view_altitude
        self.observe_radius = config.observe_radius
        self.observe_altitude = config.observe_altitude
        self.observe_orbit_points = config.observe_orbit_points
        self.observe_separation = config.observe_separation
        self.overview_altitude = config.overview_altitude
        self.rediscover_radius = config.rediscover_radius
        self.sweep_first = config.sweep_first
        self.rediscover_window = config.rediscover_window
        self.revisit_after = config.revisit_after
        self.revisit_turn = math.radians(config.revisit_turn_deg)
        self._view_arrival: tuple[str, int, float] | None = None  # (confirmer, alarm, t)
        self.max_looks = config.max_looks
        self.look_progress = config.look_progress
        self.max_viewpoints = config.max_viewpoints
        self._looks: dict[int, int] = {}  # dwelt viewpoints per alarm that settled nothing
        self._viewpoints: dict[int, int] = {}  # dwelt viewpoints per alarm in all
        self._look_p: dict[int, float] = {}  # the alarm's p when its last viewpoint began
        self.discarded_at: dict[int, float] = {}
        self.stage = "idle"
        self.alarms: dict[int, AlarmInfo] = {}
        self.positions: dict[str, np.ndarray] = {}
        self.search_path: np.ndarray | None = None
        self.search_progress = 0
        self.searcher: str | None = None
        self.confirming: int | None = None  # alarm id being viewed
        self.observing: int | None = None
        self.watched: set[int] = set()  # the confirmed fires the observers orbit
        self.round = ObservationRound(config.observe_dwell)
        self._blind_path = False  # the sweep was planned without the searcher's position
        self.tasks: dict[str, Task] = {}
        self.log: list[tuple[float, str]] = []
        self.patrol_budget = config.patrol_budget
        self.revisit_period = config.revisit_period
        self.priority_areas = config.priority_areas
        self.patrol_stagger = config.patrol_stagger
        self.passes = 0  # sweeps started
        self._pass_t0 = 0.0
        self._pass_over = False
        self._next_pass_at: float | None = None

    @classmethod
    def for_scenario(
        cls, scenario: Scenario, ground_height: Callable[[np.ndarray, np.ndarray], np.ndarray]
    ) -> ControlCentre:
        """The control centre of a scenario: its area, fleet and search parameters."""
        return cls(
            scenario.area,
            ground_height,
            {v.name: v.type for v in scenario.vehicles},
            ControlCentreConfig(
                search_altitude=scenario.search_altitude,
                search_spacing=scenario.search_spacing,
                sweep_first=scenario.sweep_first,
                patrol_budget=scenario.patrol_budget,
                revisit_period=scenario.revisit_period,
                priority_areas=scenario.priority_areas,
                patrol_stagger=scenario.patrol_stagger,
                observe_dwell=scenario.observe_dwell if scenario.observe_each_fire else 0.0,
            ),
        )

    # ------------------------------------------------------------------ helpers

    def _z(self, e: float, n: float, agl: float) -> float:
        return float(np.asarray(self.ground_height(np.array([e]), np.array([n])))[0]) + agl

    def _pick(self, preference: tuple[str, ...], exclude: set[str] = frozenset()) -> str | None:
        for cap in preference:
            for name in sorted(self.present - set(exclude)):
                if cap in CAPABILITIES[self.types[name]]:
                    return name
        return None

    def _pos(self, name: str) -> np.ndarray | None:
        return self.positions.get(name)

    def _task(self, t: float, uav: str, kind: str, **kw: object) -> Task:
        task = Task(t=float(t), uav=uav, kind=kind, **kw)
        self.tasks[uav] = task
        return task

    def _standoff(self, target: np.ndarray, uav: str, dist: float, agl: float) -> np.ndarray:
        """A point ``dist`` m from ``target`` on the side where ``uav`` is now."""
        p = self._pos(uav)
        d = (p[:2] - target[:2]) if p is not None else np.array([-1.0, 0.0])
        if float(np.hypot(*d)) < 1e-3:
            d = np.array([-1.0, 0.0])
        d = d / float(np.hypot(*d))
        xy = target[:2] + dist * d
        return np.array([xy[0], xy[1], self._z(xy[0], xy[1], agl)])

    def _recently_discarded_near(self, pos: np.ndarray, t: float) -> bool:
        for aid, t_d in self.discarded_at.items():
            near = np.hypot(*(self.alarms[aid].position[:2] - pos[:2])) < self.rediscover_radius
            if near and t - t_d < self.rediscover_window:
                return True
        return False

    def _pending(self) -> list[AlarmInfo]:
        return [a for a in self.alarms.values() if a.status == "tentative"]

    # ------------------------------------------------------------------ inputs

    def on_pose(self, pose: Pose) -> list[Task]:
        """Track vehicle positions (viewpoints, search progress).

        Returns the tasks a position triggers: the end of a sweep (confirmation of queued alarms,
        the next patrol, observation or idle), the start of a patrol pass, and a confirmer's next
        viewpoint or, after ``max_looks``, the resumed search. The caller must apply them.
        """
        self.positions[pose.uav] = np.asarray(pose.position, np.float64)
        if self._blind_path and self.stage == "search" and pose.uav == self.searcher:
            # the sweep was planned before the searcher's first pose (a control centre started
            # before its fleet): plan it again from where the searcher is, if it has not begun
            self._blind_path = False
            if self.search_progress == 0:
                self.search_path = None
                self.log.append((pose.t, "sweep planned again from the searcher's position"))
                return self._plan_search(pose.t) + self.on_pose(pose)
        if self.stage == "search" and pose.uav == self.searcher and self.search_path is not None:
            path = self.search_path
            k = self.search_progress
            while k < len(path) and np.linalg.norm(path[k] - pose.position) < 8.0:
                k += 1
            self.search_progress = k
            if k >= len(path) and not self._pass_over:
                self._pass_over = True
                self.log.append((pose.t, f"sweep {self.passes} done"))
                return self._after_sweep(pose.t)
        if (
            self.stage == "search"
            and self._next_pass_at is not None
            and pose.t >= self._next_pass_at
            and not self._pending()
        ):
            return self._new_pass(pose.t)
        if self.stage == "confirmation" and self.confirming is not None:
            return self._revisit(pose)
        if self.stage == "observation":
            return self._observe_next(pose.t)
        return []

    def _revisit(self, pose: Pose) -> list[Task]:
        """Send a confirmer that has dwelt at its viewpoint to a new one (``revisit_*``)."""
        task = self.tasks.get(pose.uav)
        if task is None or task.kind != "goto_view" or task.alarm != self.confirming:
            return []
        if np.linalg.norm(task.waypoints[-1] - pose.position) > 3.0:
            return []  # still on its way
        here = (pose.uav, self.confirming)
        aid = self.confirming
        if self._view_arrival is None or self._view_arrival[:2] != here:
            self._view_arrival = (*here, pose.t)
            self._look_p.setdefault(aid, self.alarms[aid].p)
            return []
        if pose.t - self._view_arrival[2] < self.revisit_after:
            return []
        p_now, p_before = self.alarms[aid].p, self._look_p.get(aid, math.nan)
        progress = abs(p_now - p_before) >= self.look_progress > 0.0  # False on NaN
        self._look_p[aid] = p_now
        self._viewpoints[aid] = n = self._viewpoints.get(aid, 0) + 1
        if not progress:
            self._looks[aid] = self._looks.get(aid, 0) + 1
        if self._looks.get(aid, 0) >= self.max_looks or n >= self.max_viewpoints:
            self.alarms[aid].status = "unresolved"
            self.confirming = None
            self._view_arrival = None
            self.log.append((pose.t, f"alarm {aid} unresolved after {n} viewpoints"))
            return self._resume(pose.t)
        target = self.alarms[aid].position
        off = task.waypoints[-1][:2] - target[:2]
        ang = math.atan2(off[1], off[0]) + self.revisit_turn
        xy = target[:2] + self.view_distance * np.array([math.cos(ang), math.sin(ang)])
        view = np.array([xy[0], xy[1], self._z(xy[0], xy[1], self.view_altitude)])
        self._view_arrival = None
        self.log.append((pose.t, f"alarm {self.confirming}: a second look from another side"))
        return [
            self._task(
                pose.t,
                pose.uav,
                "goto_view",
                waypoints=view[None],
                target=target,
                alarm=self.confirming,
            )
        ]

    def _confirmed(self) -> list[AlarmInfo]:
        return [a for a in self.alarms.values() if a.status == "confirmed"]

    def _observe(self, t: float, alarm: int | None = None) -> list[Task]:
        """Observation of the first confirmed fire (paper §5.3), or of ``alarm``."""
        self.stage = "observation"
        self.observing = self._confirmed()[0].id if alarm is None else alarm
        self.round.begin(t, self.observing)
        self.log.append((t, f"observation of fire {self.observing}"))
        return self._plan(t)

    def _observe_next(self, t: float) -> list[Task]:
        """The observation round's move to the next confirmed fire, when it is due."""
        if not self.round.due(t):  # on every pose: the confirmed fires only when it is time
            return []
        nxt = self.round.next_fire(t, {a.id: a.position for a in self._confirmed()})
        return [] if nxt is None else self._observe(t, nxt)

    @property
    def sweep_done(self) -> bool:
        return self.search_path is not None and self.search_progress >= len(self.search_path)

    def _deferring(self, t: float) -> bool:
        """Whether a confirmed fire waits for its observation (sweep_first, or the patrol)."""
        if self.sweep_first and not self.sweep_done:
            return True
        if self.patrol_budget <= 0:
            return False
        return not self.sweep_done or self._next_pass_time(t) < self.patrol_budget

    def _next_pass_time(self, t: float) -> float:
        return max(t, self._pass_t0 + self.revisit_period)

    def _resume(self, t: float) -> list[Task]:
        """What follows once the alarm in hand is settled."""
        if self._pending():
            self.stage = "confirmation"
            return self._plan_confirmation(t)
        if self._confirmed() and not self._deferring(t):
            return self._observe(t)
        if self.sweep_done:
            return self._after_sweep(t)
        self.stage = "search"
        self.log.append((t, "search resumed"))
        return self._plan_search(t)

    def _after_sweep(self, t: float) -> list[Task]:
        """A sweep is over: confirm what it queued, patrol again, observe, or end."""
        if self._pending():
            self.stage = "confirmation"
            self.log.append((t, "sweep done: confirmation"))
            return self._plan_confirmation(t)
        if self._confirmed() and not self._deferring(t):
            return self._observe(t)
        next_pass = self._next_pass_time(t)
        if self.patrol_budget > 0 and next_pass < self.patrol_budget:
            self.stage = "search"
            self._next_pass_at = next_pass
            if t >= self._next_pass_at:
                return self._new_pass(t)
            self.log.append((t, f"next patrol at t={self._next_pass_at:.0f} s"))
            return self._plan_search(t)  # the searcher waits at the end of its path
        self.stage = "done"
        self.log.append((t, "patrol done"))
        return self._plan_idle(t)

    def _new_pass(self, t: float) -> list[Task]:
        """Start another patrol sweep (priority areas first) from where the searcher is."""
        searcher = self._pick(SEARCH_PREFERENCE)
        start = self._pos(searcher) if searcher else None
        # every other pass flies its legs between the previous pass's: a spot that lay at
        # the edge of the fire sensor's footprint in one pass lies near its middle in the next
        offset = self.patrol_stagger * self.search_spacing * (self.passes % 2)
        parts = []
        areas = [
            replace(self.area, e_min=e0, e_max=e1, n_min=n0, n_max=n1)
            for e0, e1, n0, n1 in self.priority_areas
        ]
        for sub in (*areas, self.area):
            parts.append(
                lawnmower(
                    sub,
                    self.search_spacing,
                    self.search_altitude,
                    self.ground_height,
                    start=start,
                    offset=offset,
                )
            )
            start = parts[-1][-1]
        self.search_path = np.concatenate(parts)
        self.search_progress = 0
        self.searcher = searcher
        self.passes += 1
        self._pass_t0 = t
        self._pass_over = False
        self._next_pass_at = None
        self.stage = "search"
        self.log.append((t, f"patrol sweep {self.passes}"))
        return self._plan_search(t)

    def start(self, t: float) -> list[Task]:
        """Begin the mission: the search stage (the first sweep, priority areas first)."""
        self.stage = "search"
        self.log.append((t, "search"))
        if self.priority_areas:
            return self._new_pass(t)
        self.passes = 1
        self._pass_t0 = t
        return self._plan(t)

    def on_alarm(self, alarm_id: int, p: float) -> None:
        """DACLE's alarm record ``dacle/alarms/<id>``: its probability now (how a viewpoint's
        progress is judged, ``look_progress``). Plans nothing by itself."""
        if alarm_id in self.alarms:
            self.alarms[alarm_id].p = float(p)

    def on_event(self, event: Event) -> list[Task]:
        """React to one DACLE event (detected, confirmed, discarded, merged, relocated)."""
        t, aid = event.t, event.alarm
        pos = np.asarray(event.position, np.float64)
        if aid in self.alarms:
            self.alarms[aid].p = float(event.p)
        if event.type == "detected":
            if aid in self.alarms and self.alarms[aid].status != "tentative":
                return []
            if self._recently_discarded_near(pos, t):
                self.alarms[aid] = AlarmInfo(aid, pos, "ignored")
                self.log.append((t, f"alarm {aid} ignored: near a recently discarded one"))
                return []
            self.alarms[aid] = AlarmInfo(aid, pos, "tentative", float(event.p))
            if self.stage == "search" and self.sweep_first and not self.sweep_done:
                self.log.append((t, f"alarm {aid} queued until the sweep ends"))
                return []
            if self.stage in ("search", "done"):
                self.stage = "confirmation"
                self.log.append((t, f"confirmation of alarm {aid}"))
                return self._plan(t)
            return []
        if aid not in self.alarms:
            self.alarms[aid] = AlarmInfo(aid, pos, "tentative", float(event.p))
        alarm = self.alarms[aid]
        if event.type == "relocated":
            alarm.position = pos
            if aid in (self.confirming, self.observing) or (
                self.stage == "observation" and aid in self.watched
            ):
                return self._plan(t)
            return []
        if event.type in ("discarded", "merged"):
            # a merged alarm lives on in the one that absorbed it: it is no evidence of "no
            # fire here", so it does not mute a rediscovery nearby
            alarm.status = event.type
            if event.type == "discarded":
                self.discarded_at[aid] = t
            if self.stage == "confirmation":
                if aid == self.confirming:
                    self.confirming = None
                return self._resume(t)
            return []
        if event.type == "confirmed":
            alarm.status = "confirmed"
            alarm.position = pos
            if (self.sweep_first and self._pending()) or self._deferring(t):
                # Figure 15's story: every alarm of the sweep is resolved before observation
                # (and, on patrol, observation waits until the patrol is over)
                self.log.append((t, f"fire {aid} confirmed; observation after the other alarms"))
                return self._resume(t) if self.stage == "confirmation" else []
            if self.stage != "observation":
                return self._observe(t, aid)
            return []
        raise ValueError(f"unknown event type {event.type!r}")

    def on_channel(self, status: ChannelStatus) -> list[ChannelCommand]:
        """A camera's image channel reports its state (paper §2.2). When it cannot carry the
        quality floor, the control centre lowers that camera's rate: frames may be twice as
        far apart as now, up to ``max_image_period``; at that limit it can do no more from
        here, and the log says the camera's AIIP should move on board."""
        key = f"{status.uav}/{status.cam}"
        if status.state != "cannot_carry":
            return []
        limit = self.config.max_image_period
        if status.period >= limit - 1e-9:
            self.log.append(
                (
                    status.t,
                    f"{key}: image channel cannot carry the floor at "
                    f"{status.period:.1f} s per frame: move its AIIP on board",
                )
            )
            return []
        period = min(limit, max(2.0 * status.period, status.period + 1.0))
        self.log.append(
            (
                status.t,
                f"{key}: image channel cannot carry the floor: frames {period:.1f} s apart allowed",
            )
        )
        return [ChannelCommand(status.t, status.uav, status.cam, period)]

    def on_vehicle(self, event: str, uav: str, t: float, vtype: str | None = None) -> list[Task]:
        """Liveliness: ``"join"`` or ``"leave"`` of a vehicle; replan the current stage."""
        if event == "leave":
            if uav not in self.present:
                return []
            self.present.discard(uav)
            self.tasks.pop(uav, None)
            self.log.append((t, f"{uav} left"))
        elif event == "join":
            if vtype is not None:
                self.types[uav] = vtype
            if uav not in self.types:
                raise ValueError(f"joining vehicle {uav!r} has no known type")
            if uav in self.present:
                return []
            self.present.add(uav)
            self.log.append((t, f"{uav} joined"))
        else:
            raise ValueError(f"unknown liveliness event {event!r}")
        if self.stage == "idle":
            return []
        return self._plan(t)

    # ------------------------------------------------------------------ planning

    def _plan(self, t: float) -> list[Task]:
        if self.stage == "search":
            return self._plan_search(t)
        if self.stage == "confirmation":
            return self._plan_confirmation(t)
        if self.stage == "observation":
            return self._plan_observation(t)
        if self.stage == "done":
            return self._plan_idle(t)
        return []

    def _plan_idle(self, t: float) -> list[Task]:
        """Every vehicle holds where it is (between patrol passes, and when done)."""
        out = []
        for name in sorted(self.present):
            p = self._pos(name)
            wp = np.zeros((0, 3)) if p is None else p[None, :]
            out.append(self._task(t, name, "idle", waypoints=wp))
        return out

    def _plan_search(self, t: float) -> list[Task]:
        out = []
        searcher = self._pick(SEARCH_PREFERENCE)
        if searcher != self.searcher or self.search_path is None:
            start = self._pos(searcher) if searcher else None
            if self.search_path is None and searcher is not None:
                self._blind_path = start is None
                self.search_path = lawnmower(
                    self.area,
                    self.search_spacing,
                    self.search_altitude,
                    self.ground_height,
                    start=start,
                )
                self.search_progress = 0
            self.searcher = searcher
        if searcher is not None and self.search_path is not None:
            remaining = self.search_path[self.search_progress :]
            out.append(self._task(t, searcher, "search", waypoints=remaining))
        for name in sorted(self.present - {searcher}):
            p = self._pos(name)
            wp = np.zeros((0, 3)) if p is None else p[None, :]
            out.append(self._task(t, name, "idle", waypoints=wp))
        return out

    def _plan_confirmation(self, t: float) -> list[Task]:
        pending = self._pending()
        if not pending:
            return self._resume(t)
        searcher = self.searcher if self.searcher in self.present else self._pick(SEARCH_PREFERENCE)
        confirmer = self._pick(CONFIRM_PREFERENCE, exclude={searcher} if searcher else set())
        if confirmer is None:  # alone: the searcher confirms itself with its camera
            confirmer, searcher = searcher, None
        out = []
        if self.confirming is None or self.confirming not in {a.id for a in pending}:
            ref = self._pos(confirmer) if confirmer else None
            if ref is None:
                self.confirming = pending[0].id
            else:
                self.confirming = min(
                    pending, key=lambda a: float(np.linalg.norm(a.position[:2] - ref[:2]))
                ).id
        target = self.alarms[self.confirming].position
        if searcher is not None:
            hold = self._standoff(target, searcher, self.safe_distance, self.search_altitude)
            out.append(
                self._task(
                    t, searcher, "hold", waypoints=hold[None], target=target, alarm=self.confirming
                )
            )
        if confirmer is not None:
            view = self._standoff(target, confirmer, self.view_distance, self.view_altitude)
            out.append(
                self._task(
                    t,
                    confirmer,
                    "goto_view",
                    waypoints=view[None],
                    target=target,
                    alarm=self.confirming,
                )
            )
        for name in sorted(self.present - {searcher, confirmer}):
            p = self._pos(name)
            wp = np.zeros((0, 3)) if p is None else p[None, :]
            out.append(self._task(t, name, "idle", waypoints=wp))
        return out

    def _observed_fires(self, observers: list[str]) -> list[int]:
        """The confirmed fire each observer orbits: the first observed one, then the others.

        With one confirmed fire both observers orbit it 120° apart (paper §5.3). With the
        observation round (``observe_dwell`` > 0) they do so for each fire in turn
        (:mod:`uav_sim.observation`). Without it, the second observer orbits the nearest other
        confirmed fire: an orbit alone already sees a fire from every side, and a fire
        confirmed from one viewpoint keeps that viewpoint's along-ray error until some camera
        goes round it.
        """
        first = self.alarms[self.observing]
        if self.round.enabled:  # the round: both on one fire, the others in turn
            return [first.id, first.id][: len(observers)]
        others = sorted(
            (a for a in self._confirmed() if a.id != first.id),
            key=lambda a: float(np.linalg.norm(a.position[:2] - first.position[:2])),
        )
        second = others[0].id if others else first.id
        return [first.id, second][: len(observers)]

    def _orbit(self, fire: np.ndarray, theta0: float, agl: float) -> np.ndarray:
        """``observe_orbit_points`` waypoints on the observation circle at ``agl`` m above the
        terrain, counter-clockwise from ``theta0``."""
        n = self.observe_orbit_points
        th = theta0 + np.arange(n) * (2.0 * math.pi / n)
        xy = fire[:2] + self.observe_radius * np.column_stack([np.cos(th), np.sin(th)])
        z = np.asarray(self.ground_height(xy[:, 0], xy[:, 1])) + agl
        return np.column_stack([xy, z])

    def _plan_observation(self, t: float) -> list[Task]:
        out = []
        cams = [n for n in sorted(self.present) if self.types[n] in ("marvin", "heliv")]
        # Prefer infrared first, then the others, at most two observers.
        cams.sort(key=lambda n: 0 if "ir" in CAPABILITIES[self.types[n]] else 1)
        observers = cams[:2]
        fires = self._observed_fires(observers)
        self.watched = set(fires)
        for k, (name, aid) in enumerate(zip(observers, fires, strict=True)):
            fire = self.alarms[aid].position
            p = self._pos(name)
            theta = 0.0 if p is None else math.atan2(p[1] - fire[1], p[0] - fire[0])
            if k == 1 and aid == fires[0]:
                # both on one fire: the same way round from 120° apart (the faster one may
                # catch the other up: the second flies observe_separation higher)
                p0 = self._pos(observers[0])
                theta0 = 0.0 if p0 is None else math.atan2(p0[1] - fire[1], p0[0] - fire[0])
                theta = theta0 + math.radians(120.0)
            # two fires may lie closer than two orbit radii: the second is always higher
            agl = self.observe_altitude + k * self.observe_separation
            wp = self._orbit(fire, theta, agl)
            out.append(self._task(t, name, "observe", waypoints=wp, target=fire, alarm=aid))
        fire = self.alarms[self.observing].position
        for name in sorted(self.present - set(observers)):
            if "overview" in CAPABILITIES[self.types[name]]:
                r = 2.0 * self.observe_radius
                ang = np.linspace(0, 2 * np.pi, 9)[:-1]
                ring = fire[:2] + r * np.column_stack([np.cos(ang), np.sin(ang)])
                z = np.asarray(self.ground_height(ring[:, 0], ring[:, 1])) + self.overview_altitude
                out.append(
                    self._task(
                        t,
                        name,
                        "overview",
                        waypoints=np.column_stack([ring, z]),
                        alarm=self.observing,
                    )
                )
            else:
                p = self._pos(name)
                wp = np.zeros((0, 3)) if p is None else p[None, :]
                out.append(self._task(t, name, "idle", waypoints=wp))
        return out
