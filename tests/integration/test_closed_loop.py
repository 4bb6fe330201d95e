"""sim + 3 agents + supervisor as separate OS processes over zenoh (lockstep), against the acceptance
criteria, and lockstep-over-zenoh == in-process runner."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from swarmrt.run.inprocess import run_inprocess
from swarmrt.run.runlog import read_ticks_csv

pytestmark = pytest.mark.integration


def test_faulty_links_formation_holds_and_processes_are_separate(launch):
    launcher, cfg, out = launch("links.default.loss=0.2", "links.default.delay_ms=100")
    assert launcher.wait() == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["formation_rmse_m"] <= 0.10
    assert m["min_separation_m"] >= m["d_min_m"]
    # separate OS processes: distinct pids, none of them this test, and exactly the launcher's children
    pids = [p["pid"] for p in m["processes"]]
    assert sorted(p["role"] for p in m["processes"]) == ["agent"] * 3 + ["sim", "supervisor"]
    assert len(set(pids)) == 5 and os.getpid() not in pids
    assert set(pids) == {c.proc.pid for c in launcher.children}
    # injected loss shows in the link counters (binomial: 20 % of ~120 plans per link)
    for name, lk in m["links"].items():
        assert lk["lost_real"] == 0, name
        assert 0.08 <= lk["dropped_injected"] / lk["received"] <= 0.35, name
        assert lk["latency_ms"]["median"] == pytest.approx(100.0, abs=1e-6)
        # the transport's own latency, measured on every plan (loopback: about a millisecond, far below the
        # emulated 100 ms): raw on one host's one clock; the supervisor's correction by the measured offsets is
        # there and, on one host, within its stated error bound of zero
        real = lk["real_latency_ms"]
        assert 0.0 < real["raw_median"] < 20.0 and real["raw_median"] <= real["raw_p99"] < 100.0, (name, real)
        assert (
            real["clock_corrected"] and abs(real["clock_correction_ms"]) <= real["clock_error_ms"] + 0.05
        ), real
        assert lk["real_loss_frac"] == 0.0, name
    assert all(not u["torch_loaded"] for u in m["per_uav"].values())  # cv + zero: no torch in agents
    assert m["decode_errors"] == 0 and m["sim_time_s"] == pytest.approx(cfg.duration_s)
    for name in ("ticks.csv", "trajectories_3d.png", "distances.png", "tracking.png"):
        assert (out / name).stat().st_size > 0
    # wall time beside sim time: the supervisor's wall clock per tick, in order, spanning the run
    wall = read_ticks_csv(out / "ticks.csv").extra["wall_unix"]
    assert np.all(np.isfinite(wall)) and np.all(np.diff(wall) >= 0), wall
    wc = m["wall_clock"]
    assert wc["first_unix"] == wall[0] and wc["last_unix"] == wall[-1]
    assert wc["sim_s"] == pytest.approx(cfg.duration_s, abs=cfg.nmpc.dt) and wc["wall_s"] > 0


@pytest.mark.parametrize("faults", [(), ("links.default.loss=0.15", "links.default.delay_ms=100")])
def test_lockstep_over_zenoh_equals_in_process_runner(launch, faults):
    launcher, cfg, out = launch("duration_s=4.0", *faults)
    assert launcher.wait() == 0
    ticks = read_ticks_csv(out / "ticks.csv")
    rec = run_inprocess(cfg)
    assert ticks.pos.shape == rec.pos.shape
    np.testing.assert_allclose(ticks.t, rec.t, atol=1e-12)
    np.testing.assert_allclose(ticks.pos, rec.pos, atol=1e-9, rtol=0)
