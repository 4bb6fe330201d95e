"""Payloads for the live fuzz (:mod:`swarmrt.evaluation.faults.fuzz`): the lanes (key, message type, readers),
the seeded generator (random bytes, wrong msgpack shapes, mutations of valid messages) and the local
classification of every payload with :func:`bus_schemas.unpack`, so each reader's expected count is known.
"""

from __future__ import annotations

import logging
import math
import sys
from dataclasses import dataclass
from typing import Any, get_args, get_origin

import msgpack
import numpy as np

from agents.drone import formation_neighbours
from bus_schemas import (
    ALL_MESSAGES,
    MAX_ARRAY_SAMPLES,
    AgentReport,
    AgentStatus,
    Command,
    DecodeError,
    DroneState,
    EStop,
    Header,
    LinkReport,
    Message,
    ModeRequest,
    PlanBroadcast,
    RunControl,
    SimReport,
    SimUavReport,
    keys,
    pack,
    unpack,
)
from swarmrt.config import RunConfig

log = logging.getLogger(__name__)

BIG = sys.float_info.max
SRCS = ("sim", "uav0", "uav1", "uav2", "supervisor", "x" * 64)
HUGE = (1e308, -1e308, BIG, -BIG, 2**63, 2**64 - 1, -(2**63), 5e-324)
NONFINITE = (math.nan, math.inf, -math.inf)


@dataclass(frozen=True)
class Lane:
    """A key the fuzz writes, the class its readers decode there, who reads it, its share of payloads."""

    key: str
    cls: type[Message]
    readers: tuple[str, ...]  # "sim", "agent<i>", "supervisor"
    weight: float


def readers(n_uav: int) -> list[str]:
    return ["sim", *(f"agent{i}" for i in range(n_uav)), "supervisor"]


def lanes(cfg: RunConfig) -> list[Lane]:
    """The fuzz lanes of ``cfg``'s swarm (module docstring); plan readers from the formation's neighbours.
    Over MAVLink (``vehicle.backend: mavlink``) the sim reads no command and an agent no state on the bus: the
    command lanes have no reader and go, the state lanes keep the supervisor only."""
    sw, M = cfg.swarm, cfg.n_uav
    offs = cfg.build_scenario().reference.offsets
    nb = {i: formation_neighbours(offs, i, cfg.agent.max_neighbours) for i in range(M)}
    agents = tuple(f"agent{i}" for i in range(M))
    mav = cfg.vehicle.backend == "mavlink"  # the sim takes no command, an agent no state over the bus
    out = [Lane(keys.cmd(sw, i), Command, () if mav else ("sim",), 0.36 / (M + 1)) for i in range(M + 1)]
    out += [
        Lane(keys.plan(sw, j), PlanBroadcast, tuple(f"agent{i}" for i in range(M) if j in nb[i]), 0.375 / M)
        for j in range(M)
    ]
    out += [Lane(keys.sim_report(sw), SimReport, ("supervisor",), 0.14)]
    out += [
        Lane(
            keys.state(sw, i),
            DroneState,
            (f"agent{i}",) * (i < M and not mav) + ("supervisor",),
            0.05 / (M + 1),
        )
        for i in range(M + 1)
    ]
    out += [Lane(keys.status(sw, i), AgentStatus, ("supervisor",), 0.05 / (M + 1)) for i in range(M + 1)]
    out += [Lane(keys.report(sw, i), AgentReport, ("supervisor",), 0.005 / (M + 1)) for i in range(M + 1)]
    out += [
        Lane(keys.control(sw), RunControl, (*agents, "supervisor"), 0.006),
        Lane(keys.mode(sw), ModeRequest, agents, 0.01),
        Lane(keys.estop(sw), EStop, agents, 0.004),
    ]
    return [ln for ln in out if ln.readers]


def schedule(weights: list[float], n: int) -> list[int]:
    """Lane of each of ``n`` payloads: smooth weighted round robin (each lane's turns evenly spaced)."""
    w = np.asarray(weights, dtype=float) / np.sum(weights)
    cur, out = np.zeros(len(w)), []
    for _ in range(n):
        cur += w
        j = int(np.argmax(cur))
        cur[j] -= 1.0
        out.append(j)
    return out


# ------------------------------------------------------------------------------------------ payloads
@dataclass(frozen=True)
class Payload:
    """One fuzz payload: its lane, bytes, how it was made (``bytes``, ``msgpack``, ``mutant:<op>``) and its
    local classification on its lane (a DecodeError reason, ``raised:<type>``, never ``valid``)."""

    lane: int
    data: bytes
    source: str
    reason: str
    retargeted: bool = False


def classify(data: bytes, cls: type[Message]) -> str:
    """``valid``, the DecodeError reason, or ``raised:<type>`` if unpack raised anything else (a bug)."""
    try:
        unpack(data, cls)
    except DecodeError as e:
        return e.reason
    except Exception as e:  # noqa: BLE001 - exactly what the fuzz looks for: recorded, never hidden
        return f"raised:{type(e).__name__}"
    return "valid"


