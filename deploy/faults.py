"""Applying a mission's links and faults to a running launch.

:class:`FaultInjector` puts one :class:`~deploy.linkproxy.LinkProxy` in front of the router for
each UAV (the UAV's nodes connect to it instead of the router), applies each link's profile
scaled to the run's speed, and follows the mission time to apply the faults at their times:
scheduled link outages, partitions (every chosen UAV's proxy goes down), ``kill -9`` of a node
and its restart, the router's restart. The launcher provides the actions (``kill``,
``restart``, ``router_down``, ``router_up``); what was applied, and when, goes into
``summary.json`` (``faults``, ``links``).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from deploy.linkproxy import LinkParams, LinkProxy
from deploy.links import (
    Fault,
    KillFault,
    LinkConfigError,
    LinkSpec,
    check_against_mission,
    fault_profile,
)

log = logging.getLogger(__name__)


@dataclass
class _Action:
    t: float  # mission time it is due
    what: str
    run: Callable[[], None]
    # the action that ends it: (mission seconds later, what, run). It is timed on the wall
    # clock (duration / speed) because the mission time the monitor sees may stall meanwhile:
    # with the router down or the fleet cut off, no progress reaches it.
    then: tuple[float, str, Callable[[], None]] | None = None


class FaultInjector:
    """Links (one proxy per UAV) and faults of one run (module docstring).

    Parameters
    ----------
    links : each UAV's link (UAVs without one get a transparent proxy when a fault needs it).
    faults : node faults and partitions.
    uavs : every UAV of the mission.
    speed : the run's real-time multiple (link figures and durations are scaled by it).
    seed : the seed of the random outages (each UAV its own stream).
    """

    def __init__(
        self,
        links: dict[str, LinkSpec],
        faults: list[Fault],
        uavs: list[str],
        *,
        speed: float = 1.0,
        seed: int = 0,
    ) -> None:
        self.links = dict(links)
        self.faults = list(faults)
        self.uavs = list(uavs)
        self.speed = float(speed)
        self.seed = int(seed)
        self.proxies: dict[str, LinkProxy] = {}
        self.proto = "tcp"
        self.applied: list[dict[str, Any]] = []
        self._actions: list[_Action] = []
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    @property
    def needs_proxies(self) -> list[str]:
        """UAVs whose link goes through a proxy: those with a link, or in a partition."""
        cut = {u for f in self.faults if not isinstance(f, KillFault) for u in f.partition}
        return [u for u in self.uavs if u in self.links or u in cut]

    def open_links(
        self, router: tuple[str, int], listen_host: str = "127.0.0.1", proto: str = "tcp"
    ) -> None:
        """Start the proxies (listening on ``listen_host``, forwarding to ``router``; ``proto``
        is the Zenoh link the nodes speak through them: ``tcp`` or ``tls``)."""
        self.proto = proto
        for i, uav in enumerate(self.needs_proxies):
            spec = self.links.get(uav)
            params = spec.params(self.speed) if spec else LinkParams()
            rnd = spec.random_outages(self.speed, self.seed + 101 * i) if spec else None
            proxy = LinkProxy(
                router,
                params,
                listen=(listen_host, 0),
                random_outages=rnd,
                name=uav,
                seed=self.seed + i,
            ).start()
            self.proxies[uav] = proxy
            log.info("link %s: %s -> router (%s)", uav, proxy.endpoint, params)

    def endpoint(self, uav: str) -> str | None:
        """Where ``uav``'s nodes connect (None: to the router directly)."""
        proxy = self.proxies.get(uav)
        if proxy is None:
            return None
        return f"{self.proto}/{proxy.endpoint.split('/', 1)[1]}"

    # ------------------------------------------------------------------ faults

    def plan(
        self,
        *,
        kill: Callable[[str], None],
        restart: Callable[[str], None],
        router_down: Callable[[], None],
        router_up: Callable[[], None],
        cut_off: Callable[[list[str]], None] = lambda hosts: None,
        rejoin: Callable[[list[str]], None] = lambda hosts: None,
    ) -> None:
        """Turn the faults and the links' scheduled outages into timed actions (``cut_off``
        and ``rejoin`` tell the launcher which hosts an outage or partition takes away)."""
        acts: list[_Action] = []
        for uav, spec in self.links.items():
            proxy = self.proxies[uav]
            for j, (a, b) in enumerate(spec.outages):
                reason = f"outage {j}"
                up = (b - a, f"link {uav} up", _both(_bind(proxy.up, reason), rejoin, [uav]))
                down = _both(_bind(proxy.down, None, reason), cut_off, [uav])
                acts.append(_Action(a, f"link {uav} down", down, up))
        for f in self.faults:
            if isinstance(f, KillFault):
                if f.kill == "router":
                    down, back = router_down, (f.restart_after, "restart router", router_up)
                else:
                    down = _bind(kill, f.kill)
                    back = (f.restart_after, f"restart {f.kill}", _bind(restart, f.kill))
                again = back if f.restart_after is not None else None
                acts.append(_Action(f.t, f"kill -9 {f.kill}", down, again))  # type: ignore[arg-type]
            else:
                for uav in f.partition:
                    proxy = self.proxies[uav]
                    heal = (
                        f.until - f.t,
                        f"heal {uav}",
                        _both(_bind(proxy.up, "partition"), rejoin, [uav]),
                    )
                    cut = _both(_bind(proxy.down, f.mode, "partition"), cut_off, [uav])
                    acts.append(_Action(f.t, f"partition {uav}", cut, heal))
        self._actions = sorted(acts, key=lambda a: a.t)

    def start(self, mission_time: Callable[[], float]) -> FaultInjector:
        """Apply the planned actions as ``mission_time()`` reaches them (own thread)."""
        self._thread = threading.Thread(
            target=self._run, args=(mission_time,), name="faults", daemon=True
        )
        self._thread.start()
        return self

    def _apply(self, what: str, run: Callable[[], None], planned: float, t: float) -> None:
        try:
            run()
            ok = True
        except Exception:  # noqa: BLE001 - one failed fault must not stop the others
            log.exception("fault %s failed", what)
            ok = False
        with self._lock:
            self.applied.append(
                {"what": what, "planned_t": planned, "t": t, "wall_s": self._wall(), "ok": ok}
            )
        log.warning("fault applied at t=%.1f s: %s", t, what)

    def _wall(self) -> float:
        return round(time.monotonic() - self._t0, 3)

    def _run(self, mission_time: Callable[[], float]) -> None:
        self._t0 = time.monotonic()
        pending = list(self._actions)
        # follow-ups: (wall due, planned mission time, what, run)
        later: list[tuple[float, float, str, Callable[[], None]]] = []
        while (pending or later) and not self._stop.wait(0.02):
            t = mission_time()
            while pending and pending[0].t <= t:
                act = pending.pop(0)
                self._apply(act.what, act.run, act.t, t)
                if act.then is not None:
                    dt, what, run = act.then
                    later.append((time.monotonic() + dt / self.speed, act.t + dt, what, run))
                    later.sort(key=lambda x: x[0])
            while later and later[0][0] <= time.monotonic():
                _, planned, what, run = later.pop(0)
                self._apply(what, run, planned, mission_time())

    def any_link_down(self) -> bool:
        """Whether some UAV's emulated link is down now (an outage or a partition)."""
        return any(p.is_down for p in self.proxies.values())

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for proxy in self.proxies.values():
            proxy.close()

    def summary(self) -> dict[str, Any]:
        """``summary.json``'s ``faults`` and ``links`` entries."""
        with self._lock:
            applied = list(self.applied)
        links = {}
        for uav, proxy in self.proxies.items():
            st = proxy.stats()
            spec = self.links.get(uav)
            st["profile"] = None if spec is None else (spec.profile or "custom")
            st["events"] = [{"wall_s": round(w, 3), "what": x} for w, x in proxy.events]
            links[uav] = st
        return {"faults": applied, "links": links, "link_speed_scale": self.speed}


