"""The one module that imports zenoh: session, typed publishers, ring-buffered subscriptions, liveliness.

Receiving never runs Python callbacks: every subscriber uses a zenoh ``RingChannel`` (the Rust side keeps the
newest ``capacity`` samples, dropping the oldest) and the tick loop drains it with ``try_recv()``.
Malformed payloads are counted and dropped, never raised.

Pitfalls this module exists to contain (see the brief): open sessions only after any fork (start processes
with spawn); always close sessions (``with Bus(cfg) as bus:``); the first puts after a subscriber appears
can be lost, so wait for matching (``Publisher.wait_matching``). Measured here: even after matching, a
put in the first ~1 ms of two freshly opened sessions is occasionally lost, so start-up protocols should
repeat until acknowledged (or use liveliness "ready" tokens) rather than rely on one put.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Generic, Literal, Self, TypeVar

import zenoh
from pydantic import BaseModel, ConfigDict, Field

from bus_schemas import DecodeError, Message, pack, unpack

M = TypeVar("M", bound=Message)
ZError = zenoh.ZError
"""Raised by zenoh calls, e.g. a blocking ``recv`` on a raw subscriber whose session closed."""
Clock = Callable[[], float]
_PRIORITY = {
    "real_time": zenoh.Priority.REAL_TIME,
    "interactive_high": zenoh.Priority.INTERACTIVE_HIGH,
    "data_high": zenoh.Priority.DATA_HIGH,
    "data": zenoh.Priority.DATA,
}


class BusConfig(BaseModel):
    """How to open a zenoh session.

    Endpoints are zenoh locators such as ``tcp/127.0.0.1:7447``; an empty ``listen`` means "do not listen".
    Without ``config_file`` every field is applied. With ``config_file`` (a zenoh JSON5 file, e.g.
    ``deploy/zenoh/drone.json5``) the file is the base and only the fields given explicitly override it.
    ``lease_ms`` is the transport lease: how long until a hung peer is declared gone (zenoh default 10 s).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    mode: Literal["peer", "client", "router"] = "peer"
    listen: list[str] = []
    connect: list[str] = []
    multicast_scouting: bool = False
    config_file: str | None = None
    lease_ms: int | None = Field(None, gt=0)

    def to_zenoh(self) -> zenoh.Config:
        """The ``zenoh.Config`` this describes."""
        if self.config_file is not None:
            path = Path(self.config_file)
            if not path.is_file():
                raise FileNotFoundError(f"BusConfig.config_file: no such file {path}")
            cfg = zenoh.Config.from_file(str(path))
            fields = self.model_fields_set - {"config_file"}
        else:
            cfg = zenoh.Config()
            fields = {"mode", "listen", "connect", "multicast_scouting", "lease_ms"}
        values = {
            "mode": ("mode", self.mode),
            "listen": ("listen/endpoints", self.listen),
            "connect": ("connect/endpoints", self.connect),
            "multicast_scouting": ("scouting/multicast/enabled", self.multicast_scouting),
            "lease_ms": ("transport/link/tx/lease", self.lease_ms),
        }
        for name in sorted(fields):
            key, value = values[name]
            if value is not None:
                cfg.insert_json5(key, json.dumps(value))
        return cfg


def loopback_config(
    port: int, connect_ports: list[int] | tuple[int, ...] = (), *, lease_ms: int | None = None
) -> BusConfig:
    """Peer on ``tcp/127.0.0.1:port``, connecting to ``connect_ports`` on loopback, scouting off (tests)."""
    return BusConfig(
        mode="peer",
        listen=[f"tcp/127.0.0.1:{port}"],
        connect=[f"tcp/127.0.0.1:{p}" for p in connect_ports],
        multicast_scouting=False,
        lease_ms=lease_ms,
    )


