"""Round trips of every wire message and every DecodeError case."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest
from pydantic import ValidationError

from bus_schemas import (
    ALL_MESSAGES,
    MAX_ARRAY_SAMPLES,
    SCHEMA_VERSION,
    AgentReport,
    AgentStatus,
    Command,
    ConfigDigest,
    DecodeError,
    DroneState,
    EStop,
    FormationMetrics,
    Header,
    LinkReport,
    Message,
    ModeRequest,
    PlanBroadcast,
    RunControl,
    Sequencer,
    SimClock,
    SimReport,
    SimUavReport,
    TimePing,
    pack,
    unpack,
)
from bus_schemas.messages import SIM_REPORT_PART_UAVS

H = Header(src="uav1", seq=7, stamp=12.5)


def _plan(n: int = 12) -> PlanBroadcast:
    pos = np.column_stack([np.arange(n) * 0.1, np.zeros(n), np.full(n, 2.0)])
    return PlanBroadcast.from_arrays(H, 1, 3.0, 0.05, pos, np.tile([2.0, 0.0, 0.0], (n, 1)))


SAMPLES: list[Message] = [
    DroneState(header=H, uav=1, k=10, t=0.2, pos=(1.0, 2.0, 3.0), vel=(0.5, 0, 0), acc=[0, 0, -0.1]),
    Command(header=H, uav=1, k=10, t=0.2, force=(0.1, -0.2, 9.81), status="ok", solve_ms=0.35),
    _plan(),
    AgentStatus(
        header=H,
        uav=1,
        k=10,
        t=0.2,
        mode="fly",
        tick_ms=1.2,
        deadline_misses=0,
        solver_failures=1,
        decode_errors=2,
        neighbours_stale=0,
    ),
    FormationMetrics(header=H, t=0.2, formation_err_m=0.05, tracking_err_m=0.1, min_separation_m=0.9),
    ModeRequest(header=H, target=None, mode="land"),
    ModeRequest(header=H, target=2, mode="hold"),
    EStop(header=H, reason="operator"),
    SimClock(header=H, k=10, t=0.2),
    RunControl(header=H, event="done", k=500, t=10.0, pid=1234),
    ConfigDigest(header=H, name="uav1", fingerprint="0123456789abcdef", flat='{"nmpc.d_min":"0.25"}'),
    TimePing(header=H, to="uav1", t0=1765000000.25, t1=1765000000.26, t2=1765000000.27),
    SimReport(
        header=H,
        pid=77,
        ticks=600,
        part=0,
        parts=1,
        uavs=[
            SimUavReport(
                uav=0,
                failsafe_entries=0,
                failsafe_releases=0,
                failsafe_time_s=0.0,
                failsafe_worst_drift_m=0.0,
                held=0,
                clamped=0,
                rejected=0,
            ),
            SimUavReport(
                uav=2,
                failsafe_entries=1,
                failsafe_releases=0,
                failsafe_time_s=12.5,
                failsafe_worst_drift_m=0.21,
                held=10,
                clamped=1,
                rejected=3,
            ),
        ],
        held=10,
        failsafe_ticks=250,
        clamped=1,
        rejected=3,
        decode_errors=0,
    ),  # fmt: skip
    AgentReport(
        header=H,
        uav=1,
        pid=99,
        ticks=500,
        tick_ms_median=1.0,
        tick_ms_p99=2.5,
        tick_ms_max=4.0,
        tick_cpu_ms_median=0.9,
        tick_cpu_ms_p99=2.0,
        solve_ms_median=None,
        solve_ms_p99=None,
        deadline_misses=0,
        solver_failures=0,
        bad_inputs=0,
        rejected_plans=1,
        stale_neighbour_ticks=3,
        decode_errors=0,
        torch_loaded=False,
        peak_rss_mb=61.5,
        links=[
            LinkReport(
                src=0,
                dst=1,
                sent=500,
                received=498,
                delivered=400,
                dropped_injected=98,
                lost_real=2,
                latency_ms_median=100.0,
                latency_ms_p99=None,
            )
        ],
    ),
]


def test_every_message_type_has_a_sample() -> None:
    assert {type(m) for m in SAMPLES} == set(ALL_MESSAGES)


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip(msg: Message) -> None:
    data = pack(msg)
    assert isinstance(data, bytes)
    back = unpack(data, type(msg))
    assert back == msg and type(back) is type(msg)
    assert back.v == SCHEMA_VERSION


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_fast_pack_matches_model_dump(msg: Message) -> None:
    assert msgpack.unpackb(pack(msg)) == msgpack.unpackb(
        msgpack.packb({"kind": msg.KIND, **msg.model_dump()})
    )


def test_plan_arrays() -> None:
    plan = unpack(pack(_plan(12)), PlanBroadcast)
    t, pos, vel = plan.to_arrays()
    assert t.shape == (12,) and pos.shape == (12, 3) and vel.shape == (12, 3)
    assert t[0] == 3.0 and math.isclose(t[5], 3.0 + 5 * 0.05)
    np.testing.assert_allclose(pos[:, 0], np.arange(12) * 0.1)


def test_sequencer_counts() -> None:
    seq = Sequencer("sim")
    hdrs = [seq.next(0.1 * i) for i in range(3)]
    assert [h.seq for h in hdrs] == [0, 1, 2] and {h.src for h in hdrs} == {"sim"}
    assert hdrs[1] == Header(src="sim", seq=1, stamp=0.1)
    with pytest.raises(ValueError):
        seq.next(float("nan"))
    with pytest.raises(ValidationError):
        Sequencer("")


def test_models_are_frozen_strict_and_refuse_nonfinite() -> None:
    msg = SAMPLES[0]
    with pytest.raises(ValidationError):
        msg.k = 3  # type: ignore[misc]
    with pytest.raises(ValidationError):
        SimClock(header=H, k="3", t=0.0)  # type: ignore[arg-type]
    with pytest.raises(ValidationError):
        SimClock(header=H, k=True, t=0.0)
    with pytest.raises(ValidationError):
        SimClock(header=H, k=1, t=0.0, extra=1)  # type: ignore[call-arg]
    with pytest.raises(ValidationError):
        SimClock(header=H, k=1, t=float("nan"))
    with pytest.raises(ValidationError):
        PlanBroadcast(header=H, uav=0, t0=0.0, dt=0.1, pos=[(0, 0, 0)], vel=[(0, 0, 0)] * 2)


def _raw(msg: Message) -> dict:
    return msgpack.unpackb(pack(msg))


def _reason(data: bytes, cls: type[Message], **kw: int) -> str:
    with pytest.raises(DecodeError) as exc:
        unpack(data, cls, **kw)
    assert isinstance(exc.value, ValueError)
    return exc.value.reason


def test_wrong_version() -> None:
    raw = _raw(SAMPLES[0]) | {"v": SCHEMA_VERSION + 1}
    assert _reason(msgpack.packb(raw), DroneState) == "version"


def test_wrong_kind() -> None:
    assert _reason(pack(SAMPLES[0]), Command) == "kind"
    raw = _raw(SAMPLES[0])
    del raw["kind"]
    assert _reason(msgpack.packb(raw), DroneState) == "kind"


@pytest.mark.parametrize(
    "field,value",
    [("k", "10"), ("k", 1.5), ("uav", True), ("pos", [1, 2]), ("pos", ["a", 0, 0]), ("t", None)],
)
def test_wrong_type(field: str, value: object) -> None:
    raw = _raw(SAMPLES[0]) | {field: value}
    assert _reason(msgpack.packb(raw), DroneState) == "schema"


def test_nested_report_validated() -> None:
    raw = _raw(SAMPLES[-1])
    raw["links"][0]["sent"] = -1
    assert _reason(msgpack.packb(raw), AgentReport) == "schema"
    raw["links"][0]["sent"], raw["links"][0]["latency_ms_median"] = 1, float("nan")
    assert _reason(msgpack.packb(raw), AgentReport) == "nonfinite"


def test_missing_and_extra_fields() -> None:
    raw = _raw(SAMPLES[0])
    assert _reason(msgpack.packb({k: v for k, v in raw.items() if k != "acc"}), DroneState) == "schema"
    assert _reason(msgpack.packb(raw | {"bogus": 1}), DroneState) == "schema"


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")])
def test_nonfinite(bad: float) -> None:
    raw = _raw(SAMPLES[0])
    raw["pos"] = [0.0, bad, 0.0]
    assert _reason(msgpack.packb(raw), DroneState) == "nonfinite"
    raw = _raw(SAMPLES[0])
    raw["header"]["stamp"] = bad
    assert _reason(msgpack.packb(raw), DroneState) == "nonfinite"
    raw = _raw(SAMPLES[2])
    raw["vel"][3] = [bad, 0.0, 0.0]
    assert _reason(msgpack.packb(raw), PlanBroadcast) == "nonfinite"


def test_oversized() -> None:
    raw = _raw(SAMPLES[2])
    for n in (MAX_ARRAY_SAMPLES + 1, 3 * MAX_ARRAY_SAMPLES):
        raw["pos"] = raw["vel"] = [[0.0, 0.0, 0.0]] * n
        assert _reason(msgpack.packb(raw), PlanBroadcast) == "oversized"
    assert _reason(pack(_plan(20)), PlanBroadcast, max_samples=16) == "oversized"
    assert unpack(pack(_plan(16)), PlanBroadcast, max_samples=16).n_samples == 16
    assert _reason(pack(_plan(20)), PlanBroadcast, max_bytes=100) == "size"


def test_truncated() -> None:
    data = pack(SAMPLES[2])
    for cut in (1, len(data) // 2, len(data) - 1):
        assert _reason(data[:cut], PlanBroadcast) == "malformed"
    assert _reason(b"", DroneState) == "malformed"


@pytest.mark.parametrize(
    "junk",
    [
        b"\xc1\xc1\xc1",
        b"garbage bytes",
        b"\x01",
        msgpack.packb([1, 2, 3]),
        pack(SAMPLES[0]) + b"\x00",
        bytes(range(256)),
    ],
)
def test_garbage(junk: bytes) -> None:
    assert _reason(junk, DroneState) == "malformed"


def test_random_bytes_never_raise_anything_else() -> None:
    rng = np.random.default_rng(0)
    good = pack(SAMPLES[2])
    for _ in range(500):
        data = bytearray(good)
        for i in rng.integers(0, len(data), size=3):
            data[i] = int(rng.integers(0, 256))
        try:
            unpack(bytes(data), PlanBroadcast)
        except DecodeError:
            pass


def _uav_report(uav: int, big: bool = False) -> SimUavReport:
    n, x = (2**62, 1e300) if big else (0, 0.0)
    return SimUavReport(
        uav=uav, failsafe_entries=n, failsafe_releases=n, failsafe_time_s=x, failsafe_worst_drift_m=x,
        held=n, clamped=n, rejected=n,
    )  # fmt: skip


def test_sim_report_parts_cover_the_uav_range_within_the_default_caps() -> None:
    # 256 parts of 256 UAVs = 65536 = every UavId; one full part, every number at its widest, still decodes
    # with unpack's default byte and sample caps (what every subscription uses)
    assert SIM_REPORT_PART_UAVS * 256 == 65536
    last = 256 * SIM_REPORT_PART_UAVS - 1
    part = SimReport(
        header=H, pid=2**31, ticks=2**62, part=255, parts=256,
        uavs=[_uav_report(u, big=True) for u in range(last - SIM_REPORT_PART_UAVS + 1, last + 1)],
        held=2**62, failsafe_ticks=2**62, clamped=2**62, rejected=2**62, decode_errors=2**62,
    )  # fmt: skip
    data = pack(part)
    assert len(data) < 64 * 1024
    assert unpack(data, SimReport) == part


def test_sim_report_is_strict() -> None:
    ok = dict(header=H, pid=1, ticks=1, held=0, failsafe_ticks=0, clamped=0, rejected=0, decode_errors=0)
    with pytest.raises(ValidationError):  # part out of range
        SimReport(**ok, part=1, parts=1, uavs=[])
    with pytest.raises(ValidationError):  # unsorted / duplicate UAVs
        SimReport(**ok, part=0, parts=1, uavs=[_uav_report(1), _uav_report(0)])
    with pytest.raises(ValidationError):
        SimReport(**ok, part=0, parts=1, uavs=[_uav_report(1), _uav_report(1)])
    with pytest.raises(ValidationError):  # too many UAVs in one part
        SimReport(**ok, part=0, parts=1, uavs=[_uav_report(u) for u in range(SIM_REPORT_PART_UAVS + 1)])
    with pytest.raises(ValidationError):  # UAV ids are UavIds
        _uav_report(65536)
    raw = _raw(next(m for m in SAMPLES if isinstance(m, SimReport)))
    raw["uavs"][1]["failsafe_worst_drift_m"] = float("inf")
    assert _reason(msgpack.packb(raw), SimReport) == "nonfinite"
    raw["uavs"][1]["failsafe_worst_drift_m"], raw["uavs"][1]["clamped"] = 0.1, -1
    assert _reason(msgpack.packb(raw), SimReport) == "schema"
