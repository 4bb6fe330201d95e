"""Learned residual models in the real agent processes (DM-NMPC and friends), and the preflight fallback."""

from __future__ import annotations

import json

import numpy as np
import pytest

from swarmrt.config import ConfigError, load_config
from swarmrt.run.inprocess import run_inprocess
from swarmrt.run.launch import preflight_residuals
from swarmrt.run.runlog import read_ticks_csv

pytestmark = pytest.mark.integration
pytest.importorskip("torch")


def test_dm_nmpc_over_zenoh_equals_in_process_and_reports_the_model(launch):
    launcher, cfg, out = launch("duration_s=3.0", "agent.residual=diffusion")
    assert launcher.wait() == 0
    m = json.loads((out / "metrics.json").read_text())
    for u in m["per_uav"].values():
        assert u["torch_loaded"] and u["residual"]["model"] == "diffusion"
        assert u["residual"]["failures"] == 0 and u["residual"]["ms"]["median"] > 0
    # the diffusion sampler is seeded per agent, so lockstep over zenoh reproduces the in-process run
    rec = run_inprocess(cfg)
    np.testing.assert_allclose(read_ticks_csv(out / "ticks.csv").pos, rec.pos, atol=1e-7, rtol=0)


def test_preflight_falls_back_or_names_the_key(tmp_path):
    missing = str(tmp_path / "none.pt")
    cfg = load_config(None, ["agent.residual=gp", f"agent.residual_ckpt={missing}"])
    with pytest.raises(ConfigError, match="agent.residual_ckpt"):
        preflight_residuals(cfg)
    cfg = load_config(None, ["agent.residual=gp", f"agent.residual_ckpt={missing}", "agent.residual_fallback=true",
                             "agent.residual_per_uav={1: {model: dnn}}"])  # fmt: skip
    fixed = preflight_residuals(cfg)
    assert fixed.residual_for(0).model == "zero" and fixed.residual_for(2).model == "zero"
    assert fixed.residual_for(1).model == "dnn"  # its shipped checkpoint exists
