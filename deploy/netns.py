"""Network-namespace hosts for ``comets launch --hosts netns``: each UAV and the ground station
on its own network stack, so the mission's traffic really crosses (virtual) links.

::

    root namespace: bridge cb<pid> 10.77.0.1/24  ◀── the launcher's Zenoh router listens here
        ├── veth ── namespace comets-<pid>-ground  eth0 10.77.0.2/24  (DACLE, control, AIIPs)
        ├── veth ── namespace comets-<pid>-marvin  eth0 10.77.0.10/24 (vehicle, on-board AIIP)
        └── veth ── ...

Only 10.77.0.0/24 is used, only between these hosts (the project's own test hosts). Everything
is created on entry and removed on exit (also after an error or Ctrl-C); leftovers of a
launcher that died (``kill -9``) are removed by the next one, which finds them by the pid in
their names. One netns launch at a time per machine (a lock file): the subnet is fixed.
Needs root and iproute2's ``ip``.
"""

from __future__ import annotations

import fcntl
import logging
import os
import re
import subprocess
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from deploy.watchdog import pid_alive

log = logging.getLogger(__name__)

SUBNET = "10.77.0"
PREFIX_LEN = 24
ROUTER_IP = f"{SUBNET}.1"
GROUND_IP = f"{SUBNET}.2"
FIRST_VEHICLE_IP = 10
NS_PREFIX = "comets-"
BRIDGE_PREFIX = "cb"
VETH_PREFIX = "cv"
LOCK_PATH = Path("/run" if Path("/run").is_dir() else tempfile.gettempdir()) / "comets-netns.lock"


class NetnsError(RuntimeError):
    """Namespaces could not be set up (not root, no ``ip``, a command failed)."""


def available() -> str | None:
    """``None`` if netns hosts can be created here, else the reason why not."""
    if os.geteuid() != 0:
        return "network namespaces need root"
    try:
        subprocess.run(["ip", "netns", "list"], check=True, capture_output=True, timeout=10)
    except (OSError, subprocess.SubprocessError) as exc:
        return f"`ip netns` does not work here: {exc}"
    return None


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    res = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    if check and res.returncode != 0:
        raise NetnsError(f"ip {' '.join(args)}: {res.stderr.strip() or res.returncode}")
    return res


def cleanup_stale() -> list[str]:
    """Remove namespaces and bridges left by launchers that are no longer running."""
    removed = []
    ns_list = _ip("netns", "list", check=False).stdout.split("\n")
    for line in ns_list:
        name = line.split(" ", 1)[0].strip()
        m = re.fullmatch(rf"{NS_PREFIX}(\d+)-.+", name)
        if m and not pid_alive(int(m.group(1))):
            _ip("netns", "del", name, check=False)
            removed.append(name)
    for line in _ip("-o", "link", "show", "type", "bridge", check=False).stdout.split("\n"):
        m = re.match(rf"\d+: ({BRIDGE_PREFIX}(\d+))[:@]", line)
        if m and not pid_alive(int(m.group(2))):
            _ip("link", "del", m.group(1), check=False)
            removed.append(m.group(1))
    if removed:
        log.warning("removed leftovers of a dead launcher: %s", ", ".join(removed))
    return removed


