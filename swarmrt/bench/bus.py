"""``swarmrt bench bus``: one-way latency and throughput between two processes on loopback.

Transports, each measured against its own freshly spawned echo process (``python -m swarmrt.bench.bus
--echo NAME``, started with subprocess, never forked without exec):

- ``swarmrt``: our :class:`swarmrt.bus.Bus` (typed publisher + ring-channel Subscription, DroneState
  messages, pack/unpack and validation included, link emulation off), two peers over ``tcp/127.0.0.1``;
- ``swarmrt-tls``: the same over ``tls/127.0.0.1`` with mutual authentication (a throw-away PKI from
  :mod:`swarmrt.security.pki`, removed afterwards): the cost of TLS alone, no router and no ACL (the secure
  run's router hop is a topology cost, not TLS's); ``ratio_tls_vs_tcp_50hz`` is its median over ``swarmrt``'s;
- ``zenoh``: raw zenoh on the same session setup and QoS (express), bytes of the same size;
- ``udp``: a plain UDP socket with a blocking receive, the floor.

One-way latency = echo side's receive stamp (taken after decoding) - sender's stamp just before ``put``, both
``time.monotonic()``, i.e. CLOCK_MONOTONIC, shared by all processes of one Linux host. ``oneway_incl_build_ms``
starts before the message is built instead (for swarmrt: the validated DroneState + header, an application
cost that the message's own ``header.stamp`` age includes).
``rtt_half_ms`` (round trip / 2, measured by the sender) is reported as a cross-check. Phases per transport:
ping-pong at ``--rate`` Hz (default 50), back-to-back ping-pong ("max"), then a flood of ``--flood`` messages
for throughput (messages delivered per second at the receiver). Ring channels hold 1024 samples here.

TLS against TCP: the paced phase of ``swarmrt`` and ``swarmrt-tls`` runs with both pairs open, in
``--rounds`` alternating rounds (TCP, TLS, TLS, TCP, ...), so a change in the shared machine's load hits both
alike; each row's paced samples are its rounds pooled, ``ratio_tls_vs_tcp_50hz`` is the pooled medians' ratio
and ``tls_vs_tcp_rounds.ratios`` each round's (their spread is the measurement's noise). Measured before the
rounds, with the two transports ten seconds apart: the ratio moved between 1.00 and 1.31 from run to run.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import select
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from bus_schemas import DroneState, Header, Sequencer, keys, pack
from swarmrt.bus import Bus, BusConfig, Publisher, ZError, loopback_config
from swarmrt.ports import free_ports
from swarmrt.security import pki
from swarmrt.security.tls import peer_config, write_config

PING, PONG, FLOOD, FIN, REPORT, STOP = range(6)
TRANSPORTS = ("swarmrt", "swarmrt-tls", "zenoh", "udp")
_FMT = struct.Struct("<Bqdd")  # kind, seq, a (send stamp), b (receive stamp / second value)
_CAP = 1024
_SPIN_S = 0.002  # the sender waits for echoes busy-polling for 2 ms (echo processes block in recv)
_SWARM = "bench"
Got = tuple[int, int, float, float, float]  # kind, seq, a, b, local receive time


def _state(kind: int, seq: int, a: float, b: float, hdr: Header | None = None) -> DroneState:
    return DroneState(
        header=hdr or Header(src="bench", seq=seq, stamp=b),
        uav=kind,
        k=seq,
        t=a,
        pos=(12.345678, -3.21, 1.5),
        vel=(8.0, 0.01, -0.02),
        acc=(0.1, 0.2, -0.3),
    )


def _payload_bytes() -> int:
    return len(pack(_state(PING, 10**6, 1234.5678, 1234.5678)))


def _poll(try_recv: Any, timeout: float) -> Any:
    """``try_recv`` until a sample or ``timeout`` s: spin ``_SPIN_S``, then 0.2 ms sleeps (the raw baselines;
    swarmrt's ``Subscription.recv`` blocks on its arrival event instead)."""
    start = time.monotonic()
    while (sample := try_recv()) is None:
        waited = time.monotonic() - start
        if waited >= timeout:
            return None
        if waited >= _SPIN_S:
            time.sleep(0.0002)
    return sample


class _Udp:
    def __init__(self, port: int, peer: int, size: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", port))
        self.peer, self.pad = ("127.0.0.1", peer), b"\0" * max(0, size - _FMT.size)

    def send(self, kind: int, seq: int, a: float, b: float) -> float:
        t = time.monotonic()
        self.sock.sendto(_FMT.pack(kind, seq, a, b) + self.pad, self.peer)
        return t

    def recv(self, timeout: float | None) -> Got | None:
        self.sock.settimeout(timeout)
        try:
            data = self.sock.recv(65536)
        except TimeoutError:
            return None
        return (*_FMT.unpack_from(data), time.monotonic())


class _Zenoh:
    def __init__(self, bus: Bus, tx: str, rx: str, size: int) -> None:
        self.pub, self.sub = bus.raw_publisher(tx), bus.raw_subscriber(rx, capacity=_CAP)
        self.matcher, self.pad = Publisher(self.pub, tx), b"\0" * max(0, size - _FMT.size)

    def send(self, kind: int, seq: int, a: float, b: float) -> float:
        t = time.monotonic()
        self.pub.put(_FMT.pack(kind, seq, a, b) + self.pad)
        return t

    def recv(self, timeout: float | None) -> Got | None:
        if timeout is None:
            try:
                sample = self.sub.recv()
            except ZError:  # the session closed
                return None
        else:
            sample = _poll(self.sub.try_recv, timeout)
        if sample is None:
            return None
        return (*_FMT.unpack_from(sample.payload.to_bytes()), time.monotonic())


class _Swarmrt:
    def __init__(self, bus: Bus, tx: str, rx: str) -> None:
        self.pub, self.sub = bus.publisher(tx), bus.subscribe(rx, DroneState, capacity=_CAP)
        self.matcher, self.seq = self.pub, Sequencer("bench")

    def send(self, kind: int, seq: int, a: float, b: float) -> float:
        msg = _state(kind, seq, a, b, self.seq.next(b))  # application-side: build the validated message
        t = time.monotonic()
        self.pub.put(msg)
        return t

    def recv(self, timeout: float | None) -> Got | None:
        got = self.sub.recv(timeout)  # blocks on the arrival event (no polling)
        if got is None:
            return None
        msg = got[1]
        return msg.uav, msg.k, msg.t, msg.header.stamp, got[2]


def _endpoint(name: str, bus: Bus | None, port: int, peer: int, parent: bool) -> Any:
    size = _payload_bytes()
    if name == "udp":
        return _Udp(port, peer, size)
    assert bus is not None
    ping, pong = keys.bench(_SWARM, f"{name}-ping"), keys.bench(_SWARM, f"{name}-pong")
    tx, rx = (ping, pong) if parent else (pong, ping)
    return _Swarmrt(bus, tx, rx) if name.startswith("swarmrt") else _Zenoh(bus, tx, rx, size)


def make_bench_pki(directory: Path) -> None:
    """CA and the two bench identities (``bench-a`` listens on 127.0.0.1, ``bench-b`` connects)."""
    pki.init_ca(directory)
    for name in ("bench-a", "bench-b"):
        pki.issue(directory, name, "sim", sans=("127.0.0.1",))


def _bus_config(name: str, port: int, connect: list[int], pki_dir: str | None) -> BusConfig:
    """Peer on loopback: tcp for ``swarmrt``/``zenoh``, mTLS with ``pki_dir``'s certificates for ``swarmrt-tls``."""
    if name != "swarmrt-tls":
        return loopback_config(port, connect)
    assert pki_dir is not None
    me = "bench-b" if connect else "bench-a"
    tree = peer_config(Path(pki_dir), me, [f"tls/127.0.0.1:{port}"], [f"tls/127.0.0.1:{p}" for p in connect])
    return BusConfig(config_file=str(write_config(Path(pki_dir) / f"{me}-{port}.json5", tree)))


def _echo_main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m swarmrt.bench.bus")
    ap.add_argument("--echo", choices=TRANSPORTS, required=True)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--connect", type=int, required=True)
    ap.add_argument("--pki", default=None, help="swarmrt-tls: the bench PKI folder")
    a = ap.parse_args(argv)
    bus = None if a.echo == "udp" else Bus(_bus_config(a.echo, a.port, [a.connect], a.pki)).open()
    try:
        ep = _endpoint(a.echo, bus, a.port, a.connect, parent=False)
        if bus is not None and not ep.matcher.wait_matching(20.0):
            return 2
        print("READY", flush=True)
        n, t_first, t_last = 0, 0.0, 0.0
        while (got := ep.recv(None)) is not None:
            kind, seq, t_send, _, t = got
            if kind == PING:
                ep.send(PONG, seq, t_send, t)
            elif kind == FLOOD:
                n, t_first, t_last = n + 1, t_first or t, t
            elif kind == FIN:
                ep.send(REPORT, n, t_first, t_last)
                n, t_first = 0, 0.0
            elif kind == STOP:
                break
    finally:
        if bus is not None:
            bus.close()
    return 0


class _Pair:
    """Parent endpoint plus its echo child; always stops/kills the child and closes the session."""

    def __init__(self, name: str) -> None:
        # below the ephemeral range (swarmrt/ports.py): an outgoing connection cannot take them meanwhile
        self.name, (self.port, self.peer) = name, free_ports(2, udp=name == "udp")
        self.pki = tempfile.mkdtemp(prefix="swarmrt-bench-pki-") if name == "swarmrt-tls" else None
        if self.pki is not None:
            make_bench_pki(Path(self.pki))
        self.bus = None if name == "udp" else Bus(_bus_config(name, self.port, [], self.pki)).open()
        self.child: subprocess.Popen[bytes] | None = None

    def __enter__(self) -> Any:
        try:
            self.ep = _endpoint(self.name, self.bus, self.port, self.peer, parent=True)
            self.child = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "swarmrt.bench.bus",
                    "--echo",
                    self.name,
                    "--port",
                    str(self.peer),
                    "--connect",
                    str(self.port),
                    *(["--pki", self.pki] if self.pki else []),
                ],
                stdout=subprocess.PIPE,
            )
            assert self.child.stdout is not None
            ready, _, _ = select.select([self.child.stdout], [], [], 30.0)
            if not ready or self.child.stdout.readline().strip() != b"READY":
                raise RuntimeError(f"{self.name} echo process did not start")
            if self.bus is not None and not self.ep.matcher.wait_matching(20.0):
                raise RuntimeError(f"{self.name}: no matching subscriber")
            time.sleep(0.05)
            return self.ep
        except BaseException:
            self.__exit__()
            raise

    def __exit__(self, *exc: object) -> None:
        ep = getattr(self, "ep", None)
        if self.child is not None:
            for _ in range(3 if ep is not None else 0):  # STOP can be lost on UDP: retry, then kill
                ep.send(STOP, 0, 0.0, 0.0)
                with contextlib.suppress(subprocess.TimeoutExpired):
                    self.child.wait(1.0)
                    break
            if self.child.poll() is None:
                self.child.kill()
            self.child.wait()
            self.child.stdout.close()  # type: ignore[union-attr]
        if isinstance(ep, _Udp):
            ep.sock.close()
        if self.bus is not None:
            self.bus.close()
        if self.pki is not None:
            shutil.rmtree(self.pki, ignore_errors=True)