def _pick(rng, seq):
    return seq[int(rng.integers(0, len(seq)))]


CHOICES: dict[str, tuple] = {
    "mode": ("idle", "fly", "land", "hold"),
    "event": ("start", "done"),
    "status": ("ok", "fallback"),
    "target": (None, 0, 2),
    "part": (0,),
    "parts": (1, 3),
}


def _value(rng, name: str, ann: Any) -> Any:
    """A valid random value of field ``name`` annotated ``ann`` (every number >= 0: the schema's ranges)."""
    if name in CHOICES:
        return _pick(rng, CHOICES[name])
    if ann is int:
        return int(rng.integers(0, 1000))
    if ann is float:
        return float(rng.exponential(5.0))
    if ann is bool:
        return bool(rng.random() < 0.5)
    if ann is str:
        return "fuzz" * int(rng.integers(1, 8))
    origin = get_origin(ann)
    if origin is tuple:  # Vec3 [m], [m/s], [m/s^2] or [N]
        return tuple(rng.normal(0.0, 5.0, 3).tolist())
    if origin is dict:  # counters by name (e.g. a vehicle's setpoints, ACKs)
        return {f"count{i}": float(rng.integers(0, 1000)) for i in range(int(rng.integers(0, 4)))}
    if origin is list:
        (item,) = get_args(ann)
        if item in (LinkReport, SimUavReport):
            return [
                _fill(rng, item, uav=i) if item is SimUavReport else _fill(rng, item)
                for i in range(int(rng.integers(0, 5)))
            ]
        return sorted(set(rng.integers(0, 64, int(rng.integers(0, 4))).tolist()))  # a list of UAV ids
    return _pick(rng, (None, float(rng.exponential(5.0))))  # an optional timing [ms]


def _fill(rng, cls: type, **fixed: Any) -> Any:
    """A random valid ``cls`` (a wire model): required fields always, optional ones half the time."""
    vals = {
        name: _value(rng, name, f.annotation)
        for name, f in cls.model_fields.items()
        if name not in fixed and name != "v" and (f.is_required() or rng.random() < 0.5)
    }
    return cls(**vals, **fixed)


def valid_message(rng, cls: type[Message]) -> Message:
    """A random schema-valid ``cls`` message (one of ``ALL_MESSAGES``); plans have 1..40 or 256 samples."""
    fixed: dict[str, Any] = {"header": _fill(rng, Header, src=_pick(rng, SRCS))}
    if cls is PlanBroadcast:
        T = int(rng.integers(1, 41)) if rng.random() < 0.9 else MAX_ARRAY_SAMPLES
        fixed.update(pos=rng.normal(0, 5, (T, 3)).tolist(), vel=rng.normal(0, 1, (T, 3)).tolist())
    return _fill(rng, cls, **fixed)


def random_bytes(rng) -> bytes:
    """Random bytes: mostly 0..64 B, some up to 2 KB, 16 KB and 70 KB (over the 64 KB cap)."""
    r = rng.random()
    top = 65 if r < 0.7 else 2049 if r < 0.9 else 16385 if r < 0.98 else 70001
    return rng.bytes(int(rng.integers(0, top)))


def random_value(rng, depth: int = 0) -> Any:
    """A random msgpack-able value (scalars, bin, ext, nested lists and maps; NaN/inf and extreme ints)."""
    r = int(rng.integers(0, 12 if depth < 4 else 8))
    if r == 0:
        return None
    if r == 1:
        return bool(rng.random() < 0.5)
    if r == 2:
        return int(rng.integers(-1000, 1000))
    if r == 3:
        return HUGE[int(rng.integers(0, len(HUGE)))]
    if r == 4:
        return float(rng.normal(0, 100))
    if r == 5:
        return NONFINITE[int(rng.integers(0, 3))]
    if r == 6:
        return "".join(map(chr, rng.integers(32, 0x2FF, int(rng.integers(0, 24)))))
    if r == 7:
        return rng.bytes(int(rng.integers(0, 16)))
    n = int(rng.integers(0, 7))
    if r == 8:
        return [random_value(rng, depth + 1) for _ in range(n)]
    if r == 9:
        return {f"k{int(rng.integers(0, 50))}": random_value(rng, depth + 1) for _ in range(n)}
    if r == 10:
        return {int(rng.integers(0, 9)): random_value(rng, depth + 1) for _ in range(n)}
    return msgpack.ExtType(int(rng.integers(0, 128)), rng.bytes(int(rng.integers(0, 8))))


def wrong_shape(rng) -> bytes:
    """A random msgpack value, or a map shaped like a message (``kind``, ``v``, a class's field names) whose
    values are random."""
    if rng.random() < 0.5:
        return msgpack.packb(random_value(rng), use_bin_type=True)
    cls = ALL_MESSAGES[int(rng.integers(0, len(ALL_MESSAGES)))]
    obj: dict[str, Any] = {"kind": cls.KIND, "v": 1 if rng.random() < 0.8 else random_value(rng)}
    for name in cls.model_fields:
        if name != "v" and rng.random() < 0.8:
            obj[name] = random_value(rng)
    return msgpack.packb(obj, use_bin_type=True)


