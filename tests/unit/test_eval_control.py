"""``swarmrt eval control|formation|horizon|noise``: real closed-loop runs, JSON in the documented form.

Only the nominal DNMPC and the torch-free ``hold`` reference fly here (short runs, one process); the learned
models' own tests live beside them.
"""

import json

import pytest

from swarmrt.cli import main


def _run(tmp_path, *argv):
    out = tmp_path / "r.json"
    rc = main([*argv, "--jobs", "1", "--json", str(out)])
    assert rc == 0
    assert out.with_suffix(".png").stat().st_size > 1000
    return json.loads(out.read_text())


def test_eval_control_rows_and_residual_effect(tmp_path):
    res = _run(tmp_path, "eval", "control", "--methods", "dnmpc,hold", "--scenarios", "U", "--seeds", "2",
               "--duration", "5")  # fmt: skip
    rows = {r["method"]: r for r in res["rows"]}
    assert set(rows) == {"dnmpc", "hold"} and all(r["scenario"] == "U" for r in rows.values())
    for r in rows.values():
        for key in ("force_err_n", "tracking_err_m"):
            assert set(r[key]) >= {"mean", "std"} and r[key]["n"] == 2 and r[key]["std"] >= 0
    # compensating the observed residual must cut the steady tracking offset the nominal model leaves
    assert rows["hold"]["tracking_err_m"]["mean"] < 0.5 * rows["dnmpc"]["tracking_err_m"]["mean"]
    assert rows["hold"]["force_err_n"]["mean"] < rows["dnmpc"]["force_err_n"]["mean"]
    assert len(res["trials"]) == 4 and {t["seed"] for t in res["trials"]} == {0, 1}


def test_eval_formation_four_settings(tmp_path):
    res = _run(tmp_path, "eval", "formation", "--methods", "dnmpc", "--seeds", "1", "--duration", "3")
    settings = {(r["d_ref_m"], r["v_mps"]) for r in res["rows"]}
    assert settings == {(1.2, 8.0), (1.2, 10.0), (0.8, 8.0), (0.8, 10.0)}
    assert all(0 <= r["formation_rmse_m"]["mean"] < 0.3 for r in res["rows"])


def test_eval_horizon_and_noise(tmp_path):
    res = _run(tmp_path, "eval", "horizon", "--methods", "dnmpc,hold", "--horizons", "8,16", "--seeds", "1",
               "--duration", "3")  # fmt: skip
    assert {(r["method"], r["horizon"]) for r in res["rows"]} == {
        (m, n) for m in ("dnmpc", "hold") for n in (8, 16)
    }
    assert all(r["solve_ms_median"]["mean"] > 0 for r in res["rows"])
    res = _run(tmp_path, "eval", "noise", "--methods", "dnmpc", "--seeds", "1", "--duration", "4",
               "--work", str(tmp_path / "w"))  # fmt: skip
    assert {r["noise"] for r in res["rows"]} == {"gaussian", "cauchy"}
    assert all(r["peak_err_m"]["mean"] > 0 for r in res["rows"])  # the jittered start must converge


def test_bad_method_and_missing_checkpoint_are_named(tmp_path):
    with pytest.raises(SystemExit, match="unknown method 'nope'"):
        main(["eval", "control", "--methods", "nope", "--seeds", "1"])
    with pytest.raises(SystemExit, match="swarmrt train residual --model gp"):
        main(["eval", "control", "--methods", "gp", "--ckpt-dir", str(tmp_path), "--seeds", "1"])
