"""Wire base: the ``Message`` model, its ``Header``, field types, and ``pack()`` / ``unpack()``.

Wire format (schema version :data:`SCHEMA_VERSION`): one msgpack map per payload::

    {"kind": "<class name>", "v": 1, "header": {"src": str, "seq": int, "stamp": float, "epoch": int, "wall": float},
     <fields>...}

- ``kind`` names the message class, so unpacking bytes as the wrong class is detected.
- ``header.epoch`` is the sender's session id (:func:`new_epoch`, drawn once per sender process), so a
  receiver orders ``seq`` per (src, epoch) and recognises a restarted sender. It was added without a schema
  version bump: a payload without it (an older sender) decodes with ``epoch = 0``, "no epoch".
- ``header.wall`` is the sender's host wall clock at the put (Unix seconds), for measuring the real
  transport latency of a link; 0 (also what a payload without it decodes to) means "not given". Control never
  reads it: every decision uses ``stamp`` and the tick.
- Floats are msgpack float64. A ``Vec3`` is a 3-element array; a ``(T, 3)`` array (``PlanBroadcast.pos``)
  is an array of ``T`` 3-element arrays (nested lists, language-neutral, no byte-order questions).
- Every physical float must be finite: NaN/inf is a decode error, and also refused when building a message.

Models are pydantic v2, frozen, ``extra="forbid"``, strict (no str->number coercion, no bool as int; an int
is accepted where a float is expected). Vectors accept any length-3 sequence (tuple, list, numpy array).
"""

from __future__ import annotations

import math
import secrets
from typing import Annotated, Any, ClassVar, Literal, TypeVar

import msgpack
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

SCHEMA_VERSION = 1
MAX_PAYLOAD_BYTES = 64 * 1024
"""Default cap on a payload's size before it is parsed (bytes)."""
MAX_STR_BYTES = 60_000
"""Cap on any string in a payload (bytes; the decoder's). The longest string field is ``ConfigDigest.flat``, the
whole flattened run config: 4.8 kB on 2026-12-21, when a 4096 cap made every ConfigDigest undecodable and the
config gate refuse every process. :data:`MAX_PAYLOAD_BYTES` still bounds the sum."""
MAX_ARRAY_SAMPLES = 256
"""Hard schema cap on the length of any sample array (e.g. ``PlanBroadcast.pos``, ``T <= 256``)."""

FiniteFloat = Annotated[float, Field(strict=True, allow_inf_nan=False)]
"""A finite float (NaN/inf refused)."""
NonNegFloat = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0)]
"""A finite float >= 0."""
Vec3 = Annotated[tuple[FiniteFloat, FiniteFloat, FiniteFloat], Field(strict=False)]
"""A 3-vector ``(x, y, z)`` of finite floats; accepts any length-3 sequence."""
Vec3Array = Annotated[list[Vec3], Field(strict=False, min_length=1, max_length=MAX_ARRAY_SAMPLES)]
"""A ``(T, 3)`` array as ``T`` Vec3 rows, ``1 <= T <= MAX_ARRAY_SAMPLES``."""
EPOCH_MAX = 2**63 - 1
"""Largest header epoch (63 bits: a signed 64-bit integer in every language)."""
UavId = Annotated[int, Field(strict=True, ge=0, le=65535)]
"""UAV index (0-based)."""
Tick = Annotated[int, Field(strict=True, ge=0)]
"""Control tick index ``k``."""

DecodeReason = Literal["size", "malformed", "version", "kind", "schema", "nonfinite", "oversized"]