class Publisher:
    """Typed publisher on one key: ``put(msg)`` packs with :func:`bus_schemas.pack`."""

    def __init__(self, pub: zenoh.Publisher, key: str) -> None:
        self._pub, self.key, self.sent = pub, key, 0

    @property
    def matching(self) -> bool:
        """Whether a subscriber matching this key is known right now."""
        status = self._pub.matching_status  # a MatchingStatus object in 1.10 (the stub says bool)
        return bool(getattr(status, "matching", status))

    def wait_matching(self, timeout: float) -> bool:
        """Wait up to ``timeout`` seconds for a matching subscriber; returns whether one is there."""
        deadline = time.monotonic() + timeout
        while not self.matching:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.001)
        return True

    def put(self, msg: Message) -> None:
        """Pack and publish ``msg``."""
        self._pub.put(pack(msg))
        self.sent += 1

    def put_bytes(self, data: bytes) -> None:
        """Publish raw bytes (benchmarks, fault-injection tests)."""
        self._pub.put(data)
        self.sent += 1


class Subscription(Generic[M]):
    """Ring-buffered subscription decoding ``cls`` messages; drain it from the tick loop.

    Counters: ``received`` (samples taken off the ring), ``decode_errors`` (malformed, dropped; the last one
    in ``last_error``). Samples overwritten in a full ring are lost without a count.
    """

    def __init__(self, sub: zenoh.Subscriber[Any], cls: type[M], clock: Clock) -> None:
        self._sub, self.cls, self._clock = sub, cls, clock
        self.received = 0
        self.decode_errors = 0
        self.last_error: DecodeError | None = None

    def _decode(self, sample: zenoh.Sample) -> tuple[str, M] | None:
        self.received += 1
        try:
            return str(sample.key_expr), unpack(sample.payload.to_bytes(), self.cls)
        except DecodeError as e:
            self.decode_errors += 1
            self.last_error = e
            return None

    def drain(self, max_items: int | None = None) -> list[tuple[str, M, float]]:
        """Everything waiting, oldest first, as ``(key, message, t_recv)``; never blocks, never raises.

        ``t_recv`` is the bus clock (``time.monotonic`` unless the Bus got another) when drained.
        """
        out: list[tuple[str, M, float]] = []
        while max_items is None or len(out) < max_items:
            sample = self._sub.try_recv()
            if sample is None:
                break
            got = self._decode(sample)
            if got is not None:
                out.append((got[0], got[1], self._clock()))
        return out

    def recv(
        self, timeout: float | None = None, *, spin_s: float = 0.0, poll_s: float = 0.0002
    ) -> tuple[str, M, float] | None:
        """Next valid message, waiting up to ``timeout`` s (``None``: block; returns None if closed).

        With a timeout it polls ``try_recv``: busy for the first ``spin_s`` s (lowest latency, burns a
        core and holds the GIL), then every ``poll_s`` s. The tick loop should normally use :meth:`drain`.
        """
        start = time.monotonic()
        while True:
            if timeout is None:
                try:
                    sample = self._sub.recv()
                except zenoh.ZError:
                    return None
            else:
                sample = self._sub.try_recv()
                if sample is None:
                    waited = time.monotonic() - start
                    if waited >= timeout:
                        return None
                    if waited >= spin_s:
                        time.sleep(poll_s)
                    continue
            got = self._decode(sample)
            if got is not None:
                return got[0], got[1], self._clock()

    def close(self) -> None:
        """Undeclare the subscriber."""
        self._sub.undeclare()


class Liveliness:
    """Set of live liveliness tokens matching a pattern, kept by a ring-buffered liveliness subscriber.

    The subscriber is declared with ``history=True``, so tokens that already exist are reported first.
    ``alive()`` drains pending PUT (appeared) / DELETE (gone) events; if more than ``capacity`` events pile
    up between calls the oldest are lost, and ``resync()`` rebuilds the set from a liveliness query.
    A killed process's tokens vanish within milliseconds (its TCP link closes); a hung one's only when its
    lease expires (``BusConfig.lease_ms``).
    """

    def __init__(self, session: zenoh.Session, pattern: str, capacity: int) -> None:
        self._session, self.pattern = session, pattern
        self._sub = session.liveliness().declare_subscriber(
            pattern, zenoh.handlers.RingChannel(capacity), history=True
        )
        self._alive: set[str] = set()

    def alive(self) -> set[str]:
        """Keys of the live tokens (a copy)."""
        while (sample := self._sub.try_recv()) is not None:
            key = str(sample.key_expr)
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(key)
            else:
                self._alive.discard(key)
        return set(self._alive)

    def resync(self, timeout: float = 1.0) -> set[str]:
        """Replace the set with a liveliness query's answer (blocks up to ``timeout`` s)."""
        self.alive()
        found = set()
        for reply in self._session.liveliness().get(self.pattern, timeout=timeout):
            if reply.ok is not None:
                found.add(str(reply.ok.key_expr))
        self._alive = found
        return set(found)

    def close(self) -> None:
        """Undeclare the liveliness subscriber."""
        self._sub.undeclare()


