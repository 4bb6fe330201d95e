"""The live view (``supervisor.live_port``, ``swarmrt run --live PORT``) of a real realtime run, seen by a
WebSocket client speaking the Foxglove WebSocket protocol: the channels of run.mcap are advertised, the poses
arrive at >= 10 Hz, and the view survives a client that leaves (cleanly or by dropping its TCP connection)
and one that connects late; the run still ends ok and its run.mcap is whole.
"""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import time

import pytest
from mcap.reader import make_reader

from bus_schemas import keys
from swarmrt.run.mcaplog import RUN_MCAP

from .test_faults import _ticks_logged, wait_for

websockets = pytest.importorskip(
    "websockets.asyncio.client", reason="needs the websockets package (dev extra)"
)
pytestmark = pytest.mark.integration
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


async def _watch(url: str, topics: list[str], seconds: float) -> tuple[dict[str, int], dict[str, list]]:
    """Connect, wait for ``topics`` to be advertised, subscribe to them for ``seconds`` of wall time; returns
    the ``{topic: channel id}`` advertised by the end (a channel is advertised with its first message: CI once
    saw every pose before the first plan) and per topic the ``(timestamp ns, payload)`` received."""
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, open_timeout=10) as ws:
        chans: dict[str, int] = {}
        deadline = time.monotonic() + 10
        while not set(topics) <= set(chans):
            assert time.monotonic() < deadline, f"not advertised within 10 s: {set(topics) - set(chans)}"
            msg = json.loads(await asyncio.wait_for(ws.recv(), 10))
            if msg.get("op") == "advertise":
                chans.update({c["topic"]: c["id"] for c in msg["channels"]})
        subs = {i: t for i, t in enumerate(topics, 1)}
        await ws.send(json.dumps({"op": "subscribe",
                                  "subscriptions": [{"id": i, "channelId": chans[t]} for i, t in subs.items()]}))  # fmt: skip
        got: dict[str, list] = {t: [] for t in topics}
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            try:
                frame = await asyncio.wait_for(ws.recv(), left)
            except TimeoutError:
                break
            if isinstance(frame, bytes) and frame[0] == 0x01:  # MessageData: op, u32 subscription, u64 time
                sub, ts = struct.unpack_from("<IQ", frame, 1)
                got[subs[sub]].append((ts, frame[13:]))
            elif isinstance(frame, str) and (msg := json.loads(frame)).get("op") == "advertise":
                chans.update({c["topic"]: c["id"] for c in msg["channels"]})  # a channel's first message came
        return chans, got


def _drop_tcp(port: int) -> None:
    """A client that upgrades and then vanishes without a close handshake."""
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    s.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
              b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
              b"Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n")  # fmt: skip
    assert s.recv(4096).startswith(b"HTTP/1.1 101")
    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # RST on close
    s.close()


def test_live_view_advertises_the_channels_and_streams_poses_at_10_hz(launch, free_port):
    port = free_port()
    launcher, cfg, out = launch("clock=realtime", "duration_s=14", f"supervisor.live_port={port}")
    wait_for(lambda: _ticks_logged(out), 60, "the run to start")
    url, M = f"ws://127.0.0.1:{port}", cfg.build_scenario().n_uav
    topics = ["/uav0/pose", f"/uav{M - 1}/pose", "/formation", keys.state(cfg.swarm, 0)]
    for attempt in ("first client", "client after a clean leave and a dropped TCP client"):
        chans, got = asyncio.run(_watch(url, topics, 2.0))
        assert {"/log", "/links", "/uav0/plan"} <= set(chans)
        for t in ("/uav0/pose", f"/uav{M - 1}/pose"):
            stamps = [ts for ts, _ in got[t]]
            rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1e9) if len(stamps) > 2 else 0.0
            print(f"\n{attempt}: {t} {len(stamps)} poses in 2 s of wall time, {rate:.1f} Hz of sim time")
            assert len(stamps) >= 20 and rate >= 10.0  # >= 10 Hz, on the wall clock and on the sim clock
            assert stamps == sorted(stamps)
            pose = json.loads(got[t][-1][1])
            assert pose["frame_id"] == "world" and set(pose["pose"]["position"]) == {"x", "y", "z"}
        assert len(got["/formation"]) >= 20 and len(got[keys.state(cfg.swarm, 0)]) >= 20
        _drop_tcp(port)
    assert launcher.wait() == 0
    m = json.loads((out / "metrics.json").read_text())
    print(f"deadline miss rate with the live view: {100 * m['deadline_miss_rate']:.2f} %")
    with open(out / RUN_MCAP, "rb") as f:
        stats = make_reader(f).get_summary().statistics
    assert stats.message_count > 0 and m["verdict"] == "ok"
