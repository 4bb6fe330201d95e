"""The one module that imports zenoh: session, typed publishers, ring-buffered subscriptions, liveliness.

Receiving does no work in callbacks: a subscriber's callback only appends the raw sample to a ring (a
``deque`` keeping the newest ``capacity`` samples; overwritten ones are counted) and sets an event; the tick
loop drains and decodes. A waiting read blocks on that event instead of polling: with polling (a 0.5 ms
sleep between ``try_recv`` calls), each idle process cost ~4 % of a core in wake-ups alone, more than a whole
core for 30 agents waiting in lockstep. Several subscriptions can share one ``wake`` event, so a loop can
wait for "any of these". Malformed payloads are counted and dropped, never raised.

Pitfalls this module exists to contain (see the brief): open sessions only after any fork (start processes
with spawn); always close sessions (``with Bus(cfg) as bus:``); the first puts after a subscriber appears
can be lost, so wait for matching (``Publisher.wait_matching``). Measured here: even after matching, a
put in the first ~1 ms of two freshly opened sessions is occasionally lost, so start-up protocols should
repeat until acknowledged (or use liveliness "ready" tokens) rather than rely on one put.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any, Generic, Literal, Self, TypeVar

import zenoh
from pydantic import BaseModel, ConfigDict, Field

from bus_schemas import DecodeError, Message, pack, unpack

log = logging.getLogger(__name__)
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


_RT_QUEUES = ("real_time", "interactive_high", "data_high")
_NO_AUTOCONNECT = {"router": [], "peer": []}  # zenoh's scouting/gossip/autoconnect: to no one, in any mode


class BusConfig(BaseModel):
    """How to open a zenoh session.

    Endpoints are zenoh locators such as ``tcp/127.0.0.1:7447``; an empty ``listen`` means "do not listen".
    Without ``config_file`` every field is applied. With ``config_file`` (a zenoh JSON5 file, e.g.
    ``deploy/zenoh/drone.json5``) the file is the base and only the fields given explicitly override it.
    ``lease_ms`` is the transport lease: how long until a hung peer is declared gone (zenoh default 10 s).

    Real-time QoS, applied with or without a file: ``tx_batches`` transmit batches per queue for the
    priorities the control loop uses (``real_time``, ``interactive_high``, ``data_high``; zenoh's default is 2)
    and ``drop_wait_us``, the longest a ``DROP`` put waits for a free batch before dropping (zenoh's default
    1000 us). Measured on the 2-core box: with the defaults, express ``DROP`` states lost 9-17 of 80 ticks at
    the supervisor of a 3-UAV loopback run (a tick's burst of express messages outran 2 batches whenever the
    transmit thread was not scheduled within 1 ms); with 8 batches and 5 ms none were lost. A congested link
    still costs a put at most ``drop_wait_us``, never a stall.

    ``block_close_us``: the longest a ``BLOCK`` message (a declaration, a liveliness token, a final report,
    an EStop) waits for a free batch on one peer's link before zenoh closes that link (the peer reconnects);
    zenoh's default is 5 s. zenoh sends declarations to a new or returning peer under its routing lock
    (zenoh issue #2581), so while one waits on a congested link the whole session stops routing, healthy
    peers' samples included. Measured with one agent's zenoh packets at 40 % drop (``swarmrt eval faults
    --only mavlink-net``, 1 run in 4 with the default): a healthy agent received no swarm clock for 22 s while
    the lossy agent kept reconnecting. 1 s bounds each such stall to one the agents ride out (a stall hold,
    then a vehicle-lost hold, then commanding again); 200 ms, measured the same way, also closed a healthy
    loopback link (the sim's to the supervisor) while the 2-core box was busy, and the run lost its end.

    ``autoconnect``: whether the session connects to the peers it learns of by gossip (zenoh's default; a
    tap or a tool connected to one process of a run reaches the others so). False for the launcher's
    processes (``--no-autoconnect``), which it connects to every other explicitly: there autoconnect finds
    nothing new, and what it adds is connection attempts to a peer whose link zenoh has just closed, the
    peer churn under which zenoh 1.10's routing lock stalls (issue #2581; PR #2637 names gossip
    autoconnect). Measured (``swarmrt eval faults --only netdrop-40 --quick``): a healthy agent's session
    froze for 17 s or more in 3 of 4 runs one evening with autoconnect, in none of 28 since (docs/FAULTS.md).
    The deployment files (``deploy/zenoh``) turn gossip off altogether.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    mode: Literal["peer", "client", "router"] = "peer"
    listen: list[str] = []
    connect: list[str] = []
    multicast_scouting: bool = False
    autoconnect: bool = True
    config_file: str | None = None
    lease_ms: int | None = Field(None, gt=0)
    tx_batches: int = Field(8, ge=1, le=64)
    drop_wait_us: int = Field(5000, ge=0, le=1_000_000)
    block_close_us: int = Field(1_000_000, ge=1000, le=60_000_000)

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
            fields = {"mode", "listen", "connect", "multicast_scouting", "autoconnect", "lease_ms"}
        values = {
            "mode": ("mode", self.mode),
            "listen": ("listen/endpoints", self.listen),
            "connect": ("connect/endpoints", self.connect),
            "multicast_scouting": ("scouting/multicast/enabled", self.multicast_scouting),
            "autoconnect": ("scouting/gossip/autoconnect", None if self.autoconnect else _NO_AUTOCONNECT),
            "lease_ms": ("transport/link/tx/lease", self.lease_ms),
        }
        for name in sorted(fields):
            key, value = values[name]
            if value is not None:
                cfg.insert_json5(key, json.dumps(value))
        for prio in _RT_QUEUES:
            cfg.insert_json5(f"transport/link/tx/queue/size/{prio}", str(self.tx_batches))
        cfg.insert_json5(
            "transport/link/tx/queue/congestion_control/drop/wait_before_drop", str(self.drop_wait_us)
        )
        cfg.insert_json5(
            "transport/link/tx/queue/congestion_control/block/wait_before_close", str(self.block_close_us)
        )
        return cfg


def init_zenoh_log(default: str = "warn") -> None:
    """Send zenoh's own (Rust) log to stderr, filtered by ``$RUST_LOG`` or ``default`` (the secure router:
    its TLS refusals and ACL decisions exist only there, see :mod:`swarmrt.security.tls`)."""
    zenoh.init_log_from_env_or(default)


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
    in ``last_error``), ``overwritten`` (samples lost to a full ring before they were read), ``src_mismatch``
    (decoded, but ``check(key, msg)`` said the sender does not match the key: dropped, see
    :func:`swarmrt.security.src.src_matches`).
    """

    def __init__(
        self,
        cls: type[M],
        clock: Clock,
        capacity: int,
        wake: threading.Event | None = None,
        check: Callable[[str, Any], bool] | None = None,
    ) -> None:
        self.cls, self._clock, self._check = cls, clock, check
        self.src_mismatch = 0
        self._ring: deque[Any] = deque(maxlen=capacity)
        self._arrived = threading.Event()
        self._wakes = (self._arrived,) if wake is None else (self._arrived, wake)
        self._sub: Any = None
        self.received = 0
        self.decode_errors = 0
        self.overwritten = 0
        self.last_error: DecodeError | None = None

    def _on_sample(self, sample: zenoh.Sample) -> None:
        """zenoh's callback: store and signal, nothing else (runs on zenoh's callback thread)."""
        ring = self._ring
        if len(ring) == ring.maxlen:
            self.overwritten += 1
        ring.append((sample, time.time()))  # the host wall clock at arrival: real transport latency
        for ev in self._wakes:
            ev.set()

    def _pop(self) -> Any:
        try:
            return self._ring.popleft()
        except IndexError:
            return None

    def _decode(self, sample: zenoh.Sample) -> tuple[str, M] | None:
        self.received += 1
        key = str(sample.key_expr)
        try:
            msg = unpack(sample.payload.to_bytes(), self.cls)
        except DecodeError as e:
            self.decode_errors += 1
            self.last_error = e
            if self.decode_errors == 1:  # the first only; the count is in the metrics
                log.warning("dropping malformed %s on %s: %s", self.cls.__name__, sample.key_expr, e)
            return None
        if self._check is not None and not self._check(key, msg):
            self.src_mismatch += 1
            if self.src_mismatch == 1:  # the first only; the count is in the metrics
                log.warning("dropping %s on %s from src %r: the sender does not match the key",
                            self.cls.__name__, key, getattr(msg.header, "src", "?"))  # fmt: skip
            return None
        return key, msg

    def drain(self, max_items: int | None = None, *, wall: bool = False) -> list[tuple[str, M, float]]:
        """Everything waiting, oldest first, as ``(key, message, t_recv)``; never blocks, never raises.

        ``t_recv`` is the bus clock (``time.monotonic`` unless the Bus got another) when drained, or with
        ``wall=True`` the host's wall clock [Unix s] when zenoh handed the sample over (its callback): with the
        sender's ``header.wall``, the real one-way latency of the link (plus the two hosts' clock offset).
        """
        out: list[tuple[str, M, float]] = []
        while max_items is None or len(out) < max_items:
            item = self._pop()
            if item is None:
                break
            got = self._decode(item[0])
            if got is not None:
                out.append((got[0], got[1], item[1] if wall else self._clock()))
        return out

    def wait(self, timeout: float | None) -> bool:
        """Block until a sample is waiting (True) or ``timeout`` [s] passed (False); no polling."""
        if self._ring:
            return True
        self._arrived.clear()
        if self._ring:  # arrived between the check and the clear
            return True
        return self._arrived.wait(timeout)

    def recv(self, timeout: float | None = None) -> tuple[str, M, float] | None:
        """Next valid message, waiting up to ``timeout`` s (``None``: block); None if none came in time."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            item = self._pop()
            if item is not None:
                got = self._decode(item[0])
                if got is not None:
                    return got[0], got[1], self._clock()
                continue
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return None
            self.wait(left)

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
            where = self._describe()
            try:
                self._session = zenoh.open(self.cfg.to_zenoh())
            except (zenoh.ZError, FileNotFoundError) as exc:
                log.error("cannot open the zenoh session (%s): %s", where, exc)
                raise
            log.debug("zenoh session open (%s)", where)
        return self

    def _describe(self) -> str:
        c = self.cfg
        parts = [f"file={c.config_file}"] if c.config_file else []
        if c.config_file is None or "mode" in c.model_fields_set:
            parts.append(f"mode={c.mode}")
        parts += [f"listen={','.join(c.listen)}"] if c.listen else []
        parts += [f"connect={','.join(c.connect)}"] if c.connect else []
        return " ".join(parts)

    def close(self) -> None:
        """Close the session, undeclaring everything it declared (idempotent)."""
        if self._session is not None:
            session, self._session = self._session, None
            try:
                session.close()
            except zenoh.ZError as exc:  # a peer behind a lossy link may not answer the close in time
                log.warning("zenoh session close: %s (closing anyway)", exc)
                return
            log.debug("zenoh session closed")

    def __enter__(self) -> Self:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def tls_only(self) -> bool:
        """Whether this session talks only over ``tls/`` endpoints: it connects to some, all of them TLS, and
        listens on none but TLS (a client of a TLS router, or a TLS-only peer)."""
        cfg = self.cfg.to_zenoh()
        connect = json.loads(cfg.get_json("connect/endpoints") or "[]")
        mode = json.loads(cfg.get_json("mode") or '"peer"')
        listen = json.loads(cfg.get_json("listen/endpoints") or "[]")
        if isinstance(connect, dict):
            connect = connect.get(mode, [])
        if isinstance(listen, dict):
            listen = listen.get(mode, [])
        if mode == "client":
            listen = []  # a client never listens
        return bool(connect) and all(str(e).startswith("tls/") for e in [*connect, *listen])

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

    def subscribe(
        self,
        key_expr: str,
        cls: type[M],
        *,
        capacity: int = 64,
        wake: threading.Event | None = None,
        check: Callable[[str, Any], bool] | None = None,
    ) -> Subscription[M]:
        """Subscription on ``key_expr`` (may contain ``*``/``**``) decoding ``cls``; keeps ``capacity`` newest.
        ``wake`` (optional) is set whenever a sample arrives, also for other subscriptions sharing it.
        ``check(key, msg)`` (optional, e.g. :func:`swarmrt.security.src.src_matches`) drops and counts
        messages whose sender does not match their key (``Subscription.src_mismatch``)."""
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        s = Subscription(cls, self.clock, capacity, wake, check)
        s._sub = self.session.declare_subscriber(key_expr, s._on_sample)
        return s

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

    def token_switch(self, key: str) -> TokenSwitch:
        """A liveliness token on ``key`` switched on and off without blocking the caller (:class:`TokenSwitch`)."""
        return TokenSwitch(self, key)

    def liveliness(self, pattern: str, *, capacity: int = 256) -> Liveliness:
        """Live tokens matching ``pattern`` (e.g. ``keys.all_alive(swarm)``)."""
        return Liveliness(self.session, pattern, capacity)


