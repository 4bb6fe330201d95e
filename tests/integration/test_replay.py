"""``swarmrt replay`` of a real run's ``run.mcap`` (sim, agents, supervisor over zenoh on loopback): into the
live view, a Foxglove WebSocket client gets every pose with its recorded bytes and log time, paced at the
recorded sim time; onto the bus (``swarmrt replay --bus --speed 10`` as a process), a raw zenoh subscriber
counts per key exactly the recording's messages, in about a tenth of the recorded time; a fresh supervisor
process fed only by a bus replay writes the recorded ticks again; a truncated (killed) recording replays up
to its last whole chunk.
"""

from __future__ import annotations

import asyncio
import os
import re
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from bus_schemas import DroneState, keys, unpack
from swarmrt.bus import Bus, loopback_config
from swarmrt.config import load_config
from swarmrt.run.launch import Launcher
from swarmrt.run.live import LiveView
from swarmrt.run.mcaplog import RUN_MCAP, read_records
from swarmrt.run.replay import replay, scan
from swarmrt.run.runlog import TICKS_CSV, read_ticks_csv

from .conftest import BASE, children_alive

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """One 4 s lockstep run of the 3-UAV circle: ``(cfg, run folder)``."""
    cfg = load_config(None, [*BASE, "clock=lockstep", "duration_s=4"])
    out = tmp_path_factory.mktemp("replay") / "run"
    launcher = Launcher(cfg, out)
    try:
        launcher.start()
        assert launcher.wait() == 0
    finally:
        launcher.stop(grace_s=3.0)
        assert not children_alive(launcher), "orphan processes after the run"
    return cfg, out


def _recorded(out, topic: str) -> list[tuple[int, bytes]]:
    return [(log_ns, data) for t, _, log_ns, _, data in read_records(out / RUN_MCAP) if t == topic]


def test_replay_into_the_live_view_sends_the_recorded_poses_at_the_recorded_pace(recorded, free_port):
    from .test_mcap_live import _watch  # skips this test (only) without the websockets package

    cfg, out = recorded
    M = cfg.build_scenario().n_uav
    chans, span = scan([out / RUN_MCAP])
    assert (
        span > 3.5
        and chans["/uav0/pose"] == "foxglove.PoseInFrame"
        and chans[keys.state(cfg.swarm, 0)] is None
    )
    live = LiveView(port=free_port())
    result = {}
    th = threading.Thread(target=lambda: result.update(r=replay([out / RUN_MCAP], 1.0, live=live, wait_s=20)))
    try:
        th.start()
        topics = [f"/uav{i}/pose" for i in range(M)] + ["/formation", keys.state(cfg.swarm, 0)]
        adv, got = asyncio.run(_watch(f"ws://127.0.0.1:{live.port}", topics, span + 4.0))
        th.join(30)
    finally:
        live.close()
    assert not th.is_alive()
    r = result["r"]
    assert set(topics) <= set(adv)
    for t in topics:
        want = _recorded(out, t)
        print(f"\n{t}: {len(got[t])} received, {len(want)} recorded")
        assert len(want) > 20 and got[t] == want  # every message, its bytes and its log time
    first = unpack(got[keys.state(cfg.swarm, 0)][0][1], DroneState)
    assert first.uav == 0 and got["/uav0/pose"][0][0] == round(first.t * 1e9)
    assert r.live["/uav0/pose"] == len(got["/uav0/pose"]) and r.bus == {}
    print(f"speed 1: {r.log_span_s:.2f} s of log time in {r.wall_s:.2f} s")
    assert r.log_span_s == pytest.approx(span) and span <= r.wall_s <= 1.1 * span + 0.3


