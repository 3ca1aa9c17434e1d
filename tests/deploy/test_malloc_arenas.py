"""Every ``comets`` process allocates from a few malloc arenas (deploy.malloc_arenas)."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's arenas")

# Eight threads alive at once, each allocating: glibc gives each its own arena up to its limit,
# and malloc_stats() prints one "Arena N:" block per arena on stderr.
COUNT_ARENAS = """
import ctypes, sys, threading
{limit}
barrier = threading.Barrier(9)
def work():
    keep = [bytearray(200_000) for _ in range(4)]
    barrier.wait()
    barrier.wait()
threads = [threading.Thread(target=work) for _ in range(8)]
for t in threads:
    t.start()
barrier.wait()
ctypes.CDLL("libc.so.6").malloc_stats()
barrier.wait()
"""


def arenas(limit: str, env_arenas: str | None = None) -> int:
    env = {"PATH": "/usr/bin:/bin"}
    if env_arenas is not None:
        env["MALLOC_ARENA_MAX"] = env_arenas
    out = subprocess.run(
        [sys.executable, "-c", COUNT_ARENAS.format(limit=limit)],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        check=True,
    )
    return sum(line.startswith("Arena ") for line in out.stderr.splitlines())


def test_limit_arenas_caps_the_arenas_threads_open():
    limit = "from deploy.malloc_arenas import limit_arenas; assert limit_arenas(2)"
    assert arenas("") > 2  # glibc's default: an arena per thread, here
    assert arenas(limit) <= 2


def test_the_environment_wins_over_limit_arenas():
    limit = "from deploy.malloc_arenas import limit_arenas; assert not limit_arenas(2)"
    assert arenas(limit, env_arenas="6") > 2


def test_every_comets_command_limits_its_arenas(monkeypatch, capsys):
    import deploy.cli as cli

    calls = []
    monkeypatch.setattr(cli.malloc_arenas, "limit_arenas", lambda: calls.append(1) or True)
    assert cli.main([]) == 2  # no command: the help, after the limit
    assert calls == [1]
