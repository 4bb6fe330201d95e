import json

import numpy as np

from swarmrt.config import load_config
from swarmrt.run.supervisor import Supervisor


def test_supervisor_writes_metrics_even_without_any_tick(tmp_path):
    sup = Supervisor(load_config(None, ["duration_s=1"]), bus=None, out_dir=tmp_path)
    sup._write(decode_errors=3, wall_s=0.5)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["decode_errors"] == 3 and m["ticks_recorded"] == 0 and m["tracking_rmse_m"] is None
    assert not (tmp_path / "distances.png").exists()


def test_supervisor_metrics_from_recorded_states(tmp_path):
    cfg = load_config(None, ["duration_s=2", "scenario.name=triangle-hover", "scenario.params.d_ref=1.5"])
    sup = Supervisor(cfg, bus=None, out_dir=tmp_path)
    t = cfg.nmpc.dt * np.arange(sup.K + 1)
    sup.t[:] = t
    sup.pos[:] = sup._ref(t) + np.array([0.0, 0.0, -0.1])  # everybody 10 cm low: formation exact
    sup._write(decode_errors=0, wall_s=1.0)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert abs(m["tracking_rmse_m"] - 0.1) < 1e-9 and m["formation_rmse_m"] < 1e-9
    assert abs(m["min_separation_m"] - 1.5) < 1e-9
    assert (tmp_path / "trajectories_3d.png").stat().st_size > 0
