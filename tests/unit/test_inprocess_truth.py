"""The in-process runner records the true states beside what the agents were given (sensor model)."""

from __future__ import annotations

import numpy as np

from swarmrt.config import load_config
from swarmrt.run.inprocess import run_inprocess


def _cfg(*sets: str):
    return load_config("deploy/configs/local_sim.yaml", ["duration_s=1.0", *sets])


def test_truth_equals_published_without_sensor_model():
    rec = run_inprocess(_cfg())
    assert rec.true_pos.shape == rec.pos.shape
    np.testing.assert_array_equal(rec.true_pos, rec.pos)
    np.testing.assert_array_equal(rec.true_vel, rec.vel)


def test_truth_differs_from_noisy_delayed_states():
    rec = run_inprocess(_cfg("sim.disturbances.preset=regime2"))
    err = np.linalg.norm(rec.pos - rec.true_pos, axis=-1)
    assert np.all(np.isfinite(err))
    assert 0.002 < np.median(err[2:]) < 0.5  # 5 mm noise plus a 1-tick delay of a moving UAV
