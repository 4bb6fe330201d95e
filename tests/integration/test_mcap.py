"""``run.mcap`` of real runs (sim, agents, supervisor as processes over zenoh on loopback), read back with the
``mcap`` reader: the channels, the message counts per channel, the poses against ``ticks.csv`` (to 1e-9), the
wire messages against the poses, the config metadata and the logs; and a supervisor killed with SIGKILL
leaves a file readable up to its last chunk (<= 2 s of sim time before the kill).
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader

from bus_schemas import DroneState, PlanBroadcast, keys, unpack
from swarmrt.cli import build_parser
from swarmrt.config import load_config
from swarmrt.run.launch import _mcap_set
from swarmrt.run.mcaplog import RUN_MCAP, read_messages
from swarmrt.run.runlog import read_ticks_csv

from .test_faults import _ticks_logged, wait_for
from .test_recording import LOST_S, Tap, _kill_supervisor

pytestmark = pytest.mark.integration


def _xyz(msg: bytes) -> np.ndarray:
    p = json.loads(msg)["pose"]["position"]
    return np.array([p["x"], p["y"], p["z"]])


def _by_topic(path) -> dict[str, list[tuple[int, int, bytes]]]:
    out: dict[str, list[tuple[int, int, bytes]]] = {}
    for topic, log_ns, pub_ns, data in read_messages(path):
        out.setdefault(topic, []).append((log_ns, pub_ns, data))
    return out


def test_run_mcap_has_every_channel_and_its_poses_match_ticks_csv(launch):
    wall0 = time.time_ns()
    launcher, cfg, out = launch("clock=lockstep", "duration_s=4")
    assert launcher.wait() == 0
    wall1 = time.time_ns()
    ticks = read_ticks_csv(out / "ticks.csv")
    M, sw = ticks.pos.shape[1], cfg.swarm
    with open(out / RUN_MCAP, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()  # a finished file: summary, statistics, chunk indexes
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert summary is not None and summary.statistics is not None
    topics = {c.topic: c for c in summary.channels.values()}
    counts = {topics_id.topic: summary.statistics.channel_message_counts.get(cid, 0)
              for cid, topics_id in summary.channels.items()}  # fmt: skip
    per_uav = [f"/uav{i}/{n}" for i in range(M) for n in ("pose", "plan")]
    wire = [f(sw, i) for i in range(M) for f in (keys.state, keys.plan, keys.status, keys.report)]
    expected = {*per_uav, "/links", "/formation", "/log", *wire, keys.control(sw), keys.sim_report(sw)}
    assert expected <= set(topics), sorted(expected - set(topics))
    for t in per_uav + ["/links", "/formation", "/log"]:
        assert topics[t].message_encoding == "json"
        assert summary.schemas[topics[t].schema_id].encoding == "jsonschema"
    assert summary.schemas[topics["/uav0/pose"].schema_id].name == "foxglove.PoseInFrame"
    assert summary.schemas[topics["/uav0/plan"].schema_id].name == "foxglove.SceneUpdate"
    assert summary.schemas[topics["/log"].schema_id].name == "foxglove.Log"
    assert all(topics[k].message_encoding == "msgpack" and topics[k].schema_id == 0 for k in wire)

    n = ticks.t.size
    print(f"\nrun.mcap: {(out / RUN_MCAP).stat().st_size / 1e3:.0f} kB, {n} ticks, counts {counts}")
    for i in range(
        M
    ):  # every state on the loopback reached the supervisor: one pose and one raw state per tick
        assert counts[f"/uav{i}/pose"] == counts[keys.state(sw, i)] == n
        assert counts[keys.report(sw, i)] == 1
        assert 0 < counts[f"/uav{i}/plan"] <= counts[keys.plan(sw, i)]
        assert counts[f"/uav{i}/plan"] >= 0.8 * (ticks.t[-1] - ticks.t[0]) / 0.1  # decimated to 10 Hz
    assert 0 < counts["/formation"] <= n and counts["/links"] > 0

    msgs = _by_topic(out / RUN_MCAP)
    for i in range(M):
        poses = msgs[f"/uav{i}/pose"]
        for row, (log_ns, pub_ns, data) in ((0, poses[0]), (-1, poses[-1])):
            np.testing.assert_allclose(_xyz(data), ticks.pos[row, i], rtol=0, atol=1e-9)
            assert log_ns == round(ticks.t[row] * 1e9)  # log time: sim time
            assert wall0 <= pub_ns <= wall1  # publish time: wall time
        raw = [unpack(d, DroneState) for _, _, d in msgs[keys.state(sw, i)]]
        assert [s.uav for s in raw] == [i] * n
        np.testing.assert_array_equal(
            np.array([s.pos for s in raw]), np.array([_xyz(d) for _, _, d in poses])
        )
        plan = unpack(msgs[keys.plan(sw, i)][0][2], PlanBroadcast)
        assert plan.uav == i and plan.n_samples >= 2
        scene = json.loads(msgs[f"/uav{i}/plan"][0][2])["entities"][0]
        assert scene["frame_id"] == "world" and len(scene["lines"]) == 2  # the plan and the reference
        assert len(scene["lines"][0]["points"]) == plan.n_samples
    links = json.loads(msgs["/links"][-1][2])["entities"][0]["lines"][0]
    assert len(links["points"]) == len(links["colors"]) == 2 * M * (M - 1) // 2  # the triangle: 3 pairs
    logs = [json.loads(d)["message"] for _, _, d in msgs["/log"]]
    assert any(m.startswith("run start") for m in logs) and any(m.startswith("run done") for m in logs)
    assert sum("mode" in m and "-> fly" in m for m in logs) == M, logs
    assert yaml.safe_load(meta["config"]["yaml"])["swarm"] == sw and meta["config"]["n_uav"] == str(M)
    assert json.loads(meta["result"]["verdict"]) == json.loads((out / "metrics.json").read_text())["verdict"]


@pytest.mark.parametrize("clock", ["realtime", "lockstep"])
def test_killed_supervisor_leaves_an_mcap_readable_to_its_last_chunk(launch, clock):
    launcher, cfg, out = launch(f"clock={clock}", "duration_s=60")
    wait_for(lambda: _ticks_logged(out), 60, "the run to start")
    tap = Tap(launcher, cfg)
    try:
        tap.wait_sim_time(5.0, 30)
        t_kill, _ = _kill_supervisor(launcher, tap)
    finally:
        tap.close()
    assert launcher.wait() == 1
    with open(out / RUN_MCAP, "rb") as f:  # no footer: the summary cannot be read, the messages can
        with pytest.raises(Exception):  # noqa: B017 - whichever error the reader gives for a missing footer
            make_reader(f).get_summary().statistics  # noqa: B018
    msgs = _by_topic(out / RUN_MCAP)
    ticks = read_ticks_csv(out / "ticks.csv", partial=True)
    M = ticks.pos.shape[1]
    for i in range(M):
        poses = {log_ns: _xyz(d) for log_ns, _, d in msgs[f"/uav{i}/pose"]}
        last = max(poses) / 1e9
        print(
            f"\n{clock} uav{i}: killed at sim t={t_kill:.2f} s, run.mcap poses up to {t_kill - last:.2f} s before"
        )
        assert t_kill - last <= LOST_S
        for row in (0, -1):  # every row of ticks.csv (flushed with the same cadence) has its pose
            np.testing.assert_allclose(poses[round(ticks.t[row] * 1e9)], ticks.pos[row, i], rtol=0, atol=1e-9)
    assert any(json.loads(d)["message"].startswith("run start") for _, _, d in msgs["/log"])


def test_no_mcap_flag_turns_the_recording_off(tmp_path):
    args = build_parser().parse_args(["run", "cfg.yaml", "--no-mcap"])
    assert load_config(None, _mcap_set(args)).supervisor.mcap is False
    assert (
        load_config(None, _mcap_set(build_parser().parse_args(["run", "cfg.yaml"]))).supervisor.mcap is True
    )