class Bus:
    """A zenoh session for one process. Use as ``with Bus(cfg) as bus:``; it always closes its session.

    ``clock`` stamps received messages (``time.monotonic`` by default; pass a sim clock in lockstep).
    """

    def __init__(self, cfg: BusConfig, *, clock: Clock = time.monotonic) -> None:
        self.cfg, self.clock = cfg, clock
        self._session: zenoh.Session | None = None

    def open(self) -> Bus:
        """Open the session (idempotent)."""
        if self._session is None:
            self._session = zenoh.open(self.cfg.to_zenoh())
        return self

    def close(self) -> None:
        """Close the session, undeclaring everything it declared (idempotent)."""
        if self._session is not None:
            session, self._session = self._session, None
            session.close()

    def __enter__(self) -> Self:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def session(self) -> zenoh.Session:
        """The raw zenoh session (escape hatch for benchmarks; application code should not need it)."""
        if self._session is None:
            raise RuntimeError("Bus is not open: use 'with Bus(cfg) as bus:' or call open()")
        return self._session

    def publisher(
        self,
        key: str,
        *,
        wait_matching: float = 0.0,
        express: bool = True,
        block: bool = False,
        priority: str = "data",
    ) -> Publisher:
        """Publisher on ``key``; waits up to ``wait_matching`` s for a subscriber (check ``.matching``).

        ``express`` sends without batching (lowest latency); ``block`` uses blocking congestion control
        (for control messages such as EStop) instead of dropping; ``priority`` is one of
        ``real_time``, ``interactive_high``, ``data_high``, ``data``.
        """
        if priority not in _PRIORITY:
            raise ValueError(f"priority must be one of {sorted(_PRIORITY)}, got {priority!r}")
        cc = zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
        pub = Publisher(
            self.session.declare_publisher(
                key, express=express, congestion_control=cc, priority=_PRIORITY[priority]
            ),
            key,
        )
        if wait_matching > 0:
            pub.wait_matching(wait_matching)
        return pub

    def subscribe(self, key_expr: str, cls: type[M], *, capacity: int = 64) -> Subscription[M]:
        """Subscription on ``key_expr`` (may contain ``*``/``**``) decoding ``cls``; keeps ``capacity`` newest."""
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        sub = self.session.declare_subscriber(key_expr, zenoh.handlers.RingChannel(capacity))
        return Subscription(sub, cls, self.clock)

    def raw_publisher(self, key: str, *, express: bool = True) -> zenoh.Publisher:
        """Plain zenoh publisher taking bytes, same QoS as :meth:`publisher` (benchmarks only)."""
        return self.session.declare_publisher(key, express=express)

    def raw_subscriber(self, key_expr: str, *, capacity: int = 64) -> zenoh.Subscriber[Any]:
        """Plain zenoh subscriber on a RingChannel, undecoded (benchmarks only)."""
        return self.session.declare_subscriber(key_expr, zenoh.handlers.RingChannel(capacity))

    def put_raw(self, key: str, data: bytes) -> None:
        """Publish raw bytes once, bypassing the schema (fault injection in tests)."""
        self.session.put(key, data)

    def declare_token(self, key: str) -> zenoh.LivelinessToken:
        """Liveliness token on ``key`` (see ``bus_schemas.keys.alive``); lives until undeclared or closed."""
        return self.session.liveliness().declare_token(key)

    def liveliness(self, pattern: str, *, capacity: int = 256) -> Liveliness:
        """Live tokens matching ``pattern`` (e.g. ``keys.all_alive(swarm)``)."""
        return Liveliness(self.session, pattern, capacity)
