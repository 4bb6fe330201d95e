"""``swarmrt replay RUN_DIR``: play a run's recording (``run.mcap``, then ``run.1.mcap``, ... of a resumed
supervisor; a killed run's file up to its last chunk) back, paced by its log time (sim time) / ``speed``.

* Into the live view (default, or ``--live PORT``): every channel of the recording, with its schema and its
  recorded log time, on a :class:`swarmrt.run.live.LiveView` (Foxglove WebSocket protocol, 127.0.0.1).
  Every channel is advertised first and the replay waits up to ``--wait-client`` s for a client's first
  subscription, so that Foxglove sees the run from its start.
* Onto the bus (``--bus``): the raw wire messages (the msgpack channels, the sender's bytes) published on
  their zenoh keys, so a supervisor or any subscriber sees the run again. The session is a peer with
  explicit endpoints (``--listen``, ``--connect``) and scouting off, or ``--zenoh-config``; the replay waits
  up to ``--wait-client`` s for a subscriber on any key before it starts. Publishers block rather than drop.

Pacing: message m goes out at ``wall0 + (log_m - log_0) / speed`` (log times taken as non-decreasing: a
message older than the newest one goes out at once). The recording is read twice (channels, then messages)
and never held in memory.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from swarmrt.run.mcaplog import SCHEMAS, mcap_files, read_records

log = logging.getLogger(__name__)
SETTLE_S = 0.3
"""After the first subscription (or match), time for the client's other subscriptions before playing [s]."""


@dataclass
class ReplayResult:
    """What one replay sent: per topic the messages to the live view and to the bus, the span of log time
    played [s] and the wall time it took [s]."""

    live: dict[str, int] = field(default_factory=dict)
    bus: dict[str, int] = field(default_factory=dict)
    log_span_s: float = 0.0
    wall_s: float = 0.0


def scan(paths: list[Path]) -> tuple[dict[str, str | None], float]:
    """``{topic: schema name or None (raw msgpack)}`` of the recordings ``paths`` (first-seen order) and the
    span of their log times [s]."""
    out: dict[str, str | None] = {}
    lo, hi = math.inf, -math.inf
    for p in paths:
        for topic, schema, log_ns, *_ in read_records(p):
            out.setdefault(topic, schema)
            lo, hi = min(lo, log_ns), max(hi, log_ns)
    return out, max(0.0, (hi - lo) / 1e9) if out else 0.0