def test_replay_onto_the_bus_at_10x_delivers_every_wire_message(recorded, free_port):
    cfg, out = recorded
    counts: dict[str, int] = {}
    for topic, schema, *_ in read_records(out / RUN_MCAP):
        if schema is None:
            counts[topic] = counts.get(topic, 0) + 1
    assert {keys.state(cfg.swarm, 0), keys.plan(cfg.swarm, 2), keys.control(cfg.swarm)} <= set(counts)
    _, span = scan([out / RUN_MCAP])
    port = free_port()
    with Bus(loopback_config(port)) as bus:
        sub = bus.raw_subscriber("**", capacity=1_000_000)
        proc = subprocess.Popen(
            [sys.executable, "-m", "swarmrt.cli", "replay", str(out), "--bus", "--speed", "10", "--quiet",
             "--connect", f"tcp/127.0.0.1:{port}", "--wait-client", "20"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            stdout, stderr = proc.communicate(timeout=90)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert proc.returncode == 0, stderr
        time.sleep(0.5)  # the last samples on their way
        got: dict[str, int] = {}
        while (s := sub.try_recv()) is not None:
            got[str(s.key_expr)] = got.get(str(s.key_expr), 0) + 1
        sub.undeclare()
    print(f"\n{stdout.strip()}\nreceived {sum(got.values())} of {sum(counts.values())} on {len(got)} keys")
    assert got == counts  # per key: exactly the recorded messages
    m = re.search(r"([\d.]+) s of log time in ([\d.]+) s", stdout)
    assert m and float(m.group(1)) == pytest.approx(span, abs=0.05)
    wall = float(m.group(2))
    assert 0.09 * span <= wall <= 0.1 * span + 0.4, f"{wall} s for {span} s at 10x"


def test_a_supervisor_fed_by_a_bus_replay_records_the_run_again(recorded, free_port, tmp_path):
    """A fresh supervisor (its own process, no sim, no agents) sees the run from the replayed wire messages
    alone: its ticks.csv has the recorded poses of every tick, and it ends on the replayed sim's done."""
    cfg, out = recorded
    port, again = free_port(), tmp_path / "again"
    env = {k: v for k, v in os.environ.items() if k != "SWARMRT_SIM_PID"}
    sup = subprocess.Popen(
        [sys.executable, "-m", "swarmrt.run.supervisor", "--config", str(out / "config.yaml"),
         "--listen", f"tcp/127.0.0.1:{port}", "--out", str(again)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        r = subprocess.run(
            [sys.executable, "-m", "swarmrt.cli", "replay", str(out), "--bus", "--speed", "4", "--quiet",
             "--connect", f"tcp/127.0.0.1:{port}", "--wait-client", "30"],
            capture_output=True, text=True, timeout=90,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
        _, err = sup.communicate(timeout=60)
    finally:
        if sup.poll() is None:
            sup.kill()
            sup.wait()
    print(f"\n{r.stdout.strip()}\nsupervisor exit {sup.returncode}: {err.strip().splitlines()[-1:]}")
    want, got = read_ticks_csv(out / TICKS_CSV), read_ticks_csv(again / TICKS_CSV)
    assert got.t.size == want.t.size > 50
    np.testing.assert_array_equal(got.t, want.t)
    np.testing.assert_allclose(got.pos, want.pos, rtol=0, atol=1e-12)


def test_replay_of_a_truncated_recording_plays_its_whole_chunks(recorded, free_port, tmp_path):
    """A killed supervisor's file (no summary, cut mid-chunk) replays up to its last whole chunk."""
    cfg, out = recorded
    cut = tmp_path / "cut.mcap"
    data = (out / RUN_MCAP).read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    want: dict[str, int] = {}
    for topic, schema, *_ in read_records(cut):
        if schema is None:
            want[topic] = want.get(topic, 0) + 1
    full = sum(1 for _, schema, *_ in read_records(out / RUN_MCAP) if schema is None)
    assert 0 < sum(want.values()) < full
    with pytest.raises(ValueError, match="speed"):
        replay([cut], speed=0.0)
    p1, p2 = free_port(), free_port()
    with Bus(loopback_config(p1)) as sub_bus, Bus(loopback_config(p2, [p1])) as pub_bus:
        sub = sub_bus.raw_subscriber("**", capacity=1_000_000)
        r = replay([cut], speed=20.0, bus=pub_bus, wait_s=20)
        time.sleep(0.5)
        got: dict[str, int] = {}
        while (s := sub.try_recv()) is not None:
            got[str(s.key_expr)] = got.get(str(s.key_expr), 0) + 1
        sub.undeclare()
    assert r.bus == want and got == want and r.live == {}
