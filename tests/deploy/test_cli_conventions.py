"""One set of CLI conventions: every expected failure is one line on stderr naming the thing,
exit 2 for bad usage or input, 1 for a runtime failure, no traceback; defaults in every
``--help``; ``--version``; ``comets mission`` says where it runs, serves a live view, and writes
a summary when interrupted."""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from blackboard.config import free_port
from deploy.cli import build_parser
from tests.deploy import foxglove_client

SMALL = Path(__file__).parent / "data" / "small.toml"
ROOT = Path(__file__).resolve().parents[2]


def comets(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "deploy", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def _as_a_background_job() -> None:
    """Start as a shell starts ``cmd &``: SIGINT ignored (``kill -INT`` must still stop it)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _truncated_recording(tmp_path: Path) -> Path:
    from deploy.recording import McapRecorder
    from tests.deploy.test_recording import AREA, mission_records

    whole = tmp_path / "whole.mcap"
    rec = McapRecorder(whole, metadata={"scenario": str(SMALL), "seed": "7"}, area=AREA)
    for r in mission_records():
        rec.record(r)
    rec.close()
    cut = tmp_path / "truncated.mcap"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size * 2 // 3])
    return cut


def test_bad_input_gives_one_line_and_the_right_exit_code(tmp_path: Path) -> None:
    existing = tmp_path / "existing_file"
    existing.write_text("x")
    not_image = tmp_path / "notimage.png"
    not_image.write_text("not an image, not a model")
    not_toml = tmp_path / "bad.toml"
    not_toml.write_text("not toml [")
    no_router = f"tcp/127.0.0.1:{free_port('127.0.0.1')}"
    import socket

    taken = socket.socket()  # a live-view port someone else holds
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    taken_port = str(taken.getsockname()[1])
    cases = [
        # (argv, exit code, words the line must contain)
        (["bb", "get", "uav/**", "--connect", no_router], 1, ["comets bb:", no_router]),
        (["replay", "README.md"], 2, ["comets replay:", "README.md", "not a readable MCAP"]),
        (["replay", str(_truncated_recording(tmp_path))], 2, ["truncated.mcap", "MCAP"]),
        (["replay", str(tmp_path / "missing.mcap")], 2, ["no such file", "missing.mcap"]),
        (["mission", "--out", str(existing)], 2, ["comets mission:", "existing_file", "folder"]),
        (["mission", "--scenario", "nosuch"], 2, ["comets mission:", "nosuch"]),
        (["mission", "--speed", "-1"], 2, ["--speed"]),
        (["bench", "nosuchgroup"], 2, ["comets bench:", "nosuchgroup"]),
        (["aiip", "--frames", "x.mp4"], 2, ["comets aiip:", "--poses"]),
        (["aiip", "--json"], 2, ["comets aiip:", "--frames"]),
        (["dacle", "--scenario", "nosuch"], 2, ["comets dacle:", "nosuch"]),
        (["launch", "missing.toml"], 2, ["comets launch:", "missing.toml"]),
        (["soak", str(not_toml), "--out", str(tmp_path / "soak")], 2, ["comets soak:", "TOML"]),
        (["launch", "missing.toml", "--speed", "0"], 2, ["comets launch:", "--speed"]),
        (["node", "dacle", "--mission", "m"], 2, ["comets node:", "--connect"]),
        (["sim", "--scenario", "nosuch"], 2, ["comets sim:", "nosuch"]),
        (
            ["calibrate", str(existing), "--pattern", "9by6", "--out", str(tmp_path / "c.yaml")],
            2,
            ["comets calibrate:", "9by6"],
        ),
        (["stabilize", str(existing), "--out", str(tmp_path / "s.mp4")], 2, ["comets stabilize:"]),
        (
            ["characterize", "--model", str(not_image), "--sensor", "ir"],
            2,
            ["comets characterize:", "notimage.png"],
        ),
        (["mission", "--no-such-option"], 2, ["unrecognized arguments"]),
        (
            [
                "mission",
                "--scenario",
                str(SMALL),
                "--out",
                str(tmp_path / "o"),
                "--live",
                "--live-port",
                taken_port,
                "--no-report",
            ],
            1,
            ["comets mission:", "live view", taken_port],
        ),  # fmt: skip
    ]
    for argv, code, words in cases:
        res = comets(*argv)
        lines = [x for x in res.stderr.splitlines() if x.strip()]
        where = f"comets {' '.join(argv)}: rc={res.returncode} stderr={res.stderr!r}"
        assert res.returncode == code, where
        assert "Traceback" not in res.stderr and ".rs:" not in res.stderr, where
        if argv[-1] != "--no-such-option":  # argparse prints its usage line first
            assert len(lines) == 1, where
        for word in words:
            assert word in lines[-1], where
    taken.close()


def test_debug_shows_the_traceback(tmp_path: Path) -> None:
    res = comets("--debug", "replay", "README.md")
    assert res.returncode != 0 and "Traceback" in res.stderr


def test_version() -> None:
    res = comets("--version")
    assert res.returncode == 0 and res.stdout.startswith("comets-ps ")


def _subparsers(parser: argparse.ArgumentParser, path: str = "comets"):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _subparsers(sub, f"{path} {name}")


def test_every_help_shows_the_defaults() -> None:
    checked = 0
    for path, parser in _subparsers(build_parser()):
        text = " ".join(parser.format_help().split())
        for action in parser._actions:
            if not action.option_strings or action.default in (None, False, argparse.SUPPRESS):
                continue
            if action.default == [] or isinstance(action, argparse._VersionAction):
                continue
            help_text = " ".join((action.help or "").split())
            # an option without help shows no default (and Python 3.10's formatter fails on it)
            assert action.help is not None, f"{path} {action.option_strings[0]}: no help"
            assert "default" in (parser.formatter_class(path)._get_help_string(action) or ""), (
                f"{path} {action.option_strings[0]}: {help_text!r} does not show its default"
            )
            checked += 1
        assert "usage:" in text
    assert checked > 50


async def _first_fix(port: int, timeout: float = 120.0) -> dict:
    """Subscribe to ``/uav/marvin/fix`` once advertised; its channel when the first data came."""
    ws = await foxglove_client.connect(port, timeout)
    async with ws:
        client = foxglove_client.Subscriber(ws)
        while not any(c["topic"] == "/uav/marvin/fix" for c in client.channels.values()):
            await client.recv(timeout)
        fix = next(c for c in client.channels.values() if c["topic"] == "/uav/marvin/fix")
        await client.subscribe([fix["id"]])
        while True:
            data = await client.recv(timeout)
            if isinstance(data, bytes) and data[0] == 0x01:
                return fix


def _live_then_ctrl_c(
    argv: list[str], live: int, *, fix_timeout: float = 120.0, **popen: object
) -> tuple[str, int, str]:
    """Start ``comets ARGV``, take its first stdout line, wait for a LocationFix on the live
    view at ``live``, then SIGINT: ``(first line, exit code, stderr)``."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "deploy", *argv],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"}, **popen,
    )  # fmt: skip
    try:
        first = proc.stdout.readline()
        fix = asyncio.run(_first_fix(live, timeout=fix_timeout))
        assert fix["schemaName"] == "foxglove.LocationFix" and fix["encoding"] == "protobuf"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return first, proc.returncode, err


