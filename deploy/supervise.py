"""The launcher's child processes: start one node process, tell whether it lives, stop them all
in order (SIGTERM, a grace period, then SIGKILL)."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

#: Environment variable set for launched nodes: the launcher's pid (they die with it).
PARENT_ENV = "COMETS_LAUNCHER_PID"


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
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + grace
    for c in children:
        try:
            c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            log.warning("node %s did not stop within %.0f s: killed", c.name, grace)
            c.proc.kill()
            c.proc.wait()
