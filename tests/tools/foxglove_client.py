"""A Foxglove WebSocket client as Foxglove speaks the protocol (``websocket-client``), for the live-view tests.

Subprotocol ``foxglove.sdk.v1``; JSON ``advertise`` / ``subscribe``; binary message data: opcode 1, uint32
subscription id, uint64 log time, payload.
"""

from __future__ import annotations

import json
import struct
import time

import websocket


class FoxgloveClient:
    def __init__(self, port: int, timeout_s: float = 5.0) -> None:
        self.ws = websocket.create_connection(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"],
                                              timeout=timeout_s)
        self.channels: dict[str, dict] = {}
        self._subs: dict[int, str] = {}
        self.got: dict[str, list[bytes]] = {}
        self.closed = False
        self.follow: set[str] = set()
        """Topics to subscribe to as soon as they are advertised (``pvtol fly`` advertises each topic with its first
        message)."""

    def _recv(self, timeout_s: float):
        self.ws.settimeout(max(timeout_s, 0.01))
        if self.closed:
            time.sleep(min(timeout_s, 0.05))
            return None
        try:
            msg = self.ws.recv()
        except websocket.WebSocketTimeoutException:
            return None
        except (websocket.WebSocketConnectionClosedException, OSError):
            self.closed = True  # the server stopped: what it sent before has been read
            return None
        if not msg:  # a close frame
            self.closed = True
        elif isinstance(msg, str):
            m = json.loads(msg)
            if m.get("op") == "advertise":
                new = [c["topic"] for c in m["channels"] if c["topic"] not in self.channels]
                self.channels.update({c["topic"]: c for c in m["channels"]})
                wanted = [t for t in new if t in self.follow and t not in self.got]
                if wanted:
                    self.subscribe(wanted)
        elif msg and msg[0] == 1:
            sub, _log_time = struct.unpack_from("<IQ", msg, 1)
            self.got[self._subs[sub]].append(msg[13:])
        return msg

    def wait_for_channels(self, topics, timeout_s: float = 5.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not set(topics) <= set(self.channels) and time.monotonic() < deadline:
            self._recv(deadline - time.monotonic())
        missing = set(topics) - set(self.channels)
        assert not missing, f"not advertised: {sorted(missing)} (have {sorted(self.channels)})"

    def subscribe(self, topics) -> None:
        self.wait_for_channels(topics)
        subs = {len(self._subs) + 1 + k: t for k, t in enumerate(topics)}
        self._subs.update(subs)
        for t in subs.values():
            self.got.setdefault(t, [])
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": k, "channelId": self.channels[t]["id"]} for k, t in subs.items()]}))

    def receive(self, until, timeout_s: float) -> None:
        """Read until ``until(self.got)`` holds or the time-out."""
        deadline = time.monotonic() + timeout_s
        while not until(self.got) and time.monotonic() < deadline:
            self._recv(deadline - time.monotonic())

    def json(self, topic: str) -> list[dict]:
        return [json.loads(b) for b in self.got[topic]]

    def close(self) -> None:
        self.ws.close()