def replay(paths: list[Path], speed: float = 1.0, live=None, bus=None, wait_s: float = 10.0,
           progress: bool | None = None) -> ReplayResult:  # fmt: skip
    """Play ``paths`` at ``speed`` x the log time into ``live`` (a :class:`~swarmrt.run.live.LiveView`) and/or
    onto ``bus`` (an open :class:`swarmrt.bus.Bus`); ``progress``: a tqdm bar on stderr (None: on a TTY)."""
    from tqdm import tqdm

    if not speed > 0 or not math.isfinite(speed):
        raise ValueError(f"speed must be a positive number, got {speed}")
    chans, span = scan(paths)
    unknown = sorted(t for t, s in chans.items() if s is not None and s not in SCHEMAS)
    if unknown:
        log.warning("channels with a schema this version does not know, not replayed: %s", unknown)
    pubs = {}
    if live is not None:
        for t, s in chans.items():
            if t not in unknown:
                live.declare(t, s)
    if bus is not None:
        pubs = {t: bus.publisher(t, block=True) for t, s in chans.items() if s is None}
    _wait_for_client(live, pubs, wait_s)
    res = ReplayResult()
    first = newest = None
    wall0 = time.monotonic()
    with tqdm(total=round(span, 1), unit="s", desc="replay (log time)", disable=_off(progress),
              file=sys.stderr, bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s [{elapsed}<{remaining}]") as bar:  # fmt: skip
        for p in paths:
            for topic, schema, log_ns, _, data in read_records(p):
                if topic in unknown:
                    continue
                first = log_ns if first is None else first
                newest = log_ns if newest is None else max(newest, log_ns)
                due = wall0 + (newest - first) / 1e9 / speed
                if (ahead := due - time.monotonic()) > 0:
                    time.sleep(ahead)
                    bar.n = round((newest - first) / 1e9, 1)
                    bar.refresh()
                if live is not None:
                    live.put(topic, schema, data, log_ns)
                    res.live[topic] = res.live.get(topic, 0) + 1
                if schema is None and topic in pubs:
                    pubs[topic].put_bytes(data)
                    res.bus[topic] = res.bus.get(topic, 0) + 1
    res.wall_s = time.monotonic() - wall0
    res.log_span_s = 0.0 if first is None else (newest - first) / 1e9
    return res


def _off(progress: bool | None) -> bool | None:
    return None if progress is None else not progress  # tqdm: disable=None is off when not a TTY


def _wait_for_client(live, pubs: dict, wait_s: float) -> None:
    """Wait up to ``wait_s`` for a live client's subscription and for a bus subscriber on any key."""
    end = time.monotonic() + wait_s
    if live is not None and not live.wait_subscribed(wait_s):
        log.warning("no live client subscribed within %.0f s: replaying anyway", wait_s)
    while pubs and not any(p.matching for p in pubs.values()):
        if time.monotonic() >= end:
            log.warning("no subscriber on the bus within %.0f s: replaying anyway", wait_s)
            break
        time.sleep(0.02)
    if wait_s > 0:
        time.sleep(SETTLE_S)


def add_replay_parser(sub) -> None:
    p = sub.add_parser(
        "replay",
        help="play a run's run.mcap back into the live view (Foxglove) or, with --bus, onto the bus",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("run_dir", type=Path, help="run folder (with run.mcap), or one .mcap file")
    p.add_argument(
        "--speed", type=float, default=1.0, help="x the recorded sim time (default 1; 10: 10x faster)"
    )
    p.add_argument("--live", nargs="?", type=int, const=8765, default=None, metavar="PORT",
                   help="serve the replay over the Foxglove WebSocket protocol on 127.0.0.1:PORT "
                   "(default 8765; the default without --bus)")  # fmt: skip
    p.add_argument("--bus", action="store_true", help="publish the wire messages on their zenoh keys")
    p.add_argument("--listen", action="append", default=[], help="zenoh endpoint to listen on (repeatable)")
    p.add_argument("--connect", action="append", default=[], help="zenoh endpoint to connect to (repeatable)")
    p.add_argument("--zenoh-config", default=None, help="zenoh JSON5 file instead of --listen/--connect")
    p.add_argument("--wait-client", type=float, default=30.0, metavar="S",
                   help="wait up to S s for a live client / bus subscriber before playing (default 30)")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_replay)


def _cmd_replay(args: argparse.Namespace) -> int:
    paths = [args.run_dir] if args.run_dir.suffix == ".mcap" else mcap_files(args.run_dir)
    if not paths or not all(p.is_file() for p in paths):
        print(f"swarmrt replay: no run.mcap in {args.run_dir}", file=sys.stderr)
        return 2
    if args.bus and not (args.listen or args.connect or args.zenoh_config):
        print("swarmrt replay: --bus needs --connect, --listen or --zenoh-config", file=sys.stderr)
        return 2
    port = args.live if args.live is not None else (None if args.bus else 8765)
    live = bus = None
    try:
        if port is not None:
            from swarmrt.run.live import LiveView

            live = LiveView(port=port)
            print(f"swarmrt replay: live view on ws://127.0.0.1:{live.port}", flush=True)
        if args.bus:
            from swarmrt.bus import Bus, BusConfig

            cfg = (BusConfig(config_file=args.zenoh_config) if args.zenoh_config else
                   BusConfig(mode="peer", listen=args.listen, connect=args.connect, multicast_scouting=False))  # fmt: skip
            bus = Bus(cfg).open()
        r = replay(paths, args.speed, live, bus, args.wait_client, progress=False if args.quiet else None)
    except ValueError as exc:
        print(f"swarmrt replay: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    finally:
        if bus is not None:
            bus.close()
        if live is not None:
            live.close()
    n_live, n_bus = sum(r.live.values()), sum(r.bus.values())
    print(f"swarmrt replay: {r.log_span_s:.1f} s of log time in {r.wall_s:.1f} s: {n_live} messages to the "
          f"live view, {n_bus} onto the bus ({len(r.bus)} keys)")  # fmt: skip
    return 0
