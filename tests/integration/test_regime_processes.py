"""The second-round regime over the real processes: the sim publishes noisy, delayed states (and lags the
forces) exactly as the in-process runner does, so lockstep over zenoh still equals it."""

from __future__ import annotations

import numpy as np
import pytest

from swarmrt.run.inprocess import run_inprocess
from swarmrt.run.runlog import read_ticks_csv

pytestmark = pytest.mark.integration


def test_regime2_lockstep_over_zenoh_equals_in_process_runner(launch):
    launcher, cfg, out = launch("duration_s=3.0", "sim.disturbances.preset=regime2", "agent.residual=hold")
    assert cfg.sim.disturbances.sensor.enabled and cfg.sim.disturbances.sensor.delay_ticks == 1
    assert launcher.wait() == 0
    ticks = read_ticks_csv(out / "ticks.csv")
    rec = run_inprocess(cfg)
    assert ticks.pos.shape == rec.pos.shape
    np.testing.assert_allclose(ticks.pos, rec.pos, atol=1e-9, rtol=0)
    assert np.std(np.diff(rec.vel, axis=0)) > 0  # the states are the noisy ones