class TokenSwitch:
    """A liveliness token on one key, declared while switched on, that a control loop switches without waiting.

    zenoh sends a token's declaration and undeclaration with blocking congestion control, to every peer in
    turn: one peer behind a congested link (a full transmit queue, its TCP in retransmission back-off) holds
    the call until that link drains. Measured in ``swarmrt eval faults --only mavlink-net`` (one agent's
    zenoh packets at 40 % drop): a healthy agent whose vehicle link hiccupped undeclared its ``commanding``
    token from its control loop, which then sat in that call for 22 s, until the lossy agent was stopped, its
    vehicle held by the stall guard the whole time. Here :meth:`set` only records the wanted state; a daemon
    thread declares or undeclares until it matches. :meth:`close` switches off and waits ``timeout_s`` at most.
    """

    def __init__(self, bus: Bus, key: str) -> None:
        self._bus, self.key = bus, key
        self._want, self._token = False, None
        self._cv = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=f"token:{key}", daemon=True)
        self._thread.start()

    @property
    def on(self) -> bool:
        """The state last asked for (the declaration itself may still be on its way)."""
        return self._want

    def set(self, on: bool) -> None:
        """Ask for the token declared (``on``) or undeclared; returns at once."""
        with self._cv:
            self._want = bool(on)
            self._cv.notify()

    def _run(self) -> None:
        while True:
            with self._cv:
                self._cv.wait_for(lambda: self._closed or self._want != (self._token is not None))
                want, closed = self._want and not self._closed, self._closed
            if want and self._token is None:
                self._token = self._bus.declare_token(self.key)
            elif not want and self._token is not None:
                self._token.undeclare()
                self._token = None
            if closed and self._token is None:
                return

    def close(self, timeout_s: float = 1.0) -> None:
        """Switch off for good; waits up to ``timeout_s`` for the undeclaration (the session's close ends it)."""
        with self._cv:
            self._closed = True
            self._cv.notify()
        self._thread.join(timeout_s)
