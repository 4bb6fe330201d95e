"""Fault rows ``fuzz`` and ``absurd-command`` against the real processes, and the fuzz payload generator.

The live tests launch real runs (realtime, 3 UAVs) and send from an outside raw zenoh session: 3,000 fuzzed
payloads (~14 s) and absurd commands (~11 s). The generator tests are fast and need no processes.
"""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest

from bus_schemas import (
    ALL_MESSAGES,
    MAX_ARRAY_SAMPLES,
    MAX_PAYLOAD_BYTES,
    Command,
    DroneState,
    EStop,
    Header,
    ModeRequest,
    PlanBroadcast,
    RunControl,
    pack,
)
from swarmrt.evaluation.faults.fuzz import absurd_row, expected_acc, fuzz_config, fuzz_row
from swarmrt.evaluation.faults.fuzz_payloads import classify, generate, lanes, valid_message

H = Header(src="uav1", seq=7, stamp=12.5)
STATE = DroneState(
    header=H, uav=1, k=10, t=0.5, pos=(1.0, 2.0, 3.0), vel=(0.0, 0.0, 0.0), acc=(0.0, 0.0, 0.0)
)


def _packed(msg, **change) -> bytes:
    obj = msgpack.unpackb(pack(msg), raw=False)
    obj.update(change)
    return msgpack.packb(obj, use_bin_type=True)


def test_classification_of_known_payloads():
    assert classify(pack(STATE), DroneState) == "valid"
    assert classify(pack(STATE), Command) == "kind"
    assert classify(b"", DroneState) == "malformed"
    assert classify(b"\xc1", DroneState) == "malformed"
    assert classify(pack(STATE)[:-3], DroneState) == "malformed"
    assert classify(b"\x00" * (MAX_PAYLOAD_BYTES + 1), DroneState) == "size"
    assert classify(msgpack.packb([1, 2, 3]), DroneState) == "malformed"
    assert classify(_packed(STATE, pos=[math.nan, 0.0, 0.0]), DroneState) == "nonfinite"
    assert classify(_packed(STATE, pos=[1.0, 2.0]), DroneState) == "schema"
    assert classify(_packed(STATE, extra=1), DroneState) == "schema"
    assert classify(_packed(STATE, v=2), DroneState) == "version"
    assert classify(_packed(STATE, pos=[1e308, -1e308, 5e-324]), DroneState) == "valid"  # finite: valid
    plan = PlanBroadcast.from_arrays(H, 0, 1.0, 0.05, np.zeros((4, 3)), np.zeros((4, 3)))
    rows = [[0.0, 0.0, 0.0]] * (MAX_ARRAY_SAMPLES + 1)
    assert classify(_packed(plan, pos=rows, vel=rows), PlanBroadcast) == "oversized"


def test_generated_messages_are_valid_and_payloads_invalid_on_their_lane():
    rng = np.random.default_rng(3)
    for cls in ALL_MESSAGES:
        for _ in range(30):
            assert classify(pack(valid_message(rng, cls)), cls) == "valid"
    ls = lanes(fuzz_config(2000))
    payloads = generate(11, 2000, ls)
    assert len(payloads) == 2000 and {p.lane for p in payloads} == set(range(len(ls)))
    for p in payloads:  # every payload invalid where it is sent, as recorded; no decoder raised
        assert p.reason == classify(p.data, ls[p.lane].cls) != "valid"
        assert not p.reason.startswith("raised")
    # control, mode and estop could end or land the run: nothing valid there
    guarded = {i for i, ln in enumerate(ls) if ln.cls in (RunControl, ModeRequest, EStop)}
    assert len(guarded) == 3 and sum(p.lane in guarded for p in payloads) > 0
    kinds = {p.source.split(":")[0] for p in payloads}
    assert kinds == {"bytes", "msgpack", "mutant"}
    assert max(len(p.data) for p in generate(11, 5000, ls)) > MAX_PAYLOAD_BYTES // 4


def test_generator_is_deterministic_per_seed():
    ls = lanes(fuzz_config(500))
    a, b, c = generate(5, 500, ls), generate(5, 500, ls), generate(6, 500, ls)
    assert [(p.lane, p.data) for p in a] == [(p.lane, p.data) for p in b]
    assert [p.data for p in a] != [p.data for p in c]


def test_expected_acc_of_absurd_forces_is_outside_the_nmpc_box():
    cfg = fuzz_config(1)
    up = expected_acc(cfg, (1e308, 1e308, 1e308))  # clamped to (0, 0, 31) N: more than the NMPC's 25 N
    assert up[:2] == pytest.approx([0.0, 0.0]) and up[2] > 25.0 / cfg.nmpc.mass - cfg.nmpc.g0
    assert expected_acc(cfg, (-1e308, -1e308, -1e308)) == pytest.approx([0.0, 0.0, -cfg.nmpc.g0])


def _why(row) -> str:
    return f"{row.note}; measured {row.measured}"


@pytest.mark.integration
def test_fuzz_of_the_running_processes_is_all_counted(tmp_path):
    row = fuzz_row(quick=True, work=tmp_path, n=3000)
    m = row.measured
    assert row.fault.startswith("3,000 fuzzed payloads") and row.command == "swarmrt eval faults --only fuzz"
    assert row.passed, _why(row)
    assert m["sent"] == 3000 and m["crashes"] == 0 and m["status_complete"] == 1, _why(row)
    for who in ("sim", "agent0", "agent1", "agent2", "supervisor"):
        assert m[f"{who}_invalid_sent"] > 0, _why(row)


@pytest.mark.integration
def test_absurd_command_is_clamped_counted_and_the_run_goes_on(tmp_path):
    row = absurd_row(quick=True, work=tmp_path)
    m = row.measured
    assert row.command == "swarmrt eval faults --only absurd-command"
    assert row.passed, _why(row)
    assert m["absurd_applied"] >= 1 and m["victim_clamped"] >= m["absurd_applied"], _why(row)
    assert m["nonfinite"] == 0 and m["min_separation_m"] >= m["d_min_m"], _why(row)
