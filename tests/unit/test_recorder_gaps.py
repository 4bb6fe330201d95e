"""The supervisor's recorder marks runs of missing ticks (an outage that hid every state) as ``tick_gaps``."""

from __future__ import annotations

import numpy as np

from swarmrt.config import load_config
from swarmrt.run.recorder import Recorder


def _recorded(tmp_path, missing: set[int]) -> Recorder:
    cfg = load_config(None, ["duration_s=2"])
    rec = Recorder(cfg, tmp_path)
    ref = rec.scenario.reference
    for k in range(cfg.steps + 1):
        if k in missing:
            continue
        t = k * cfg.nmpc.dt
        for uav, p in enumerate(ref.ref_all(np.array([t]))[0][0]):  # (M, 3): every UAV on its slot
            rec.add(k, uav, t, p)
        rec.advance()
    rec.advance(final=True)
    rec.close()
    return rec


def test_gaps_are_the_runs_of_missing_ticks_with_their_times(tmp_path):
    rec = _recorded(tmp_path, {3} | set(range(10, 16)))
    dt = rec.dt
    assert rec.gaps() == [[round(10 * dt, 6), round(15 * dt, 6)]]  # a single missing tick is not a gap
    assert rec.gaps(min_ticks=1) == [
        [round(3 * dt, 6), round(3 * dt, 6)],
        [round(10 * dt, 6), round(15 * dt, 6)],
    ]


def test_no_gap_in_a_complete_run_or_after_the_last_tick(tmp_path):
    assert _recorded(tmp_path / "a", set()).gaps() == []
    assert _recorded(tmp_path / "b", set(range(30, 41))).gaps() == []  # the tail is missing, not a gap
