"""A minimal Foxglove WebSocket client for the live-view tests, as the Foxglove app behaves.

The Foxglove SDK's server (foxglove-sdk 0.30.3) sends a channel's ``advertise`` before it records
the channel as advertised to that client. A client that subscribes the moment the advertisement
arrives can therefore get ``{"op": "status", "message": "Unknown channel ID: N"}`` back and no
data. This client subscribes again once the server has had a moment (measured here: 7 of 73 runs
of the mission's live test hit the race, and got no data for 120 s without the retry).
"""

from __future__ import annotations

import asyncio
import json
import re
import time
from typing import Any

import websockets

SUBPROTOCOL = "foxglove.sdk.v1"
UNKNOWN_CHANNEL = re.compile(r"Unknown channel ID: (\d+)")
RESUBSCRIBE_AFTER_S = 0.1


async def connect(port: int, timeout: float) -> Any:
    """Connect to ``ws://127.0.0.1:port``, retrying until the server listens (or ``timeout``)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL])
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.2)


class Subscriber:
    """Subscriptions of one connection; re-sends one the server refused as an unknown channel."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws
        self.channels: dict[int, dict[str, Any]] = {}  # advertised, by channel id
        self.by_subscription: dict[int, dict[str, Any]] = {}  # subscribed channel, by sub id
        self.resubscribed = 0
        self._next_id = 0

    def advertised(self, msg: dict[str, Any]) -> None:
        if msg.get("op") == "advertise":
            self.channels.update({c["id"]: c for c in msg["channels"]})

    async def subscribe(self, channel_ids: list[int]) -> None:
        subs = []
        for cid in channel_ids:
            subs.append({"id": self._next_id, "channelId": cid})
            self.by_subscription[self._next_id] = self.channels[cid]
            self._next_id += 1
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    async def recv(self, timeout: float) -> str | bytes:
        """The next message; a refused subscription is sent again (and not returned)."""
        while True:
            data = await asyncio.wait_for(self.ws.recv(), timeout)
            if isinstance(data, bytes):
                return data
            msg = json.loads(data)
            refused = None
            if msg["op"] == "status":
                refused = UNKNOWN_CHANNEL.search(msg.get("message", ""))
            if refused is None or int(refused.group(1)) not in self.channels:
                self.advertised(msg)
                return data
            cid = int(refused.group(1))
            self.by_subscription = {s: c for s, c in self.by_subscription.items() if c["id"] != cid}
            await asyncio.sleep(RESUBSCRIBE_AFTER_S)
            self.resubscribed += 1
            await self.subscribe([cid])