#: Wall seconds after a fault's restart before its boards must be present again (a lease).
REJOIN_GRACE = 3.0
#: The router's process name in the launcher's supervisor (deploy.plan.ROUTER).
ROUTER_NAME = "router"


class FaultActions:
    """What the launcher does for a fault, through its :class:`deploy.supervise.Supervisor`:
    ``kill -9`` a process (a node or the router) and start it again after the fault's delay;
    and which blackboard nodes are meanwhile *expected* to be missing (so a fault is not taken
    for "a node stopped").

    A killed process is taken out of the supervisor until its restart, so the supervisor's own
    policy does not restart it at once; the restart counts as one of its restarts.
    """

    def __init__(self, sup: Any, specs: list[Any]) -> None:
        self.sup = sup
        self.specs = specs
        self._away: dict[str, Any] = {}  # killed, waiting for the fault's restart
        # board → when it may count again: its restart plus a lease (the dead incarnation's
        # liveliness token has surely gone by then); inf until it is restarted
        self._suspended: dict[str, float] = {}
        self._lock = threading.Lock()

    def start(self, injector: FaultInjector, mission_time: Callable[[], float]) -> None:
        """Plan the injector's faults with these actions and start applying them."""
        injector.plan(
            kill=self.kill,
            restart=self.restart,
            router_down=lambda: self.kill(ROUTER_NAME),
            router_up=lambda: self.restart(ROUTER_NAME),
            cut_off=self.cut_off,
            rejoin=self.rejoin,
        )
        injector.start(mission_time)

    def _boards(self, name: str) -> set[str]:
        if name == ROUTER_NAME:  # every node loses the router
            return {b for s in self.specs for b in s.boards}
        return set(next(s.boards for s in self.specs if s.name == name))

    def _hold(self, boards: Any, until: float) -> None:
        with self._lock:
            for board in boards:
                self._suspended[board] = until

    def kill(self, name: str) -> None:
        self._hold(self._boards(name), math.inf)
        item = self.sup.take(name)
        self._away[name] = item
        if item.child is not None and item.child.alive():
            item.child.proc.kill()  # SIGKILL: no clean close, no final counters
            item.child.proc.wait()
        item.child = None
        self.sup.events.append({"process": name, "event": "killed by a fault (kill -9)"})

    def restart(self, name: str) -> None:
        item = self._away.pop(name)
        if self.sup.stopping:  # the mission ended meanwhile: nothing to start again
            return
        item.restarts += 1
        item.restarted_at = time.monotonic()
        item.start()
        self.sup.put_back(item)
        self.sup.events.append({"process": name, "event": "restarted after a fault"})
        self._hold(self._boards(name), time.monotonic() + REJOIN_GRACE)

    def cut_off(self, hosts: list[str]) -> None:
        """The boards of ``hosts`` may vanish (their link is cut)."""
        self._hold({b for s in self.specs if s.host in hosts for b in s.boards}, math.inf)

    def rejoin(self, hosts: list[str]) -> None:
        boards = {b for s in self.specs if s.host in hosts for b in s.boards}
        self._hold(boards, time.monotonic() + REJOIN_GRACE + 4.0)  # + the client retry period

    def suspended(self, present: set[str]) -> set[str]:
        """Boards a fault took away and that are not back yet (``present``: the live ones)."""
        now = time.monotonic()
        with self._lock:
            for board in [b for b, t in self._suspended.items() if b in present and now > t]:
                del self._suspended[board]
            return set(self._suspended)


