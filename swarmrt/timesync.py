"""Host clocks across the swarm: each process's wall-clock offset to the supervisor's, NTP-style over the bus.

Sim time and host clocks: control never reads a host clock: every ``DroneState`` carries the sim's tick time
and plans and commands are stamped with it, in lockstep and in realtime alike (in realtime the sim steps
ticks on *its* host's monotonic clock, ``swarmrt.clock.Rate``). Host wall clocks appear only in log lines and
in ``header.stamp`` of a few messages; they matter once states come from each drone's own autopilot
(MAVLink), and always for reading logs side by side. So they are measured here, not trusted.

The exchange (:class:`TimeProbe`, every :data:`PERIOD_S`): the asker puts a :class:`~bus_schemas.TimePing`
with ``t0`` (its wall clock at send) on ``time/ping/<name>``; the supervisor (:class:`TimeServer`, a thread
draining its ring channel) answers on ``time/pong/<name>`` with ``t1`` (drained) and ``t2`` (answered) on its
wall clock; at the answer's arrival ``t3``::

    offset = ((t1 - t0) + (t2 - t3)) / 2      the supervisor's clock minus ours [s]
    rtt    = (t3 - t0) - (t2 - t1)            the bus round trip, without the supervisor's own time [s]

The offset is exact when the two legs take equally long; its error is at most ``rtt / 2``. Of the last
:data:`KEEP` exchanges the one with the lowest rtt is reported (the least queued, as NTP's clock filter).
Above :data:`WARN_MS` of offset a warning is logged (by the agent for itself, and by the supervisor for every
agent from the ``AgentStatus`` heartbeats, which carry the offset): ``README``'s target is <= 1 ms, and
10 ms at 8 m/s is an 8 cm error in where a neighbour's plan is believed to be.
"""

from __future__ import annotations

import logging
import threading
import time

from bus_schemas import Header, TimePing, keys
from swarmrt.bus import Bus
from swarmrt.security.src import src_matches

log = logging.getLogger(__name__)
PERIOD_S = 1.0
KEEP = 8
WARN_MS = 5.0


def offset_rtt(t0: float, t1: float, t2: float, t3: float) -> tuple[float, float]:
    """``(offset, rtt)`` [s] of one exchange (module docstring): the server's clock minus ours, round trip."""
    return ((t1 - t0) + (t2 - t3)) / 2.0, (t3 - t0) - (t2 - t1)


def best(samples: list[tuple[float, float]]) -> tuple[float, float] | None:
    """The ``(offset, rtt)`` of lowest rtt among ``samples``, or None."""
    return min(samples, key=lambda s: s[1]) if samples else None


class TimeServer:
    """The supervisor's side: answers every ping at once from a daemon thread (``close`` stops it)."""

    def __init__(self, bus: Bus, swarm: str, src: str = "supervisor") -> None:
        self.bus, self.swarm, self.src = bus, swarm, src
        self._wake = threading.Event()
        self._pings = bus.subscribe(keys.all_time_pings(swarm), TimePing, capacity=256, wake=self._wake,
                                    check=src_matches)  # fmt: skip
        self._pubs: dict[str, object] = {}
        self._seq = 0
        self.answered = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(0.1)
            self._wake.clear()
            for key, p, _ in self._pings.drain():
                t1 = time.time()
                name = key.rsplit("/", 1)[-1]
                if p.to or p.header.src != name:
                    continue  # a pong on the wrong key, or someone asking for another
                pub = self._pubs.get(name)
                if pub is None:
                    pub = self._pubs[name] = self.bus.publisher(
                        keys.time_pong(self.swarm, name), priority="real_time"
                    )
                self._seq += 1
                h = Header(src=self.src, seq=self._seq, stamp=t1)
                pub.put(TimePing(header=h, to=name, t0=p.t0, t1=t1, t2=time.time()))
                self.answered += 1

    def close(self) -> None:
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=2.0)
        self._pings.close()


