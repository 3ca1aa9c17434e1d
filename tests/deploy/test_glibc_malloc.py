"""Every ``comets`` process allocates from a few malloc arenas (deploy.glibc_malloc)."""

from __future__ import annotations

import platform
import subprocess
import sys
from pathlib import Path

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
    limit = "from deploy.glibc_malloc import limit_arenas; assert limit_arenas(2)"
    assert arenas("") > 2  # glibc's default: an arena per thread, here
    assert arenas(limit) <= 2


def test_the_environment_wins_over_limit_arenas():
    limit = "from deploy.glibc_malloc import limit_arenas; assert not limit_arenas(2)"
    assert arenas(limit, env_arenas="6") > 2


def test_every_comets_command_limits_its_arenas(monkeypatch, capsys):
    import deploy.cli as cli

    calls = []
    monkeypatch.setattr(cli.glibc_malloc, "limit_arenas", lambda: calls.append(1) or True)
    assert cli.main([]) == 2  # no command: the help, after the limit
    assert calls == [1]


# 40 MB in 100 kB blocks (below glibc's mmap threshold: inside the arena), then every block
# freed but each tenth: the holes stay in the process until trimmed
HOLES = """
import sys
from deploy.glibc_malloc import trim
def rss():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
blocks = [b"x" * 100_000 for _ in range(400)]
blocks = blocks[::10]
before = rss()
assert trim()
print(before, rss())
"""


def test_trim_gives_freed_holes_back():
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(Path(__file__).parents[2])}
    out = subprocess.run(
        [sys.executable, "-c", HOLES], capture_output=True, text=True, timeout=60, env=env
    )
    assert out.returncode == 0, out.stderr
    before, after = (int(x) for x in out.stdout.split())
    assert before - after > 20_000, (before, after)  # KiB: most of the 36 MB of holes


def test_every_comets_command_trims_its_memory(monkeypatch, capsys):
    import deploy.cli as cli

    calls = []
    monkeypatch.setattr(cli.glibc_malloc, "trim_every", lambda: calls.append(1))
    assert cli.main([]) == 2
    assert calls == [1]