class NetnsHosts:
    """Context manager: one network namespace per host, joined by a bridge (module docstring).

    Parameters
    ----------
    hosts
        host names; ``"ground"`` gets 10.77.0.2, the others 10.77.0.10, .11, ...
    lock_timeout
        seconds to wait for another netns launch on this machine to finish.
    link_delay_ms, link_rate_mbit
        optional air-link emulation (``tc``) on each vehicle
        host's link, both directions: one-way delay (ms, needs the kernel's netem) and rate
        (Mbit/s). The ground station's link (its LAN) is left as is.
    """

    def __init__(
        self,
        hosts: Sequence[str],
        *,
        lock_timeout: float = 600.0,
        link_delay_ms: float | None = None,
        link_rate_mbit: float | None = None,
    ) -> None:
        for name, v in (("link_delay_ms", link_delay_ms), ("link_rate_mbit", link_rate_mbit)):
            if v is not None and not (v > 0 and v < 1e6):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        # the queueing discipline of a shaped link: netem for a delay (it also takes a rate),
        # else a token bucket (tbf is in every kernel; netem is a module some lack)
        self.netem: list[str] = []
        if link_delay_ms is not None:
            self.netem = ["netem", "delay", f"{link_delay_ms:g}ms"]
            if link_rate_mbit is not None:
                self.netem += ["rate", f"{link_rate_mbit:g}mbit"]
        elif link_rate_mbit is not None:
            burst = max(32 * 1024, int(link_rate_mbit * 1e6 / 8 / 50))  # ≥ 20 ms of traffic
            self.netem = ["tbf", "rate", f"{link_rate_mbit:g}mbit", "burst", str(burst)]
            self.netem += ["latency", "500ms"]
        if len(set(hosts)) != len(hosts):
            raise ValueError(f"host names must be unique, got {list(hosts)}")
        if len(hosts) > 200:
            raise ValueError("at most 200 hosts fit in 10.77.0.0/24")
        for h in hosts:
            if not re.fullmatch(r"[A-Za-z0-9_]+", h):
                raise ValueError(f"host name {h!r}: letters, digits and _ only")
        self.hosts = list(hosts)
        self.lock_timeout = lock_timeout
        self.tag = str(os.getpid())
        self.bridge = f"{BRIDGE_PREFIX}{self.tag}"
        self._addresses: dict[str, str] = {}
        k = FIRST_VEHICLE_IP
        for h in self.hosts:
            if h == "ground":
                self._addresses[h] = GROUND_IP
            else:
                self._addresses[h] = f"{SUBNET}.{k}"
                k += 1
        self._lock_fd: int | None = None
        self._created: list[tuple[str, str]] = []  # ("netns"|"link", name), in creation order

    @property
    def router_address(self) -> str:
        return ROUTER_IP

    def namespace(self, host: str) -> str:
        return f"{NS_PREFIX}{self.tag}-{host}"

    def address(self, host: str) -> str:
        return self._addresses[host]

    def wrap(self, host: str) -> list[str]:
        """The command prefix that runs a program in ``host``'s namespace."""
        return ["ip", "netns", "exec", self.namespace(host)]

    # -- life cycle ------------------------------------------------------------------------
    def _lock(self) -> None:
        reason = available()
        if reason:
            raise NetnsError(reason)
        fd = os.open(LOCK_PATH, os.O_RDWR | os.O_CREAT, 0o644)
        deadline = time.monotonic() + self.lock_timeout
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    os.close(fd)
                    raise NetnsError(f"another netns launch holds {LOCK_PATH}") from None
                time.sleep(0.2)
        self._lock_fd = fd

    def create(self) -> NetnsHosts:
        self._lock()
        try:
            cleanup_stale()
            _ip("link", "add", self.bridge, "type", "bridge")
            self._created.append(("link", self.bridge))
            _ip("addr", "add", f"{ROUTER_IP}/{PREFIX_LEN}", "dev", self.bridge)
            _ip("link", "set", self.bridge, "up")
            for i, host in enumerate(self.hosts):
                ns = self.namespace(host)
                outer, inner = f"{VETH_PREFIX}{self.tag}h{i}", f"{VETH_PREFIX}{self.tag}n{i}"
                _ip("netns", "add", ns)
                self._created.append(("netns", ns))
                _ip("link", "add", outer, "type", "veth", "peer", "name", inner)
                self._created.append(("link", outer))  # deleting one end deletes both
                _ip("link", "set", inner, "netns", ns)
                _ip("-n", ns, "link", "set", inner, "name", "eth0")
                _ip("-n", ns, "addr", "add", f"{self.address(host)}/{PREFIX_LEN}", "dev", "eth0")
                _ip("-n", ns, "link", "set", "eth0", "up")
                _ip("-n", ns, "link", "set", "lo", "up")
                _ip("link", "set", outer, "master", self.bridge)
                _ip("link", "set", outer, "up")
                if self.netem and host != "ground":
                    self._shape(outer, None)  # ground → vehicle
                    self._shape("eth0", ns)  # vehicle → ground
        except BaseException:
            self.remove()
            raise
        log.info(
            "netns hosts: %s%s",
            ", ".join(f"{h}={self.address(h)}" for h in self.hosts),
            f" (vehicle links: {' '.join(self.netem)})" if self.netem else "",
        )
        return self

    def _shape(self, dev: str, ns: str | None) -> None:
        cmd = ["tc", "qdisc", "add", "dev", dev, "root", *self.netem]
        if ns is not None:
            cmd = ["ip", "netns", "exec", ns, *cmd]
        try:
            res = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
        except OSError as exc:
            raise NetnsError(f"link emulation needs tc (iproute2): {exc}") from None
        if res.returncode != 0:
            hint = ""
            if self.netem[0] == "netem" and "unknown" in res.stderr:
                hint = " (this kernel has no netem: --link-delay is unavailable, --link-rate works)"
            raise NetnsError(f"{' '.join(cmd)}: {res.stderr.strip() or res.returncode}{hint}")

    def remove(self) -> None:
        """Delete everything created (idempotent; never raises)."""
        for what, name in reversed(self._created):
            try:
                if what == "netns":
                    _ip("netns", "del", name, check=False)
                else:
                    _ip("link", "del", name, check=False)
            except Exception as exc:  # noqa: BLE001 - go on removing the rest
                log.warning("removing %s %s failed: %s", what, name, exc)
        self._created.clear()
        if self._lock_fd is not None:
            try:
                fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
                os.close(self._lock_fd)
            except OSError as exc:  # the lock goes with the descriptor anyway
                log.debug("releasing the netns lock: %s", exc)
            self._lock_fd = None

    def __enter__(self) -> NetnsHosts:
        return self.create()

    def __exit__(self, *exc: object) -> None:
        self.remove()