def _leaves(obj: Any, out: list, depth: int = 0) -> list:
    """Every (container, key) under ``obj`` (dicts and lists), parents before children."""
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    for key, val in items:
        if isinstance(obj, dict) and key == "kind":
            continue
        out.append((obj, key))
        if depth < 4:
            _leaves(val, out, depth + 1)
    return out


OBJ_OPS = ("delete", "extra", "swap", "nonfinite", "huge", "oversize", "kind", "version", "vector")
BYTE_OPS = ("bitflip", "truncate", "extend", "splice", "double")


def mutate(rng, data: bytes) -> tuple[bytes, str]:
    """A mutation of the packed message ``data`` and its name (one of ``OBJ_OPS`` or ``BYTE_OPS``)."""
    ops = OBJ_OPS if rng.random() < 0.65 else BYTE_OPS
    op = ops[int(rng.integers(0, len(ops)))]
    b = bytearray(data)
    if op == "bitflip":
        for pos in rng.integers(0, len(b) * 8, int(rng.integers(1, 9))):
            b[pos // 8] ^= 1 << (pos % 8)
        return bytes(b), op
    if op == "truncate":
        return bytes(b[: int(rng.integers(0, len(b)))]), op
    if op == "extend":
        return bytes(b) + rng.bytes(int(rng.integers(1, 65))), op
    if op == "splice":
        at = int(rng.integers(0, len(b)))
        return bytes(b[:at]) + rng.bytes(int(rng.integers(1, 9))) + bytes(
            b[at + int(rng.integers(1, 9)) :]
        ), op
    if op == "double":
        return bytes(b) * 2, op
    obj = msgpack.unpackb(data, raw=False)
    spots = _leaves(obj, [])
    where, key = spots[int(rng.integers(0, len(spots)))]
    if op == "delete":
        where.pop(key)  # a dict's field or a list's element
    elif op == "extra":
        obj[f"x{int(rng.integers(0, 99))}"] = random_value(rng)
    elif op == "swap":
        where[key] = random_value(rng)
    elif op in ("nonfinite", "huge"):
        nums = [(w, k) for w, k in spots if isinstance(w[k], (int, float)) and not isinstance(w[k], bool)]
        w, k = nums[int(rng.integers(0, len(nums)))] if nums else (where, key)
        pool = NONFINITE if op == "nonfinite" else HUGE
        w[k] = pool[int(rng.integers(0, len(pool)))]
    elif op == "oversize":
        r = rng.random()
        where[key] = (
            [[0.5, 0.5, 0.5]] * int(rng.integers(257, 400))
            if r < 0.5
            else "s" * int(rng.integers(4097, 6000))
            if r < 0.75
            else list(range(int(rng.integers(300, 3000))))
        )
    elif op == "kind":
        r = rng.random()
        if r < 0.3:
            obj.pop("kind", None)
        else:
            obj["kind"] = (
                ALL_MESSAGES[int(rng.integers(0, len(ALL_MESSAGES)))].KIND if r < 0.7 else random_value(rng)
            )
    elif op == "version":
        obj["v"] = (0, 2, "1", 1.0, True, None, -1)[int(rng.integers(0, 7))]
    else:  # vector: a 3-vector (or any list) given the wrong length or nesting
        vecs = [(w, k) for w, k in spots if isinstance(w[k], list)]
        w, k = vecs[int(rng.integers(0, len(vecs)))] if vecs else (where, key)
        w[k] = ([1.0, 2.0], [1.0, 2.0, 3.0, 4.0], [[1.0, 2.0, 3.0]], [], ["1", "2", "3"])[
            int(rng.integers(0, 5))
        ]
    return msgpack.packb(obj, use_bin_type=True), op


def generate(seed: int, n: int, lanes_: list[Lane]) -> list[Payload]:
    """``n`` payloads for ``lanes_`` (module docstring), the same for the same ``seed``; none is valid on
    its lane (a valid one is moved to a lane of another class, ``retargeted``)."""
    rng = np.random.default_rng(seed)
    weights = [ln.weight for ln in lanes_]
    p = np.asarray(weights) / np.sum(weights)
    out = []
    for lane in schedule(weights, n):
        cls = lanes_[lane].cls
        r = rng.random()
        if r < 0.2:
            data, source = random_bytes(rng), "bytes"
        elif r < 0.4:
            data, source = wrong_shape(rng), "msgpack"
        else:
            base = cls if rng.random() < 0.8 else ALL_MESSAGES[int(rng.integers(0, len(ALL_MESSAGES)))]
            data, op = mutate(rng, pack(valid_message(rng, base)))
            source = f"mutant:{op}"
        reason, moved = classify(data, cls), False
        while reason == "valid":  # wrong kind on a lane of another class: invalid there
            lane = int(rng.choice(len(lanes_), p=p))
            reason, moved = classify(data, lanes_[lane].cls), True
        out.append(Payload(lane, data, source, reason, moved))
    return out


# ------------------------------------------------------------------------------- the outside session
