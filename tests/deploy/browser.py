"""Headless Chromium driven over the DevTools protocol (a small client on ``websockets``).

Used by the report's browser test: load a page, wait until its ``<video>`` elements can play,
collect console errors and uncaught exceptions, take a screenshot. Chromium comes from Debian's
packages (``apt-get install chromium``; ``.ci/run`` installs it when missing).
"""

from __future__ import annotations

import asyncio
import base64
import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--autoplay-policy=no-user-gesture-required",
    "--window-size=1280,2200",
)


def chromium_path() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@dataclass
class PageCheck:
    screenshot: bytes = b""
    video_states: list[dict[str, Any]] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)  # console errors, exceptions, failed loads
    title: str = ""


class _Cdp:
    def __init__(self, ws: Any) -> None:
        self.ws = ws
        self.next_id = 0
        self.events: list[dict[str, Any]] = []

    async def call(self, method: str, **params: Any) -> dict[str, Any]:
        self.next_id += 1
        my_id = self.next_id
        await self.ws.send(json.dumps({"id": my_id, "method": method, "params": params}))
        while True:
            msg = json.loads(await asyncio.wait_for(self.ws.recv(), 30))
            if msg.get("id") == my_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)

    async def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            try:
                self.events.append(json.loads(await asyncio.wait_for(self.ws.recv(), left)))
            except asyncio.TimeoutError:
                return


_VIDEO_STATE = """JSON.stringify(Array.from(document.querySelectorAll('video')).map(v => ({
  src: v.currentSrc, readyState: v.readyState, error: v.error ? v.error.message || v.error.code
  : null, width: v.videoWidth, height: v.videoHeight})))"""


async def _check(ws_url: str, url: str, timeout: float) -> PageCheck:
    import websockets

    out = PageCheck()
    async with websockets.connect(ws_url, max_size=64 * 2**20) as ws:
        cdp = _Cdp(ws)
        for domain in ("Page", "Runtime", "Log", "Network"):
            await cdp.call(f"{domain}.enable")
        await cdp.call("Page.navigate", url=url)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            await cdp.pump(0.5)
            res = await cdp.call("Runtime.evaluate", expression=_VIDEO_STATE, returnByValue=True)
            states = json.loads(res["result"]["value"])
            ready = await cdp.call(
                "Runtime.evaluate", expression="document.readyState", returnByValue=True
            )
            if ready["result"]["value"] == "complete" and all(
                s["readyState"] >= 2 or s["error"] for s in states
            ):
                break
        out.video_states = states
        title = await cdp.call("Runtime.evaluate", expression="document.title", returnByValue=True)
        out.title = title["result"]["value"]
        shot = await cdp.call("Page.captureScreenshot", format="png", captureBeyondViewport=True)
        out.screenshot = base64.b64decode(shot["data"])
        for ev in cdp.events:
            method, params = ev.get("method"), ev.get("params", {})
            if method == "Runtime.consoleAPICalled" and params.get("type") == "error":
                out.errors.append(
                    "console: " + " ".join(str(a.get("value", a)) for a in params["args"])
                )
            elif method == "Runtime.exceptionThrown":
                out.errors.append(f"exception: {params['exceptionDetails'].get('text')}")
            elif method == "Log.entryAdded" and params["entry"]["level"] == "error":
                out.errors.append(
                    f"log: {params['entry'].get('text')} {params['entry'].get('url', '')}"
                )
            elif method == "Network.loadingFailed" and not params.get("canceled"):
                out.errors.append(f"load failed: {params.get('errorText')}")
    return out


def check_page(path: Path, *, timeout: float = 30.0) -> PageCheck:
    """Open ``path`` in a fresh headless Chromium (own empty profile) and check it."""
    exe = chromium_path()
    if exe is None:
        raise FileNotFoundError("chromium is not installed (apt-get install chromium)")
    # chromium's helper processes may still write to the profile while it is removed
    with tempfile.TemporaryDirectory(
        prefix="comets-chromium-", ignore_cleanup_errors=True
    ) as profile:
        proc = subprocess.Popen(
            [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0",
             "about:blank"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,  # its own process group: stopped as a whole below
        )  # fmt: skip
        try:
            browser_ws = _devtools_url(proc, timeout=30.0)
            port = int(re.search(r":(\d+)/", browser_ws).group(1))
            page_ws = _page_target(port)
            return asyncio.run(_check(page_ws, path.resolve().as_uri(), timeout))
        finally:
            _stop_group(proc)


def _stop_group(proc: subprocess.Popen) -> None:
    """Stop chromium's process group: the browser and the helpers it started."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(10)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        pass
    time.sleep(0.2)
    try:
        os.killpg(proc.pid, signal.SIGKILL)  # any helper still there
    except ProcessLookupError:
        pass
    proc.wait()


def _devtools_url(proc: subprocess.Popen, timeout: float) -> str:
    deadline = time.monotonic() + timeout
    assert proc.stderr is not None
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line and proc.poll() is not None:
            raise RuntimeError(f"chromium exited with {proc.returncode} before DevTools opened")
        m = re.search(r"DevTools listening on (ws://\S+)", line)
        if m:
            return m.group(1)
    raise RuntimeError("chromium's DevTools did not open")


def _page_target(port: int) -> str:
    import urllib.request

    for _ in range(50):
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5) as r:
            pages = [t for t in json.load(r) if t.get("type") == "page"]
        if pages:
            return pages[0]["webSocketDebuggerUrl"]
        time.sleep(0.1)
    raise RuntimeError("chromium shows no page target")