def test_mission_says_where_it_runs_serves_live_and_writes_a_summary_on_ctrl_c(
    tmp_path: Path,
) -> None:
    listen = f"tcp/127.0.0.1:{free_port('127.0.0.1')}"
    live = free_port("127.0.0.1")
    out = tmp_path / "run"
    first, code, err = _live_then_ctrl_c(
        ["mission", "--scenario", str(SMALL), "--out", str(out), "--listen", listen,
         "--name", "clitest", "--live", "--live-port", str(live), "--speed", "1",
         "--observe", "600", "--no-report"],
        live,
        preexec_fn=_as_a_background_job,
    )  # fmt: skip
    assert "mission clitest" in first and listen in first, first
    assert code == 130, err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["end"] == "interrupted" and summary["format_version"] >= 2
    assert (out / "recording.mcap").stat().st_size > 0


@pytest.mark.slow
def test_launch_serves_the_live_view_and_ctrl_c_writes_a_summary(tmp_path: Path) -> None:
    """``comets launch --live``: the launcher's monitor serves the fleet over the Foxglove
    WebSocket while every node runs as its own process; Ctrl-C ends it with a summary."""
    from tests.deploy.test_launch_e2e import small_mission

    live = free_port("127.0.0.1")
    out = tmp_path / "run"
    said, code, err = _live_then_ctrl_c(
        ["launch", str(small_mission(tmp_path)), "--out", str(out), "--live", "--live-port",
         str(live), "--no-report", "--speed", "1"],  # real time: still running at the Ctrl-C
        live,
        fix_timeout=240.0,
    )  # fmt: skip
    assert f"ws://127.0.0.1:{live}" in said, said
    assert code == 130, err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["end"] == "interrupted"


def test_json_means_stdout_holds_only_json(tmp_path: Path) -> None:
    res = comets("bench", "--json", "--quick", "nosuchgroup")
    assert res.returncode == 2 and res.stdout == ""  # errors never go to stdout
    parser = build_parser()
    for path, sub in _subparsers(parser):
        for action in sub._actions:
            if "--json" in action.option_strings:  # a flag everywhere, never a FILE
                assert action.nargs == 0, f"{path} --json takes a value"


@pytest.mark.parametrize("argv", [["bb", "--help"], ["mission", "--help"], ["replay", "--help"]])
def test_help_exits_zero(argv: list[str]) -> None:
    res = comets(*argv)
    assert res.returncode == 0 and "usage:" in res.stdout


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_standalone_commands_stop_cleanly_on_sigint_and_sigterm(tmp_path: Path, sig) -> None:
    """router, dacle, aiip and linkproxy: either signal ends them in order, exit 0 (also when
    started as a background job, SIGINT ignored by the shell)."""
    router_at = f"tcp/127.0.0.1:{free_port('127.0.0.1')}"
    commands = {
        "router": ["router", "--listen", router_at],
        "dacle": ["dacle", "--mission", "sigtest", "--connect", router_at, "--mode", "client"],
        "aiip": ["aiip", "--connect", router_at, "--mission", "sigtest", "--model", "ir-agc"],
        "linkproxy": ["linkproxy", "--to", router_at],
    }
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs = {}
    try:
        for name, argv in commands.items():
            procs[name] = subprocess.Popen(
                [sys.executable, "-m", "deploy", *argv],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                stdin=subprocess.PIPE,
                text=True,
                cwd=ROOT,
                env=env,
                preexec_fn=_as_a_background_job,
            )
            # each says it runs before it is signalled (the router must be up for dacle)
            stream = procs[name].stderr if name == "linkproxy" else procs[name].stdout
            assert stream.readline().strip(), name
        for name in reversed(list(procs)):
            procs[name].send_signal(sig)
            out, err = procs[name].communicate(timeout=30)
            assert procs[name].returncode == 0, (name, err)
            assert "Traceback" not in err, (name, err)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