def _sleep_until(t: float) -> None:
    if (left := t - time.monotonic()) > 0.001:
        time.sleep(left - 0.0007)
    while time.monotonic() < t:
        pass


def _pingpong(ep: Any, n: int, period: float, warmup: int) -> dict[str, Any]:
    oneway, built, rtt, lost = [], [], [], 0
    t_next = time.monotonic()
    for i in range(warmup + n):
        if i == warmup:
            t_start = time.monotonic()
        if period:
            t_next += period
            _sleep_until(t_next)
        t0 = time.monotonic()
        t_put = ep.send(PING, i, t0, t0)
        while (got := ep.recv(1.0)) is not None and (got[0] != PONG or got[1] != i):
            pass
        if got is None:
            lost += 1
        elif i >= warmup:
            built.append(got[3] - got[2])
            oneway.append(got[3] - t_put)
            rtt.append(got[4] - t0)
    return {
        "oneway": oneway,
        "built": built,
        "rtt": rtt,
        "lost": lost,
        "rate": len(oneway) / (time.monotonic() - t_start),
    }


def _flood(ep: Any, n: int) -> dict[str, float]:
    t = time.monotonic()
    for i in range(n):
        ep.send(FLOOD, i, t, t)
    for _ in range(20):
        ep.send(FIN, n, 0.0, 0.0)
        while (got := ep.recv(0.5)) is not None and got[0] != REPORT:
            pass
        if got is not None:
            count, t_first, t_last = got[1], got[2], got[3]
            thr = (count - 1) / (t_last - t_first) if count > 1 and t_last > t_first else float("nan")
            return {"sent": n, "delivered": count, "throughput": thr}
    return {"sent": n, "delivered": 0, "throughput": float("nan")}


