"""``run.mcap``: the supervisor's MCAP recording of a run, written as the run goes (Foxglove and ``mcap`` open it).

Channels (JSON messages with the well-known Foxglove schemas, given as JSON Schema; frame ``world`` is ENU, m)::

    /uav{i}/pose      foxglove.PoseInFrame   every DroneState of UAV i (position; identity orientation)
    /uav{i}/plan      foxglove.SceneUpdate   its NMPC plan (blue) and the reference at the plan's times (grey),
                                             3-D line strips, at most every PLAN_EVERY_S of sim time
    /links            foxglove.SceneUpdate   the constrained pairs as lines coloured by |d - d_ref|
                                             (green 0 m .. red >= LINK_RED_M), at most every LINK_EVERY_S
    /formation        swarmrt.FormationMetrics  per recorded tick: errors now and running RMSEs [m]
    /log              foxglove.Log           mode changes, vehicle lost/back, liveliness (gone/back),
                                             run start/done, the sim's failsafe counts, mode requests, e-stops
    <zenoh key>       (no schema, ``msgpack``) the wire messages the supervisor received (states, plans,
                                             statuses, reports, run control, the sim's report, mode requests,
                                             e-stops; not the commands nor the clock), re-packed with
                                             ``bus_schemas.pack`` (``pack(unpack(b)) == b``: the sender's bytes)
                                             on their keys, so a recording replays into the bus as it is

A :class:`swarmrt.run.live.LiveView` given as ``live`` gets every message too (the live view); with
``path=None`` nothing is written to disk.

Times: ``log_time`` is sim time (the message's ``t``/``t0``; else the newest sim time seen) in ns;
``publish_time`` is the supervisor's wall clock (``time.time_ns()``, Unix epoch) when it was written.
The run config is the MCAP metadata record ``config`` (``yaml``, ``swarm``, ``n_uav``, ``dt_s``).

Crash safety: :meth:`McapLog.flush` (called with the ``ticks.csv`` flush, about once a second) closes the
chunk in progress and writes it out; a killed supervisor leaves a file without summary that
:func:`read_messages` (or ``mcap recover``) reads up to its last whole chunk. A restarted supervisor
never appends: it starts ``run.1.mcap``, ``run.2.mcap``, ...
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import struct
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from mcap.writer import CompressionType, Writer

from bus_schemas import pack
from swarmrt.config import RunConfig, dump_config
from swarmrt.metrics import constrained_pairs, d_ref_vector

log = logging.getLogger(__name__)
RUN_MCAP = "run.mcap"
PLAN_EVERY_S = 0.1
LINK_EVERY_S = 0.1
LINK_RED_M = 0.2
LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}  # foxglove.LogLevel

_N, _S, _I, _B = {"type": "number"}, {"type": "string"}, {"type": "integer"}, {"type": "boolean"}


def _o(title: str | None = None, **props) -> dict:
    d = {"type": "object", "properties": props}
    return {"title": title, **d} if title else d


def _a(item: dict) -> dict:
    return {"type": "array", "items": item}


_TIME = _o(sec=_I, nsec=_I)
_VEC = _o(x=_N, y=_N, z=_N)
_POSE = _o(position=_VEC, orientation=_o(x=_N, y=_N, z=_N, w=_N))
_COLOR = _o(r=_N, g=_N, b=_N, a=_N)
_LINE = _o(type=_I, pose=_POSE, thickness=_N, scale_invariant=_B, points=_a(_VEC), color=_COLOR,
           colors=_a(_COLOR), indices=_a(_I))  # fmt: skip
_PRIMS = ("arrows", "cubes", "spheres", "cylinders", "triangles", "texts", "models")
_ENTITY = _o(timestamp=_TIME, frame_id=_S, id=_S, lifetime=_TIME, frame_locked=_B,
             metadata=_a(_o(key=_S, value=_S)), lines=_a(_LINE), **{p: _a(_o()) for p in _PRIMS})  # fmt: skip
SCHEMAS = {
    "foxglove.PoseInFrame": _o("foxglove.PoseInFrame", timestamp=_TIME, frame_id=_S, pose=_POSE),
    "foxglove.SceneUpdate": _o(
        "foxglove.SceneUpdate", deletions=_a(_o(timestamp=_TIME, type=_I, id=_S)), entities=_a(_ENTITY)
    ),  # fmt: skip
    "foxglove.Log": _o("foxglove.Log", timestamp=_TIME, level=_I, message=_S, name=_S, file=_S, line=_I),
    "swarmrt.FormationMetrics": _o(
        "swarmrt.FormationMetrics",
        t=_N,
        formation_err_m=_N,
        tracking_err_m=_N,
        min_sep_m=_N,
        formation_rmse_m=_N,
        tracking_rmse_m=_N,
    ),  # fmt: skip
}
"""JSON Schemas of the channels, by schema name (the Foxglove ones with the fields this recorder fills)."""


def _stamp(t: float) -> dict:
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _vec(p) -> dict:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _line(points: np.ndarray, rgba, colors=None, width: float = 0.03) -> dict:
    """A line strip (``colors``: one per point) or, with ``colors``, a line list; ``points`` (N, 3) [m]."""
    rgb = dict(zip("rgba", map(float, rgba), strict=True))
    return {"type": 0 if colors is None else 2, "pose": {"position": _vec((0, 0, 0)),
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}, "thickness": width,
            "scale_invariant": False, "points": [_vec(p) for p in points], "color": rgb,
            "colors": colors or [], "indices": []}  # fmt: skip


def _entity(t: float, ident: str, lines: list[dict]) -> dict:
    return {"timestamp": _stamp(t), "frame_id": "world", "id": ident, "lifetime": _stamp(0.0),
            "frame_locked": False, "metadata": [], "lines": lines, **{p: [] for p in _PRIMS}}  # fmt: skip


def next_path(out: Path) -> Path:
    """``out/run.mcap``, or ``run.N.mcap`` with the first free N when it exists (a resumed folder)."""
    p, n = Path(out) / RUN_MCAP, 0
    while p.exists():
        n += 1
        p = Path(out) / f"run.{n}.mcap"
    return p


def mcap_files(out: Path) -> list[Path]:
    """The recordings of run folder ``out`` in the order they were made (``run.mcap``, ``run.1.mcap``, ...)."""
    found = [p for p in Path(out).glob("run*.mcap") if re.fullmatch(r"run(\.\d+)?\.mcap", p.name)]
    return sorted(found, key=lambda p: int(p.name.split(".")[1]) if p.name.count(".") == 2 else 0)


class McapLog:
    """The recording of one run into ``path`` (None: no file) and to ``live`` (a
    :class:`swarmrt.run.live.LiveView`, or None); ``scenario`` gives the reference and the formation's d_ref."""

    def __init__(
        self, path: Path | None, cfg: RunConfig, scenario, live=None, chunk_size: int = 1 << 20
    ) -> None:
        self.path, self.cfg, self.scenario, self.live = path and Path(path), cfg, scenario, live
        self._f = self.w = None
        if self.path is not None:
            self._f = open(self.path, "wb")  # noqa: SIM115 - an append-only stream, closed by close()
            self.w = Writer(self._f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
            self.w.start(profile="", library="swarmrt")
            self._schemas = {
                n: self.w.register_schema(n, "jsonschema", json.dumps(s).encode()) for n, s in SCHEMAS.items()
            }
        self._chans: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.t = 0.0  # newest sim time seen [s]
        self._next_plan: dict[int, float] = {}
        self._next_link = -math.inf
        self._modes: dict[int, str] = {}
        self._lost: dict[int, bool] = {}
        self._events = 0
        d_ref = scenario.reference.d_ref()
        self.pairs = constrained_pairs(d_ref)
        self._d = d_ref_vector(self.pairs, d_ref)
        if self.w is not None:
            self.w.add_metadata("config", {"yaml": dump_config(cfg), "swarm": cfg.swarm,
                                           "n_uav": str(scenario.n_uav), "dt_s": repr(cfg.nmpc.dt)})  # fmt: skip
            self.flush(sync=False)

    def _chan(self, topic: str, schema: str | None) -> int:
        cid = self._chans.get(topic)
        if cid is None:
            if schema is None:
                cid = self.w.register_channel(topic, "msgpack", 0, {"schema_version": "1"})
            else:
                cid = self.w.register_channel(topic, "json", self._schemas[schema])
            self._chans[topic] = cid
        return cid

    def _put(self, topic: str, schema: str | None, data: bytes, t: float) -> None:
        log_ns = max(0, int(round(t * 1e9)))
        if self.w is not None:
            self.w.add_message(
                self._chan(topic, schema), log_time=log_ns, data=data, publish_time=time.time_ns()
            )
        if self.live is not None:
            self.live.put(topic, schema, data, log_ns)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def _json(self, topic: str, schema: str, obj: dict, t: float) -> None:
        self._put(topic, schema, json.dumps(obj, separators=(",", ":")).encode(), t)

    def wire(self, key: str, msg, t: float | None = None) -> None:
        """A wire message received on ``key`` (at sim time ``t``; None: the newest seen) on its raw channel."""
        if t is not None and math.isfinite(t):
            self.t = max(self.t, float(t))
        self._put(key, None, pack(msg), self.t if t is None else float(t))

    def log(self, level: str, text: str, name: str = "supervisor", t: float | None = None) -> None:
        """A ``foxglove.Log`` line on ``/log`` at sim time ``t`` (None: the newest seen)."""
        t = self.t if t is None else float(t)
        self._json("/log", "foxglove.Log", {"timestamp": _stamp(t), "level": LEVELS[level], "message": text,
                                            "name": name, "file": "", "line": 0}, t)  # fmt: skip

    def state(self, key: str, s) -> None:
        """A DroneState: raw, and the UAV's pose (position ``s.pos`` [m], world ENU) at ``s.t``."""
        self.wire(key, s, s.t)
        pose = {"position": _vec(s.pos), "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
        self._json(f"/uav{s.uav}/pose", "foxglove.PoseInFrame",
                   {"timestamp": _stamp(s.t), "frame_id": "world", "pose": pose}, s.t)  # fmt: skip

    def plan(self, key: str, p) -> None:
        """A PlanBroadcast: raw, and (decimated) its positions and the reference at ``t0 + i*dt`` as lines."""
        self.wire(key, p, p.t0)
        if p.t0 < self._next_plan.get(p.uav, -math.inf) or p.uav >= self.scenario.n_uav:
            return
        self._next_plan[p.uav] = p.t0 + PLAN_EVERY_S
        t, pos, _ = p.to_arrays()
        ref = self.scenario.reference.ref_all(t)[0][:, p.uav]
        lines = [_line(pos, (0.2, 0.4, 1.0, 1.0)), _line(ref, (0.6, 0.6, 0.6, 0.8), width=0.02)]
        self._json(f"/uav{p.uav}/plan", "foxglove.SceneUpdate",
                   {"deletions": [], "entities": [_entity(p.t0, f"uav{p.uav}/plan", lines)]}, p.t0)  # fmt: skip

    def status(self, key: str, st) -> None:
        """An AgentStatus: raw, and a log line when its mode or its vehicle-lost flag changes."""
        self.wire(key, st, st.t)
        if self._modes.get(st.uav) != st.mode:
            was = self._modes.get(st.uav)
            lvl = "error" if st.mode == "estop" else "info"
            self.log(lvl, f"uav{st.uav} mode {was or '-'} -> {st.mode}", f"uav{st.uav}", st.t)
            self._modes[st.uav] = st.mode
        if self._lost.get(st.uav, False) != st.vehicle_lost:
            self.log("error" if st.vehicle_lost else "info",
                     f"uav{st.uav} vehicle {'lost' if st.vehicle_lost else 'back'}", f"uav{st.uav}", st.t)  # fmt: skip
            self._lost[st.uav] = st.vehicle_lost

    def control(self, key: str, c) -> None:
        """A RunControl (start / done): raw, and a log line."""
        self.wire(key, c, c.t)
        self.log("info", f"run {c.event} at tick {c.k} (sim pid {c.pid})", "sim", c.t)

    def request(self, key: str, r) -> None:
        """A ModeRequest or an EStop seen on the bus: raw, and a log line (an e-stop as an error)."""
        self.wire(key, r)
        if hasattr(r, "reason"):
            self.log("error", f"e-stop from {r.header.src}: {r.reason}", r.header.src)
        else:
            who = "every UAV" if r.target is None else f"uav{r.target}"
            self.log("info", f"mode request from {r.header.src}: {who} -> {r.mode}", r.header.src)

    def sim_report(self, key: str, sr) -> None:
        """A SimReport part: raw, and one warning per UAV that entered the position-hold failsafe."""
        self.wire(key, sr)
        for u in sr.uavs:
            if u.failsafe_entries:
                self.log("warning", f"uav{u.uav} failsafe: {u.failsafe_entries} entries, {u.failsafe_time_s:.2f} s "
                         f"in hold, worst drift {u.failsafe_worst_drift_m:.3f} m", "sim")  # fmt: skip

    def events(self, events: list[dict]) -> None:
        """The supervisor's liveliness events (``who``, ``event``, ``t_s``) not logged yet."""
        for e in events[self._events :]:
            lvl = "warning" if e["event"] in ("gone", "back", "vehicle_lost") else "info"
            self.log(lvl, f"{e['who']} {e['event']}", e["who"], e.get("t_s"))
        self._events = len(events)

    def tick(self, t: float, pos: np.ndarray, snap: dict) -> None:
        """A recorded tick at sim time ``t`` [s]: positions ``pos`` (M, 3) [m] and the live metrics ``snap``
        (:meth:`swarmrt.metrics.LiveMetrics.snapshot`) on ``/formation``; the links, decimated, on ``/links``."""
        m = {"t": t, "formation_err_m": snap["formation_err_now"], "tracking_err_m": snap["tracking_err_now"],
             "min_sep_m": snap["min_sep_now"], "formation_rmse_m": snap["formation_rmse"],
             "tracking_rmse_m": snap["tracking_rmse"]}  # fmt: skip
        self._json("/formation", "swarmrt.FormationMetrics", {k: _finite(v) for k, v in m.items()}, t)
        if t < self._next_link or not self.pairs or not np.isfinite(pos).all():
            return
        self._next_link = t + LINK_EVERY_S
        ends = np.array([[pos[i], pos[j]] for i, j in self.pairs]).reshape(-1, 3)
        err = np.abs(np.linalg.norm(ends[0::2] - ends[1::2], axis=1) - self._d)
        red = np.clip(err / LINK_RED_M, 0.0, 1.0)
        colors = [{"r": float(r), "g": float(1 - r), "b": 0.0, "a": 1.0} for r in np.repeat(red, 2)]
        line = _line(ends, (0, 1, 0, 1), colors=colors, width=0.02)
        self._json(
            "/links", "foxglove.SceneUpdate", {"deletions": [], "entities": [_entity(t, "links", [line])]}, t
        )

    def flush(self, sync: bool = True) -> None:
        """Close the chunk in progress and write it out (``sync``: fsync too)."""
        if self.w is None:
            return
        self.w.flush()
        if sync:
            os.fsync(self._f.fileno())

    def close(self, metrics: dict | None = None) -> None:
        """Write ``metrics`` (the verdict) as metadata ``result``, the summary and the footer, and stop the
        live view; idempotent."""
        if self.live is not None:
            self.live.close()
        if self._f is None or self._f.closed:
            return
        if metrics is not None:
            self.w.add_metadata("result", {k: json.dumps(metrics.get(k)) for k in ("status", "verdict",
                                           "verdict_reason", "formation_rmse_m", "min_separation_m")})  # fmt: skip
        self.w.finish()
        self._f.flush()
        os.fsync(self._f.fileno())
        self._f.close()


def _finite(v) -> float | None:
    return float(v) if isinstance(v, int | float) and math.isfinite(v) else None


def read_messages(path: Path) -> Iterator[tuple[str, int, int, bytes]]:
    """``(topic, log_time_ns, publish_time_ns, data)`` of every message of ``path`` in file order, also of a
    file whose writer was killed (read up to its last whole record; the rest is left out)."""
    for topic, _, log_ns, pub_ns, data in read_records(path):
        yield topic, log_ns, pub_ns, data


def read_records(path: Path) -> Iterator[tuple[str, str | None, int, int, bytes]]:
    """As :func:`read_messages`, with each message's schema name second (None: a raw msgpack channel)."""
    with open(path, "rb") as f:
        it = NonSeekingReader(f).iter_messages(log_time_order=False)
        while True:
            try:
                schema, ch, msg = next(it)
            except StopIteration:
                return
            except (McapError, EOFError, ValueError, struct.error) as exc:
                log.info("%s ends early (%s): read up to its last whole chunk", path, type(exc).__name__)
                return
            yield (
                ch.topic,
                (schema.name if schema is not None and ch.schema_id else None),
                msg.log_time,
                msg.publish_time,
                msg.data,
            )
