"""Bus between two real processes on loopback (peer mode, scouting off, fresh ports).

The peer is tests/integration/_bus_peer.py, started with ``sys.executable`` (spawned, never forked). Every
process started here is killed and reaped in the fixture's teardown, even when a test fails. Waits use
generous deadlines; nothing asserts on wall-clock durations.
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from bus_schemas import Command, DroneState, Sequencer, SimClock, keys
from swarmrt.bus import Bus, BusConfig, loopback_config

pytestmark = pytest.mark.integration

PEER = Path(__file__).with_name("_bus_peer.py")
SWARM = "itest"


class Peer:
    """A running _bus_peer.py with line-oriented, deadline-bounded stdout reads."""

    def __init__(self, port: int, connect: int, uav: int) -> None:
        self.proc = subprocess.Popen(
            [
                sys.executable,
                str(PEER),
                "--port",
                str(port),
                "--connect",
                str(connect),
                "--swarm",
                SWARM,
                "--uav",
                str(uav),
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            bufsize=0,
        )
        self._buf = b""

    def readline(self, timeout: float) -> str:
        deadline = time.monotonic() + timeout
        assert self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        while b"\n" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("peer printed no line in time")
            ready, _, _ = select.select([fd], [], [], left)
            if ready:
                chunk = os.read(fd, 4096)
                if not chunk:
                    raise EOFError(f"peer exited (rc={self.proc.poll()}) before printing a line")
                self._buf += chunk
        line, self._buf = self._buf.split(b"\n", 1)
        return line.decode()

    def quit(self, timeout: float = 10.0) -> dict:
        assert self.proc.stdin is not None
        self.proc.stdin.write(b"quit\n")
        self.proc.stdin.flush()
        out = json.loads(self.readline(timeout))
        assert self.proc.wait(timeout) == 0
        return out

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)


@pytest.fixture
def spawn_peer() -> Iterator[Callable[[int, int, int], Peer]]:
    """Factory of peers; all are killed and reaped at teardown."""
    peers: list[Peer] = []

    def spawn(port: int, connect: int, uav: int = 1) -> Peer:
        peer = Peer(port, connect, uav)
        peers.append(peer)
        return peer

    try:
        yield spawn
    finally:
        for peer in peers:
            peer.kill()
            for stream in (peer.proc.stdin, peer.proc.stdout):
                if stream is not None:
                    stream.close()


def _wait_for(pred: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.005)
    return pred()


def test_messages_flow_both_ways_and_garbage_is_dropped(free_port, spawn_peer) -> None:
    p_me, p_peer, uav = free_port(), free_port(), 1
    with Bus(loopback_config(p_me)) as bus:
        states = bus.subscribe(keys.all_states(SWARM), DroneState)
        pub = bus.publisher(keys.cmd(SWARM, uav))
        peer = spawn_peer(p_peer, p_me, uav)
        assert peer.readline(30.0) == "READY"
        assert pub.wait_matching(20.0)

        seq = Sequencer("test")
        sent: list[int] = []
        got: dict[int, DroneState] = {}
        deadline = time.monotonic() + 30.0
        k = 0
        while len(got) < 20 and time.monotonic() < deadline:
            if k % 4 == 0:
                bus.put_raw(keys.cmd(SWARM, uav), b"\x92garbage")
            pub.put(
                Command(
                    header=seq.next(time.monotonic()),
                    uav=uav,
                    k=k,
                    t=0.02 * k,
                    force=(0.0, 0.0, float(k)),
                    status="ok",
                    solve_ms=0.1,
                )
            )
            sent.append(k)
            k += 1
            time.sleep(0.01)
            for key, msg, t_recv in states.drain():
                assert keys.parse_uav(key) == uav and t_recv > 0
                got[msg.k] = msg

        assert len(got) >= 20, f"only {len(got)} echoes for {len(sent)} commands"
        assert set(got) <= set(sent)
        assert all(m.pos == (0.0, 0.0, float(m.k)) and m.header.src == f"uav{uav}" for m in got.values())
        assert states.decode_errors >= len(got) - 1  # one garbage payload precedes every echo
        assert states.last_error is not None and states.last_error.reason == "malformed"

        report = peer.quit()
        assert report["decode_errors"] >= 1 and report["last_error"] == "malformed"
        assert report["received"] == len(report["echoed"]) + report["decode_errors"]
        assert set(got) <= set(report["echoed"])


def test_liveliness_reports_killed_peer(free_port, spawn_peer) -> None:
    p_me, p_peer, uav = free_port(), free_port(), 2
    token_key = keys.alive(SWARM, "agent", uav)
    with Bus(loopback_config(p_me, lease_ms=1000)) as bus:
        states = bus.subscribe(keys.state(SWARM, uav), DroneState)  # lets the peer's publisher match
        alive = bus.liveliness(keys.all_alive(SWARM, "agent"))
        my_token = bus.declare_token(keys.alive(SWARM, "supervisor", "gs"))
        peer = spawn_peer(p_peer, p_me, uav)
        assert peer.readline(30.0) == "READY"
        assert _wait_for(lambda: token_key in alive.alive(), 20.0)
        assert token_key in alive.resync(timeout=5.0)
        assert keys.alive(SWARM, "supervisor", "gs") not in alive.alive()  # pattern is agents only

        peer.proc.kill()
        peer.proc.wait(10)
        assert _wait_for(lambda: token_key not in alive.alive(), 20.0)
        assert states.decode_errors == 0
        my_token.undeclare()


def test_config_file_is_the_base_and_explicit_fields_override(tmp_path, free_port) -> None:
    p_file, p_other = free_port(), free_port()
    conf = tmp_path / "peer.json5"
    conf.write_text(
        '{ mode: "peer", // deployment-style file\n'
        f'  listen: {{ endpoints: ["tcp/127.0.0.1:{p_file}"] }},\n'
        "  scouting: { multicast: { enabled: false } } }\n"
    )
    base = BusConfig(config_file=str(conf))
    assert json.loads(base.to_zenoh().get_json("listen/endpoints")) == [f"tcp/127.0.0.1:{p_file}"]
    over = BusConfig(config_file=str(conf), connect=[f"tcp/127.0.0.1:{p_other}"], lease_ms=1500)
    zc = over.to_zenoh()
    assert json.loads(zc.get_json("connect/endpoints")) == [f"tcp/127.0.0.1:{p_other}"]
    assert json.loads(zc.get_json("transport/link/tx/lease")) == 1500
    assert json.loads(zc.get_json("listen/endpoints")) == [f"tcp/127.0.0.1:{p_file}"]
    with pytest.raises(FileNotFoundError, match="config_file"):
        BusConfig(config_file=str(tmp_path / "missing.json5")).to_zenoh()

    with Bus(base) as a, Bus(loopback_config(p_other, [p_file])) as b:
        sub = a.subscribe(keys.clock(SWARM), SimClock)
        pub = b.publisher(keys.clock(SWARM), wait_matching=10.0)
        assert sub.recv(timeout=0.01) is None  # nothing published yet: times out, no exception
        seq, got = Sequencer("sim"), []
        for k in range(500):  # the first puts right after matching can still be lost: repeat
            pub.put(SimClock(header=seq.next(0.02 * k), k=k, t=0.02 * k))
            time.sleep(0.01)
            got += [m for _, m, _ in sub.drain()]
            if got:
                break
        assert got and all(isinstance(m, SimClock) for m in got)