class TimeProbe:
    """A process's side: pings the supervisor every ``period_s`` from a daemon thread; :meth:`estimate`."""

    def __init__(
        self, bus: Bus, swarm: str, name: str, period_s: float = PERIOD_S, warn_ms: float = WARN_MS,
        clock=time.time,
    ) -> None:  # fmt: skip
        self.name, self.warn_ms, self.clock = name, warn_ms, clock  # clock: this host's wall clock [s]
        self._wake = threading.Event()
        self._pongs = bus.subscribe(keys.time_pong(swarm, name), TimePing, capacity=16, wake=self._wake,
                                    check=src_matches)  # fmt: skip
        self._pub = bus.publisher(keys.time_ping(swarm, name), priority="real_time")
        self.samples: list[tuple[float, float]] = []
        self.warned = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(period_s,), daemon=True)
        self._thread.start()

    def ping_once(self, timeout: float = 0.5) -> tuple[float, float] | None:
        """One exchange (also what the thread does): the sample, or None if no answer within ``timeout``."""
        self._pongs.drain()  # answers to earlier pings are late: not paired
        self._wake.clear()
        t0 = self.clock()
        self._pub.put(TimePing(header=Header(src=self.name, seq=len(self.samples), stamp=t0), t0=t0))
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            self._wake.wait(left)
            self._wake.clear()
            t3 = self.clock()
            for _, p, _ in self._pongs.drain():
                if p.to == self.name and p.t0 == t0 and p.header.src == "supervisor":
                    sample = offset_rtt(t0, p.t1, p.t2, t3)
                    with self._lock:
                        self.samples = [*self.samples[-(KEEP - 1) :], sample]
                    self._check()
                    return sample
        return None

    def _check(self) -> None:
        est = self.estimate()
        if est is None:
            return
        over = abs(est[0]) > self.warn_ms
        if over and not self.warned:
            log.warning("host clock %+.1f ms off the supervisor's (round trip %.1f ms), above %.0f ms: check "
                        "chrony (chronyc tracking)", est[0], est[1], self.warn_ms)  # fmt: skip
        elif not over and self.warned:
            log.info("host clock back within %.0f ms of the supervisor's (%+.1f ms)", self.warn_ms, est[0])
        self.warned = over

    def _run(self, period_s: float) -> None:
        while not self._stop.wait(period_s if self.samples else 0.2):
            self.ping_once()

    def estimate(self) -> tuple[float, float] | None:
        """``(offset_ms, rtt_ms)`` of the best recent exchange (module docstring), or None before one."""
        with self._lock:
            b = best(self.samples)
        return None if b is None else (b[0] * 1e3, b[1] * 1e3)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._pongs.close()


def clock_section(statuses: dict, warned: set[int], warn_ms: float = WARN_MS) -> dict:
    """``metrics.json``'s ``host_clocks``: each agent's newest ``clock_offset_ms`` / ``clock_rtt_ms`` (from its
    ``AgentStatus``), the worst absolute offset and the threshold; logs a warning for an agent that goes
    above it (``warned`` remembers which did)."""
    per = {}
    for uav, st in sorted(statuses.items()):
        off = getattr(st, "clock_offset_ms", None)
        if off is None:
            continue
        per[f"uav{uav}"] = {"offset_ms": off, "rtt_ms": st.clock_rtt_ms}
        if abs(off) > warn_ms and uav not in warned:
            warned.add(uav)
            log.warning(
                "uav%d's host clock is %+.1f ms off the supervisor's (above %.0f ms)", uav, off, warn_ms
            )
        elif abs(off) <= warn_ms:
            warned.discard(uav)
    worst = max((abs(v["offset_ms"]) for v in per.values()), default=None)
    return {"reference": "supervisor", "warn_ms": warn_ms, "worst_abs_offset_ms": worst, "per_uav": per}


def correct_link_latency(links: dict, statuses: dict) -> dict:
    """Put ``metrics.json``'s ``links[*].real_latency_ms`` (raw: the receiver's clock minus the sender's) on one
    clock: + offset(dst) - offset(src), each agent's newest ``clock_offset_ms`` (supervisor minus agent), kept
    beside the raw figures (``raw_median``, ``raw_p99``). The correction is an estimate: ``clock_error_ms``,
    half the two agents' ping round trips, bounds its error. On one host the raw figures are exact and the
    correction is that noise alone (measured on the loaded 2-core box: -1.0 ms, within a 1.2 ms bound, turned a
    0.65 ms raw median into -0.36 ms). A link whose two ends have not both measured an offset stays raw
    (``clock_corrected`` False). Returns ``links``, changed in place."""
    off = {u: getattr(st, "clock_offset_ms", None) for u, st in statuses.items()}
    rtt = {u: getattr(st, "clock_rtt_ms", None) for u, st in statuses.items()}
    for name, lk in links.items():
        real = lk.get("real_latency_ms")
        src, dst = (int(x) for x in name.split("->"))
        if not real or real["median"] is None or off.get(src) is None or off.get(dst) is None:
            continue
        corr = off[dst] - off[src]
        err = None if rtt.get(src) is None or rtt.get(dst) is None else 0.5 * (rtt[src] + rtt[dst])
        real.update(
            raw_median=real["median"],
            raw_p99=real["p99"],
            median=real["median"] + corr,
            p99=None if real["p99"] is None else real["p99"] + corr,
            clock_corrected=True,
            clock_correction_ms=corr,
            clock_error_ms=err,
        )
    return links
