"""``comets bb``, ``comets router`` and ``comets demo`` from the command line."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from blackboard.config import free_port
from blackboard.core import Blackboard
from blackboard.mesh import Mesh
from deploy.cli import main

from .helpers import wait_for


@pytest.fixture
def mesh():
    with Mesh("clitest") as m:
        yield m


def _args(mesh: Mesh) -> list[str]:
    return ["--connect", mesh.endpoint, "--mission", "clitest"]


def test_put_then_get_json(mesh, capsys):
    reader = mesh.node("reader")
    reader.watch("cli/**", lambda r: None)
    assert main(["bb", "put", "cli/x", '{"p": 0.25}', "--linger", "0", *_args(mesh)]) == 0
    assert wait_for(lambda: reader.read("cli/x"))
    assert reader.read("cli/x").value == {"p": 0.25}
    writer = mesh.node("writer")
    writer.write("cli/y", {"cov": [[2.0, 0.0], [0.0, 2.0]], "b": b"\x01"})
    capsys.readouterr()
    assert main(["bb", "get", "cli/y", "--json", *_args(mesh)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out[0]["key"] == "cli/y" and out[0]["writer"] == "writer" and out[0]["seq"] == 1
    assert out[0]["value"]["cov"] == [[2.0, 0.0], [0.0, 2.0]]
    assert out[0]["value"]["b"] == {"$base64": "AQ=="}
    assert main(["bb", "get", "cli/none", *_args(mesh)]) == 1


def test_put_refused_for_owned_slot(mesh, capsys):
    owner = mesh.node("owner")
    owner.write("cli/owned", 1)
    assert main(["bb", "put", "cli/owned", "2", "--linger", "0", *_args(mesh)]) == 1
    assert "already written by node 'owner'" in capsys.readouterr().err


def test_nodes_stats_watch(mesh, capsys):
    a = mesh.node("alpha")
    a.write("cli/s", 1)
    assert main(["bb", "nodes", "--json", "--wait", "0.2", *_args(mesh)]) == 0
    assert json.loads(capsys.readouterr().out) == ["alpha"]
    assert main(["bb", "stats", "--json", *_args(mesh)]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["alpha"]["sent"]["control"] == 1
    assert main(["bb", "stats", *_args(mesh)]) == 0
    assert "alpha: sent[control=1" in capsys.readouterr().out
    # watch prints the current value first (late joiner), then stops after --count
    assert main(["bb", "watch", "cli/*", "--count", "1", "--json", *_args(mesh)]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[0])
    assert line["key"] == "cli/s" and line["value"] == 1


def test_nodes_says_when_there_are_none(mesh, capsys):
    assert main(["bb", "nodes", "--wait", "0.1", "--mission", "empty", *_args(mesh)[:2]]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and "no live nodes in mission 'empty'" in captured.err


def test_router_command_and_client_nodes():
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "deploy", "router", "--listen", f"tcp/127.0.0.1:{port}"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()
        assert f"tcp/127.0.0.1:{port}" in line
        ep = (f"tcp/127.0.0.1:{port}",)
        with (
            Blackboard.open("r", "w", mode="client", connect=ep) as w,
            Blackboard.open("r", "r", mode="client", connect=ep) as r,
        ):
            w.write("k", "v")
            assert wait_for(lambda: r.read("k"))
            assert r.read("k").value == "v"
    finally:
        proc.terminate()
        assert proc.wait(10) == 0


def test_demo_runs_and_exits_zero():
    out = subprocess.run(
        [sys.executable, "-m", "deploy", "demo", "--duration", "1.5", "--quiet"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "demo OK" in out.stdout and "second writer refused" in out.stdout
    assert "latecomer reads the current state of 3/3 nodes" in out.stdout
