"""``swarmrt eval residual`` (swarmrt/evaluation/residual.py) on folders of control logs: known answers for
the reference methods, the JSON row contract, and errors."""

from __future__ import annotations

import json

import numpy as np

from swarmrt.dataformat import ControlLog
from swarmrt.dataset.controllog import controllog_text
from swarmrt.evaluation.residual import main


def _steady(n: int, delta: np.ndarray) -> ControlLog:
    """One vehicle at rest with a constant residual ``delta`` (3,) [N], 1 kg."""
    k = np.arange(n)
    om = np.zeros((n, 9))
    return ControlLog(
        "r", k * 0.05, k, np.zeros(n, int), om, np.tile([0, 0, 9.81], (n, 1)), np.tile(delta, (n, 1))
    )


def test_eval_residual_known_answers_and_json(tmp_path):
    rec = tmp_path / "rec"
    rec.mkdir()
    (rec / "a.csv").write_text(controllog_text(_steady(60, np.array([0.3, -0.4, 1.2]))))
    out = tmp_path / "r.json"
    rc = main(["--data", str(rec), "--methods", "dnmpc,hold,dob,l1", "--json", str(out)])
    assert rc == 0
    payload = json.loads(out.read_text())
    rows = {r["method"]: r for r in payload["rows"]}
    assert set(rows) == {"dnmpc", "hold", "dob", "l1"}
    assert all(
        r["windows"] == 60 - 40 - 8 + 1 and r["dataset"] == str(rec) for r in rows.values()
    )  # H = l1's 40
    norm = float(np.linalg.norm([0.3, -0.4, 1.2]))
    assert rows["dnmpc"]["force_rmse_n"]["first"] == rows["dnmpc"]["force_rmse_n"]["horizon"]
    assert abs(rows["dnmpc"]["force_rmse_n"]["horizon"] - norm) < 1e-12  # zero model: |Delta|
    assert rows["hold"]["force_rmse_n"]["horizon"] < 1e-12  # a constant residual is held exactly
    assert rows["dob"]["force_rmse_n"]["horizon"] < 1e-6  # the observer has converged from its warm start
    assert payload["recordings"][0]["files"][0]["delta_source"].startswith("measured")


def test_eval_residual_short_and_bad_recordings(tmp_path):
    rec = tmp_path / "rec"
    rec.mkdir()
    (rec / "short.csv").write_text(controllog_text(_steady(20, np.zeros(3))))
    out = tmp_path / "r.json"
    assert main(["--data", str(rec), "--methods", "hold,l1", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [r["windows"] for r in rows] == [0, 0] and rows[0]["force_rmse_n"]["horizon"] is None
    (rec / "bad.csv").write_text("t,id,px\n0,a,0\n")
    assert main(["--data", str(rec), "--methods", "hold"]) == 2
    assert main(["--data", str(rec), "--methods", "nope"]) == 2