def _both(first: Callable[[], None], then: Callable[..., None], *args: Any) -> Callable[[], None]:
    def run() -> None:
        then(*args)  # the launcher knows before the link changes: never a false "node lost"
        first()

    return run


def _bind(fn: Callable[..., Any], *args: Any) -> Callable[[], None]:
    def run() -> None:
        fn(*args)

    return run


def build_injector(
    mission_file: Any,
    specs: list[Any],
    profile: str | None,
    *,
    realtime: bool,
    remote: bool,
    speed: float,
    seed: int,
) -> FaultInjector | None:
    """A run's links and faults (the mission file's, then ``--faults PROFILE``'s), checked
    against the plan; None when there are none. Raises
    :class:`deploy.mission_file.MissionFileError` naming the field."""
    from deploy.mission_file import MissionFileError

    mf = mission_file
    uavs = [s.host for s in specs if s.is_vehicle]
    links, faults = dict(mf.links), list(mf.faults)
    try:
        if profile:
            p_links, p_faults = fault_profile(profile, uavs)
            links |= p_links
            faults += p_faults
        check_against_mission(
            links,
            faults,
            uavs=uavs,
            nodes=[s.name for s in specs],
            max_time=mf.max_time,
            where=f"{mf.path}: ",
        )
    except LinkConfigError as exc:
        raise MissionFileError(str(exc)) from None
    if not links and not faults:
        return None
    if faults and not realtime:
        raise MissionFileError("node faults and partitions need --realtime (free-running)")
    for f in faults:
        if isinstance(f, KillFault) and f.kill.startswith("sim-"):
            raise MissionFileError(f"faults: kill {f.kill}: a vehicle cannot be restarted")
    if remote:
        raise MissionFileError("links and faults are emulated by the local launcher only")
    return FaultInjector(links, faults, uavs, speed=speed, seed=seed)
