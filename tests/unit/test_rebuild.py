"""``swarmrt report RUN_DIR``: metrics and plots of a partial run folder rebuilt from its ticks.csv."""

from __future__ import annotations

import json

import numpy as np

from swarmrt.cli import main
from swarmrt.config import dump_config, load_config
from swarmrt.fileio import atomic_write_json, to_jsonable
from swarmrt.run.rebuild import rebuild
from swarmrt.run.runlog import TicksAppender

OVR = ["duration_s=2", "scenario.name=triangle-hover", "scenario.params.d_ref=1.5"]


def killed_run(tmp_path, n: int, checkpoint: dict | None = None, half_line: bool = True):
    """A run folder as a killed supervisor leaves it: config.yaml, n rows of ticks.csv (+ a half line)."""
    cfg = load_config(None, OVR)
    (tmp_path / "config.yaml").write_text(dump_config(cfg))
    sc = cfg.build_scenario()
    t = cfg.nmpc.dt * np.arange(n)
    ref = sc.reference.ref_all(t)[0]
    with TicksAppender(tmp_path / "ticks.csv", sc.n_uav) as app:
        for k in range(n):
            app.append(t[k], ref[k] + np.array([0.0, 0.0, -0.1]), ref[k])
    if half_line:
        with open(tmp_path / "ticks.csv", "a") as f:
            f.write("0.95,1.0,2.0,")
    if checkpoint is not None:
        atomic_write_json(tmp_path / "metrics.json", checkpoint)
    return cfg


def test_rebuild_a_truncated_run_keeps_the_checkpoint_and_says_what_is_missing(tmp_path):
    ckpt = {
        "status": "running",
        "processes": [{"role": "supervisor", "id": "supervisor", "pid": 2**22 + 12345}],  # long gone
        "per_uav": {"0": {"deadline_misses": 0, "tracking_rmse_m": None}},
        "links": {"1->0": {"sent": 3}},
        "sim": {"failsafe": "kept as it was"},
    }
    cfg = killed_run(tmp_path, 30, ckpt)
    r = rebuild(tmp_path)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m == to_jsonable(r.metrics)
    assert m["status"] == "aborted" and m["verdict"] == "incomplete"
    assert m["ticks_recorded"] == 30 and m["ticks_expected"] == cfg.steps
    assert abs(m["tracking_rmse_m"] - 0.1) < 1e-9 and m["formation_rmse_m"] < 1e-9
    assert (
        abs(m["per_uav"]["0"]["tracking_rmse_m"] - 0.1) < 1e-9 and m["per_uav"]["0"]["deadline_misses"] == 0
    )
    assert m["links"] == ckpt["links"] and m["sim"] == ckpt["sim"]
    assert any("half-written" in n for n in r.notes)
    assert any("10 of 40 ticks missing" in x for x in r.missing)
    assert any("UAV(s) 1, 2" in x for x in r.missing)
    for name in ("trajectories_3d.png", "distances.png", "tracking.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"


def test_swarmrt_report_command(tmp_path, capsys):
    killed_run(tmp_path, 40, half_line=False)  # every tick, but no metrics.json at all
    assert main(["report", str(tmp_path), "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert "40/40 ticks" in out and "no readable metrics.json" in out
    assert "missing: no final report from UAV(s) 0, 1, 2" in out and "verdict incomplete" in out
    assert not (tmp_path / "distances.png").exists()
    assert json.loads((tmp_path / "metrics.json").read_text())["ticks_recorded"] == 40


def test_swarmrt_report_on_a_folder_without_ticks(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "no ticks.csv" in capsys.readouterr().err
