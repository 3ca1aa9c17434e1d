"""The launcher's child processes: start one node process, tell whether it lives, restart it
when it dies (:class:`Supervisor`, a policy per node kind: :data:`POLICIES`), stop them all in
order (SIGTERM, a grace period, then SIGKILL)."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from deploy import glibc_malloc

log = logging.getLogger(__name__)

#: Environment variable set for launched nodes: the launcher's pid (they die with it).
PARENT_ENV = "COMETS_LAUNCHER_PID"

#: glibc's malloc arenas for a launched process, unless the environment sets its own
#: (:mod:`deploy.glibc_malloc`)
MALLOC_ARENAS = str(glibc_malloc.ARENAS)


def _python_command(cmd: Sequence[str]) -> list[str]:
    """``comets ...`` as this interpreter's ``python -m deploy ...`` (no PATH needed)."""
    if cmd and cmd[0] == "comets":
        return [sys.executable, "-m", "deploy", *cmd[1:]]
    return list(cmd)


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    log_path: Path | None = None

    def alive(self) -> bool:
        return self.proc.poll() is None


def spawn(
    name: str, cmd: Sequence[str], *, log_path: Path | None, wrap: Sequence[str] = ()
) -> Child:
    """Start one node process (its own session: the terminal's Ctrl-C reaches the launcher
    only, which stops the nodes in order)."""
    env = dict(os.environ, **{PARENT_ENV: str(os.getpid()), "PYTHONUNBUFFERED": "1"})
    env.setdefault(glibc_malloc.ENV, MALLOC_ARENAS)
    argv = [*wrap, *_python_command(cmd)]
    stream: Any = None
    if log_path is not None:
        log_path.parent.mkdir(parents=True, exist_ok=True)
        stream = open(log_path, "ab")  # noqa: SIM115 - the child holds it; closed below
        stream.write(f"$ {' '.join(argv)}\n".encode())
        stream.flush()
    try:
        proc = subprocess.Popen(
            argv,
            stdin=subprocess.DEVNULL,
            stdout=stream,
            stderr=subprocess.STDOUT if stream is not None else None,
            env=env,
            start_new_session=True,
        )
    finally:
        if stream is not None:
            stream.close()
    return Child(name, proc, log_path)


def stop_children(children: Sequence[Child], *, grace: float = 5.0) -> None:
    """SIGTERM the live children, wait ``grace`` s, SIGKILL the rest, reap everything."""
    for c in children:
        if c.alive():
            try:
                c.proc.send_signal(signal.SIGTERM)
            except ProcessLookupError:  # it exited between poll() and the signal
                log.debug("node %s already gone", c.name)
    deadline = time.monotonic() + grace
    for c in children:
        try:
            c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            log.warning("node %s did not stop within %.0f s: killed", c.name, grace)
            c.proc.kill()
            c.proc.wait()


# ----------------------------------------------------------------------------- restart policy


@dataclass(frozen=True)
class RestartPolicy:
    """What the launcher does when a process of one kind exits before the mission's end.

    ``restart``: start it again with the same command (at most ``max_restarts`` times in the
    run, ``backoff`` s apart); otherwise the mission ends (``a node stopped``)."""

    restart: bool
    max_restarts: int = 3
    backoff: float = 0.5
    why: str = ""


#: Per node kind (docs/deploy.md, "Supervision"). A vehicle simulator holds the world's state
#: (positions, batteries, the mission clock) and cannot rejoin the lockstep from t = 0, so it
#: is not restarted; the others rebuild their state from their journal or the blackboard.
POLICIES: dict[str, RestartPolicy] = {
    "router": RestartPolicy(True, 5, 0.2, "stateless; clients reconnect to the same endpoint"),
    "dacle": RestartPolicy(True, 3, 0.5, "resumes from its journal (OUT/dacle_state)"),
    "aiip": RestartPolicy(True, 3, 0.5, "per-frame processing; takes the next frame"),
    "control": RestartPolicy(True, 3, 0.5, "rebuilds from the alarms and tasks it reads"),
    "sim": RestartPolicy(False, 0, 0.0, "holds the simulated world; a restart would rewind it"),
    "monitor": RestartPolicy(False, 0, 0.0, "the launcher writes the summary if it dies"),
}


def kind_of(name: str) -> str:
    """The policy key of a process name (``sim-heliv`` → ``sim``, ``aiip-heliv-ir`` → ``aiip``)."""
    head = name.split("-", 1)[0]
    return head if head in POLICIES else name


def policy_for(name: str) -> RestartPolicy:
    return POLICIES.get(kind_of(name), RestartPolicy(False, why="no policy for this process"))