class DecodeError(ValueError):
    """A payload could not be decoded into the requested message class.

    ``reason`` is one of ``size`` (payload over the byte cap), ``malformed`` (truncated/garbage bytes or not a
    map), ``version`` (wrong schema version), ``kind`` (another message kind), ``schema`` (missing/extra
    fields, wrong types or ranges), ``nonfinite`` (NaN/inf in a float), ``oversized`` (array too long).
    """

    def __init__(self, reason: DecodeReason, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason: DecodeReason = reason
        self.detail = detail


class WireModel(BaseModel):
    """Base for every model on the wire: frozen, no extra fields, strict types."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)


class Header(WireModel):
    """Per-message header.

    ``src``: sender id (e.g. ``"uav3"``, ``"sim"``); ``seq``: per-publisher sequence number (starts at 0,
    +1 per message; a plan's is its tick); ``stamp``: send time in seconds on the sender's clock (states, plans and
    commands: the tick's sim time, in lockstep and in realtime alike); ``epoch``: the sender's session id, ``1 <= epoch <= EPOCH_MAX`` drawn
    at random once per sender process (:func:`new_epoch`), or 0 where the sender gives none. ``seq`` is
    ordered within one (src, epoch): a restarted sender has a new epoch and counts from its own start.
    ``wall``: the sender's host wall clock at the put [Unix s], 0 where not given (measurement only).
    """

    src: Annotated[str, Field(min_length=1, max_length=64)]
    seq: Annotated[int, Field(strict=True, ge=0)]
    stamp: FiniteFloat
    epoch: Annotated[int, Field(strict=True, ge=0, le=EPOCH_MAX)] = 0
    wall: NonNegFloat = 0.0


def new_epoch() -> int:
    """A fresh random sender epoch in ``[1, EPOCH_MAX]`` (session id; 0 means "none")."""
    return secrets.randbits(63) or 1


class Message(WireModel):
    """Base of every wire message. Subclasses are registered by class name as their ``kind``."""

    KIND: ClassVar[str] = ""
    REGISTRY: ClassVar[dict[str, type[Message]]] = {}

    v: Annotated[int, Field(strict=True)] = SCHEMA_VERSION
    header: Header

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.KIND = cls.__name__
        Message.REGISTRY[cls.KIND] = cls

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs: Any) -> None:
        super().__pydantic_init_subclass__(**kwargs)
        clash = [n for n in cls.model_fields if n == "kind"]
        if clash:
            raise TypeError(f"{cls.__name__}: field name(s) {clash} are reserved on the wire")

    @field_validator("v")
    @classmethod
    def _check_version(cls, v: int) -> int:
        if v != SCHEMA_VERSION:
            raise ValueError(f"schema version {v} != {SCHEMA_VERSION}")
        return v


class Sequencer:
    """Makes headers for one publisher: fixed ``src`` and ``epoch``, ``seq`` counting up from 0.

    >>> hdr = Sequencer("uav0", epoch=new_epoch()).next(stamp=0.02)
    """

    def __init__(self, src: str, start: int = 0, epoch: int = 0) -> None:
        Header(src=src, seq=start, stamp=0.0, epoch=epoch)  # validates src, start and epoch once
        self.src = src
        self.seq = start
        self.epoch = epoch

    def next(self, stamp: float) -> Header:
        """Header for the next message sent at ``stamp`` (seconds, sender's clock; must be finite)."""
        stamp = float(stamp)
        if not math.isfinite(stamp):
            raise ValueError(f"header stamp must be finite, got {stamp}")
        # fields checked in __init__
        hdr = Header.model_construct(src=self.src, seq=self.seq, stamp=stamp, epoch=self.epoch)
        self.seq += 1
        return hdr


M = TypeVar("M", bound=Message)


def pack(msg: Message) -> bytes:
    """Serialise ``msg`` to msgpack bytes (format in the module docstring)."""
    # Same result as msg.model_dump() (a unit test checks), ~3x faster: pydantic keeps field values in
    # __dict__, and the header is usually the only nested model.
    body = msg.__dict__.copy()
    body["header"] = msg.header.__dict__
    body["kind"] = msg.KIND
    try:
        return msgpack.packb(body, use_bin_type=True)
    except TypeError:  # other nested models (e.g. AgentReport.links): the generic path
        return msgpack.packb({**msg.model_dump(), "kind": msg.KIND}, use_bin_type=True)


def unpack(
    data: bytes | bytearray | memoryview,
    cls: type[M],
    *,
    max_bytes: int = MAX_PAYLOAD_BYTES,
    max_samples: int = MAX_ARRAY_SAMPLES,
) -> M:
    """Decode ``data`` as a ``cls`` message; raises :class:`DecodeError` (never anything else).

    ``max_bytes`` caps the payload size; ``max_samples`` caps the length of every array field (it may be
    tighter than the schema cap :data:`MAX_ARRAY_SAMPLES`, never looser).
    """
    if len(data) > max_bytes:
        raise DecodeError("size", f"payload of {len(data)} bytes > cap {max_bytes}")
    try:
        obj = msgpack.unpackb(
            data,
            raw=False,
            strict_map_key=True,
            max_str_len=MAX_STR_BYTES,
            max_bin_len=0,
            max_ext_len=0,
            max_array_len=max(max_samples, MAX_ARRAY_SAMPLES) + 1,
            max_map_len=64,
        )
    except Exception as e:  # noqa: BLE001 - msgpack raises a zoo of types for garbage input
        if isinstance(e, ValueError) and "exceeds max_array_len" in str(e):
            raise DecodeError("oversized", str(e)) from None
        raise DecodeError("malformed", f"not msgpack ({type(e).__name__}: {e})") from None
    if not isinstance(obj, dict):
        raise DecodeError("malformed", f"payload is a {type(obj).__name__}, not a map")
    kind = obj.pop("kind", None)
    if "v" not in obj:
        raise DecodeError("malformed", "no schema version field 'v'")
    if obj["v"] != SCHEMA_VERSION:
        raise DecodeError("version", f"schema version {obj['v']!r}, expected {SCHEMA_VERSION}")
    if kind != cls.KIND:
        raise DecodeError("kind", f"payload kind {kind!r}, expected {cls.KIND!r}")
    for name, val in obj.items():
        if isinstance(val, list) and len(val) > max_samples:
            raise DecodeError("oversized", f"field {name!r} has {len(val)} samples > cap {max_samples}")
    try:
        return cls.__pydantic_validator__.validate_python(obj)  # = cls.model_validate(obj), less overhead
    except ValidationError as e:
        errs = e.errors(include_url=False)
        types = {err["type"] for err in errs}
        where = "; ".join(f"{'.'.join(map(str, err['loc']))}: {err['msg']}" for err in errs[:3])
        if "finite_number" in types:
            raise DecodeError("nonfinite", where) from None
        if "too_long" in types:
            raise DecodeError("oversized", where) from None
        raise DecodeError("schema", where) from None
