"""Property-based fuzzing of every wire decoder: ``unpack(bytes, cls)`` for every class in ``ALL_MESSAGES``.

Inputs: random bytes, random msgpack maps (right or wrong ``kind``/``v``, the class's field names with random
values) and mutated valid payloads (byte flips, cuts and insertions; a random node of the decoded map replaced,
deleted or given a sibling). Properties: ``unpack`` raises only :class:`DecodeError`; whatever it returns is
of the class, all floats finite, every array and string within the caps, and round-trips through ``pack``.

The valid payloads are ``SAMPLES`` of ``test_messages.py`` (one per message class, checked there). Runs are
derandomized with few examples (CI, 2 cores: a few seconds); ``SWARMRT_FUZZ=N`` runs N random examples per
test instead, e.g. ``SWARMRT_FUZZ=20000 .venv/bin/python -m pytest -q tests/unit/test_fuzz_messages.py``.
"""

from __future__ import annotations

import copy
import importlib.util
import math
import os
from pathlib import Path

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bus_schemas import (
    ALL_MESSAGES,
    MAX_ARRAY_SAMPLES,
    MAX_STR_BYTES,
    SCHEMA_VERSION,
    DecodeError,
    Message,
    pack,
    unpack,
)

FUZZ = settings(
    max_examples=int(os.environ.get("SWARMRT_FUZZ", "0")) or 40
)  # the rest: the "swarmrt" profile


def _samples() -> dict[type[Message], list[Message]]:
    spec = importlib.util.spec_from_file_location(
        "_msg_samples", Path(__file__).with_name("test_messages.py")
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out: dict[type[Message], list[Message]] = {}
    for m in mod.SAMPLES:
        out.setdefault(type(m), []).append(m)
    return out


SAMPLES = _samples()
CLASSES = list(ALL_MESSAGES)
IDS = [c.__name__ for c in CLASSES]

SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**64 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(width=32),
    st.sampled_from([0, -1, 1, 2**31, 2**63 - 1, 2**63, 1e308, -1e308, 5e-324, math.nan, math.inf]),
    st.text(max_size=16),
    st.binary(max_size=8),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=6), st.dictionaries(st.text(max_size=8), inner, max_size=6)
    ),
    max_leaves=24,
)
BIG = st.sampled_from(
    [
        [[0.0, 0.0, 0.0]] * (MAX_ARRAY_SAMPLES + 1),
        [0.0] * 3000,
        "x" * 5000,
        [[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[0]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]],
        {str(i): i for i in range(80)},
        [[1.0, 2.0]] * 4,
        [[1.0, 2.0, 3.0, 4.0]] * 4,
    ]
)
REPLACEMENTS = st.one_of(VALUES, BIG.map(copy.deepcopy))  # copies: a mutation never edits the constants


def _packb(obj) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


def _check(data: bytes, cls: type[Message]) -> None:
    """The property: DecodeError, or a sane message of ``cls``."""
    try:
        msg = unpack(data, cls)
    except DecodeError as e:
        assert e.reason in {"size", "malformed", "version", "kind", "schema", "nonfinite", "oversized"}
        return
    assert type(msg) is cls
    _sane(msg.model_dump(), "")
    assert unpack(pack(msg), cls) == msg


def _sane(x, where: str) -> None:
    if isinstance(x, float):
        assert math.isfinite(x), f"{where}: {x}"
    elif isinstance(x, str):
        assert len(x.encode()) <= MAX_STR_BYTES, where
    elif isinstance(x, (list, tuple)):
        assert len(x) <= MAX_ARRAY_SAMPLES, f"{where}: {len(x)} items"
        for i, v in enumerate(x):
            _sane(v, f"{where}[{i}]")
    elif isinstance(x, dict):
        for k, v in x.items():
            _sane(v, f"{where}.{k}")


def _paths(obj, prefix=()):
    """Every path (tuple of keys/indices) to a node of a decoded payload, the root included."""
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, (*prefix, i))


def _valid_maps(cls: type[Message]) -> list[dict]:
    return [msgpack.unpackb(pack(m), raw=False) for m in SAMPLES[cls]]


@pytest.mark.parametrize("cls", CLASSES, ids=IDS)
@FUZZ
@given(data=st.binary(max_size=512))
def test_random_bytes(cls, data):
    _check(data, cls)


@pytest.mark.parametrize("cls", CLASSES, ids=IDS)
@FUZZ
@given(st.data())
def test_random_maps(cls, data):
    names = [*cls.model_fields, "kind", "v", "bogus"]
    body = data.draw(st.dictionaries(st.sampled_from(names), REPLACEMENTS, max_size=len(names)))
    if data.draw(st.booleans()):  # mostly the right kind and version, so validation is reached
        body["kind"] = data.draw(st.sampled_from([cls.KIND, cls.KIND, "DroneState", "x"]))
        body["v"] = data.draw(
            st.sampled_from([SCHEMA_VERSION, SCHEMA_VERSION, SCHEMA_VERSION + 1, True, 1.0])
        )
    if data.draw(st.booleans()):
        header = {"src": "uav1", "seq": 3, "stamp": 0.5, "epoch": 7}
        for key in data.draw(st.lists(st.sampled_from([*header, "extra"]), max_size=3)):
            header[key] = data.draw(REPLACEMENTS)
        body["header"] = header
    _check(_packb(body), cls)


@pytest.mark.parametrize("cls", CLASSES, ids=IDS)
@FUZZ
@given(st.data())
def test_mutated_valid_payloads(cls, data):
    obj = data.draw(st.sampled_from(_valid_maps(cls)))
    for _ in range(data.draw(st.integers(1, 3))):
        paths = list(_paths(obj))[:256]  # a long array inserted earlier: its first nodes are enough
        path = data.draw(st.sampled_from(paths))
        if not path:
            continue
        parent = obj
        for key in path[:-1]:
            parent = parent[key]
        op = data.draw(st.sampled_from(["replace", "replace", "delete", "sibling"]))
        if op == "replace":
            parent[path[-1]] = data.draw(REPLACEMENTS)
        elif op == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[data.draw(st.text(max_size=8))] = data.draw(REPLACEMENTS)
        else:
            parent.append(data.draw(REPLACEMENTS))
    _check(_packb(obj), cls)


@pytest.mark.parametrize("cls", CLASSES, ids=IDS)
@FUZZ
@given(st.data())
def test_mutated_valid_bytes(cls, data):
    raw = bytearray(pack(data.draw(st.sampled_from(SAMPLES[cls]))))
    for _ in range(data.draw(st.integers(1, 4))):
        op = data.draw(st.sampled_from(["flip", "cut", "insert"]))
        i = data.draw(st.integers(0, max(len(raw) - 1, 0)))
        if op == "flip" and raw:
            raw[i] = data.draw(st.integers(0, 255))
        elif op == "cut":
            raw = raw[:i] + raw[i + data.draw(st.integers(1, 8)) :]
        else:
            raw[i:i] = data.draw(st.binary(min_size=1, max_size=8))
    _check(bytes(raw), cls)


def test_every_message_class_is_fuzzed_from_a_valid_sample():
    assert set(SAMPLES) == set(ALL_MESSAGES)
    for cls, msgs in SAMPLES.items():
        for m in msgs:
            _check(pack(m), cls)
