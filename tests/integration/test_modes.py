"""E-stop over the bus, and the realtime clock mode, with the real processes."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from bus_schemas import EStop, Header, keys
from swarmrt.bus import Bus, loopback_config
from swarmrt.run.launch import free_ports
from swarmrt.run.runlog import read_ticks_csv

from .test_faults import _ticks_logged, wait_for

pytestmark = pytest.mark.integration


def test_estop_latches_every_agent_into_hover(launch):
    launcher, cfg, out = launch("duration_s=60")  # long enough that the e-stop lands well before the end
    wait_for(lambda: _ticks_logged(out), 60, "the run to start")
    with Bus(loopback_config(free_ports(1)[0], [launcher.ports["supervisor"]])) as bus:
        pub = bus.publisher(keys.estop(cfg.swarm), block=True)
        assert pub.wait_matching(5.0)
        for i in range(5):  # latched and idempotent: repeat it, a new session's first put can be lost
            pub.put(EStop(header=Header(src="test", seq=i, stamp=0.0), reason="integration test"))
            time.sleep(0.05)
        assert launcher.wait() == 0
    ticks = read_ticks_csv(out / "ticks.csv")
    speed = np.linalg.norm(np.diff(ticks.pos, axis=0), axis=-1) / cfg.nmpc.dt  # (K-1, M)
    assert speed[:3].mean() > 1.5  # flying the 2 m/s circle at the start
    assert speed[-20:].max() < 0.1  # hovering at the end, while the reference kept moving
    last5 = slice(
        -int(5.0 / cfg.nmpc.dt), None
    )  # over the last 5 s: the UAVs stay put, the reference does not
    assert np.ptp(ticks.pos[last5], axis=0).max() < 0.1
    assert np.linalg.norm(ticks.ref[-1] - ticks.ref[last5][0], axis=-1).min() > 5.0


def test_realtime_clock_runs_on_the_wall_clock(launch):
    launcher, cfg, out = launch("clock=realtime", "duration_s=3", "links.default.loss=0.1")
    t0 = time.monotonic()
    assert launcher.wait() == 0
    m = json.loads((out / "metrics.json").read_text())
    assert time.monotonic() - t0 >= cfg.duration_s  # paced by the wall clock
    assert m["wall_time_s"] >= 0.9 * cfg.duration_s
    assert m["formation_rmse_m"] <= 0.10 and m["min_separation_m"] >= m["d_min_m"]