def _quantiles(x: list[float], scale: float = 1e3) -> dict[str, float]:
    q = np.quantile(np.asarray(x) * scale, [0.5, 0.9, 0.99, 1.0]) if x else [float("nan")] * 4
    return dict(zip(("median", "p90", "p99", "max"), map(float, q), strict=True))


def _merge(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """Ping-pong results of several rounds as one."""
    out: dict[str, Any] = {k: [x for p in parts for x in p[k]] for k in ("oneway", "built", "rtt")}
    out["lost"] = sum(p["lost"] for p in parts)
    out["rate"] = float(np.mean([p["rate"] for p in parts]))
    return out


def _paced_rounds(names: list[str], samples: int, rate: float, rounds: int) -> tuple[dict, dict]:
    """The paced phase of ``names`` (both pairs open) in ``rounds`` alternating rounds; returns the pooled
    results per name and ``{"rounds", "per_round", "ratios"}`` (each round's median ratio, names[1] / names[0])."""
    per = max(1, samples // rounds)
    parts: dict[str, list[dict[str, Any]]] = {n: [] for n in names}
    with contextlib.ExitStack() as stack:
        eps = {n: stack.enter_context(_Pair(n)) for n in names}
        for r in range(rounds):
            for n in names if r % 2 == 0 else names[::-1]:
                parts[n].append(_pingpong(eps[n], per, 1.0 / rate, warmup=20 if r < 2 else 5))
    ratios = [float(np.median(b["oneway"]) / np.median(a["oneway"]))
              for a, b in zip(parts[names[0]], parts[names[1]], strict=True) if a["oneway"] and b["oneway"]]  # fmt: skip
    return {n: _merge(p) for n, p in parts.items()}, {"rounds": rounds, "per_round": per, "ratios": ratios}


def measure(
    transports: list[str], samples: int, max_samples: int, flood: int, rate: float, rounds: int = 10
) -> dict[str, Any]:
    """Run every phase for each transport; returns the JSON-ready report."""
    from tqdm import tqdm

    paired = ["swarmrt", "swarmrt-tls"]
    paced, tls_rounds = {}, None
    if set(paired) <= set(transports) and rounds > 1:
        paced, tls_rounds = _paced_rounds(paired, samples, rate, rounds)
    rows: list[dict[str, Any]] = []
    for name in tqdm(transports, desc="bench bus", unit="transport", file=sys.stderr, disable=None):
        with _Pair(name) as ep:
            slow = paced.get(name) or _pingpong(ep, samples, 1.0 / rate, warmup=20)
            fast = _pingpong(ep, max_samples, 0.0, warmup=200)
            fl = _flood(ep, flood)
        for tag, res, thr in ((rate, slow, slow["rate"]), ("max", fast, fl["throughput"])):
            row = {
                "name": name,
                "rate_hz": int(tag) if tag != "max" else "max",
                "samples": len(res["oneway"]),
                "lost": res["lost"],
                "oneway_ms": _quantiles(res["oneway"]),
                "oneway_incl_build_ms": _quantiles(res["built"]),
                "rtt_half_ms": _quantiles(res["rtt"], 0.5e3),
                "throughput_msgs_s": thr,
            }
            if tag == "max":
                row["flood"] = {"sent": fl["sent"], "delivered": fl["delivered"]}
            rows.append(row)
    med = {
        (r["name"], r["rate_hz"], f): r[f]["median"]
        for r in rows
        for f in ("oneway_ms", "oneway_incl_build_ms")
    }
    ours, raw = med.get(("swarmrt", int(rate), "oneway_ms")), med.get(("zenoh", int(rate), "oneway_ms"))
    ours_b, raw_b = (med.get((n, int(rate), "oneway_incl_build_ms")) for n in ("swarmrt", "zenoh"))
    ratio = ours / raw if ours is not None and raw else None
    tls = med.get(("swarmrt-tls", int(rate), "oneway_ms"))
    ratio_tls = tls / ours if tls is not None and ours else None
    return {
        "transports": rows,
        "ratio_swarmrt_vs_zenoh_50hz": ratio,
        "ratio_tls_vs_tcp_50hz": ratio_tls,
        "tls_vs_tcp_rounds": tls_rounds,
        "payload_bytes": _payload_bytes(),
        "ratio_incl_build_50hz": ours_b / raw_b if ours_b is not None and raw_b else None,
        "method": "one-way = receiver CLOCK_MONOTONIC stamp after decode - sender stamp just before put() "
        "(oneway_incl_build_ms: - stamp before building the message)",
        "targets": {
            "swarmrt_50hz_median_ms": 0.5,
            "ratio_vs_zenoh": 1.5,
            "met": bool(ours is not None and ours <= 0.5 and ratio is not None and ratio <= 1.5),
            "ratio_tls_vs_tcp": 1.3,
            "tls_met": None if ratio_tls is None else bool(ratio_tls <= 1.3),
        },
    }


def _print_table(rep: dict[str, Any]) -> None:
    print(f"payload {rep['payload_bytes']} B; one-way latency [ms] (sender stamp -> receiver stamp)")
    print(
        f"{'transport':<9} {'rate':>5} {'n':>6} {'median':>8} {'p90':>8} {'p99':>8} {'max':>8} "
        f"{'+build':>8} {'rtt/2':>8} {'msgs/s':>9} {'lost':>5}"
    )
    for r in rep["transports"]:
        o = r["oneway_ms"]
        print(
            f"{r['name']:<9} {r['rate_hz']!s:>5} {r['samples']:>6} {o['median']:>8.3f} {o['p90']:>8.3f} "
            f"{o['p99']:>8.3f} {o['max']:>8.3f} {r['oneway_incl_build_ms']['median']:>8.3f} "
            f"{r['rtt_half_ms']['median']:>8.3f} {r['throughput_msgs_s']:>9.0f} {r['lost']:>5}"
        )
    ratio, ratio_b = rep["ratio_swarmrt_vs_zenoh_50hz"], rep["ratio_incl_build_50hz"]
    print(
        f"swarmrt/zenoh median ratio at 50 Hz: {ratio:.2f} (incl. message build: {ratio_b:.2f})"
        if ratio and ratio_b
        else "ratio: n/a"
    )
    print("targets (median <= 0.5 ms, ratio <= 1.5):", "met" if rep["targets"]["met"] else "MISSED")
    if rep["ratio_tls_vs_tcp_50hz"] is not None:
        print(f"swarmrt-tls/swarmrt median ratio at 50 Hz: {rep['ratio_tls_vs_tcp_50hz']:.2f} (target <= 1.3: "
              f"{'met' if rep['targets']['tls_met'] else 'MISSED'})")  # fmt: skip
    if rep.get("tls_vs_tcp_rounds"):
        r = rep["tls_vs_tcp_rounds"]["ratios"]
        print(f"  per round ({len(r)} rounds, alternating): median {np.median(r):.2f}, min {min(r):.2f}, "
              f"max {max(r):.2f}")  # fmt: skip


def _finite(obj: Any) -> Any:
    """Copy of a JSON-ready tree with NaN/inf floats replaced by None (strict JSON)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    return None if isinstance(obj, float) and not np.isfinite(obj) else obj


def write_json_atomic(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as JSON to ``path`` via a temporary file in the same directory and ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(_finite(obj), indent=2, allow_nan=False) + "\n")
    os.replace(tmp, path)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``swarmrt bench bus``."""
    parser.epilog = (
        "Duration: about 1 min on the 2-core machine with the defaults (4 transports x (500 ping-pongs at 50 "
        "Hz = 10 s, 5,000 back-to-back, a 20,000-message flood), from the rates in docs/bench/bus.json). "
        "Progress bar per transport on stderr when it is a terminal."
    )
    parser.add_argument("--json", metavar="FILE", help="write the report as JSON (atomically)")
    parser.add_argument("--samples", type=int, default=500, help="ping-pongs at --rate per transport")
    parser.add_argument("--max-samples", type=int, default=5000, help="back-to-back ping-pongs per transport")
    parser.add_argument("--flood", type=int, default=20000, help="messages in the throughput flood")
    parser.add_argument("--rate", type=float, default=50.0, help="paced rate [Hz]")
    parser.add_argument(
        "--transports", default=",".join(TRANSPORTS), help=f"comma list of {','.join(TRANSPORTS)}"
    )
    parser.add_argument("--rounds", type=int, default=10,
                        help="alternating rounds of the swarmrt / swarmrt-tls paced phase (1: one after the other)")  # fmt: skip
    parser.add_argument("--check", action="store_true", help="exit 1 if the latency targets are missed")


def run(args: argparse.Namespace) -> int:
    """Run the benchmark, print the table, optionally write JSON; returns the exit code."""
    names = [t for t in args.transports.split(",") if t]
    if set(names) - set(TRANSPORTS) or min(args.samples, args.max_samples, args.flood) < 1 or args.rate <= 0:
        print(f"bench bus: bad arguments (transports are {','.join(TRANSPORTS)})", file=sys.stderr)
        return 2
    if args.rounds < 1:
        print("bench bus: --rounds must be >= 1", file=sys.stderr)
        return 2
    rep = measure(names, args.samples, args.max_samples, args.flood, args.rate, args.rounds)
    _print_table(rep)
    if args.json:
        write_json_atomic(args.json, rep)
    return 1 if args.check and not rep["targets"]["met"] else 0


if __name__ == "__main__":
    sys.exit(_echo_main(sys.argv[1:]))