@dataclass
class Supervised:
    """A child the launcher keeps running: how to start it again, and what happened to it."""

    name: str
    cmd: list[str]
    log_path: Path | None
    wrap: tuple[str, ...] = ()
    child: Child | None = None
    restarts: int = 0
    exits: list[int] = field(default_factory=list)
    restarted_at: float = -1e9  # monotonic time of the last restart
    gave_up: bool = False

    def start(self) -> Child:
        self.child = spawn(self.name, self.cmd, log_path=self.log_path, wrap=self.wrap)
        return self.child


class Supervisor:
    """Starts children and restarts those that die, following :data:`POLICIES`.

    :meth:`check` is called from the launcher's loop: it reaps dead children, restarts the
    ones whose policy allows it and returns False once a child died that may not (or may no
    more) be restarted. ``events`` lists what happened, for ``summary.json``. A fault injector
    takes a child out (:meth:`take`) and puts it back (:meth:`put_back`) from its own thread:
    one lock orders that against the loop's look at the children (an injected ``kill -9``
    once met the loop iterating them: "dictionary changed size during iteration")."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.items: dict[str, Supervised] = {}
        self.events: list[dict[str, Any]] = []
        self._clock = clock
        self._t0 = clock()
        self._lock = threading.RLock()
        self.stopping = False

    def add(self, name: str, cmd: Sequence[str], *, log_path: Path | None, wrap=()) -> Child:
        item = Supervised(name, list(cmd), log_path, tuple(wrap))
        with self._lock:
            self.items[name] = item
            return item.start()

    def take(self, name: str) -> Supervised:
        """Take ``name`` out of supervision (a fault is about to kill it): never restarted
        by :meth:`check` until :meth:`put_back`."""
        with self._lock:
            return self.items.pop(name)

    def put_back(self, item: Supervised) -> None:
        """Supervise ``item`` again (restarted by the fault that took it)."""
        with self._lock:
            self.items[item.name] = item

    def _items(self) -> list[Supervised]:
        with self._lock:
            return list(self.items.values())

    @property
    def children(self) -> list[Child]:
        return [i.child for i in self._items() if i.child is not None]

    def _event(self, name: str, what: str, **extra: Any) -> None:
        ev = {"t_wall": round(self._clock() - self._t0, 3), "process": name, "event": what}
        ev.update(extra)
        self.events.append(ev)
        log.warning("%s: %s %s", name, what, extra or "")

    def check(self) -> bool:
        """Restart what may be restarted; False if a child is gone for good."""
        ok = True
        dead: list[tuple[Supervised, int]] = []
        with self._lock:  # a child taken out meanwhile is not seen dead here
            for item in self.items.values():
                c = item.child
                if c is None or c.alive() or self.stopping:
                    if item.gave_up:
                        ok = False
                    continue
                item.exits.append(c.proc.returncode)
                item.child = None
                dead.append((item, c.proc.returncode))
        for item, code in dead:
            pol = policy_for(item.name)
            if pol.restart and item.restarts < pol.max_restarts:
                self._event(item.name, "exited", code=code, log=str(item.log_path))
                time.sleep(pol.backoff)
                with self._lock:
                    if self.stopping or self.items.get(item.name) is not item:
                        continue
                    item.restarts += 1
                    item.restarted_at = self._clock()
                    item.start()
                self._event(item.name, "restarted", restart=item.restarts)
            else:
                why = pol.why if not pol.restart else f"restarted {item.restarts} times already"
                self._event(item.name, "exited for good", code=code, why=why)
                item.gave_up = True
                ok = False
        return ok

    def restarting(self, grace: float) -> set[str]:
        """Processes restarted less than ``grace`` s ago (their blackboard may be away)."""
        now = self._clock()
        return {i.name for i in self._items() if now - i.restarted_at < grace}

    def stop(self, *, grace: float = 5.0, names: Sequence[str] | None = None) -> None:
        self.stopping = True
        chosen = [i for i in self._items() if names is None or i.name in names]
        stop_children([i.child for i in chosen if i.child is not None], grace=grace)

    def summary(self) -> dict[str, Any]:
        return {
            "restarts": {i.name: i.restarts for i in self._items() if i.restarts},
            "events": list(self.events),
        }


def wait_listening(
    endpoint: str, *, timeout: float, alive: Callable[[], bool] = lambda: True
) -> bool:
    """Wait until something accepts TCP connections at ``endpoint`` (``tcp/…`` or ``tls/…``
    ``host:port``); False on timeout or when ``alive()`` says the listener is gone."""
    import socket

    addr = endpoint.split("/", 1)[-1].split("#")[0]
    host, _, port = addr.rpartition(":")
    host = "127.0.0.1" if host in ("0.0.0.0", "", "localhost") else host.strip("[]")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with socket.create_connection((host, int(port)), timeout=0.5):
                return True
        except OSError:
            if not alive():
                return False
            time.sleep(0.05)
    return False
