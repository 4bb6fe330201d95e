"""``swarmrt eval control|formation``, second round: the new scenarios in the regime2 preset, the JSON keys of
issue 14 (paired_vs, separation_violations, training_seed), scoring on the true positions."""

import json

import numpy as np
import pytest

from swarmrt.cli import main
from swarmrt.evaluation.common import Case, run_case, training_seed
from swarmrt.evaluation.control import scenario_tree


def _run(tmp_path, *argv):
    out = tmp_path / "r.json"
    assert main([*argv, "--jobs", "1", "--json", str(out)]) == 0
    return json.loads(out.read_text())


def test_downwash_cross_regime2_writes_the_paired_keys(tmp_path):
    part = tmp_path / "p.jsonl"
    res = _run(tmp_path, "eval", "control", "--methods", "dnmpc,hold", "--scenarios", "downwash-cross",
               "--regime", "regime2", "--seeds", "2", "--duration", "3", "--partial", str(part))  # fmt: skip
    rows = {r["method"]: r for r in res["rows"]}
    assert set(rows) == {"dnmpc", "hold"}
    for m, r in rows.items():
        other = "hold" if m == "dnmpc" else "dnmpc"
        assert r["scenario"] == "downwash-cross" and r["regime"] == "regime2"
        assert r["tracking_err_m"]["n"] == 2 and r["training_seed"] is None
        assert set(r["separation_violations"]) >= {"mean", "std", "n"}
        assert r["z_pass_err_m"]["mean"] > 0 and r["force_err_horizon_n"]["mean"] > 0
        pv = r["paired_vs"][other]
        assert set(pv) == {"mean_diff", "ci95", "wins", "trials"} and pv["trials"] == 2
        assert 0 <= pv["wins"] <= 2 and pv["ci95"][0] <= pv["mean_diff"] <= pv["ci95"][1]
        assert set(r["paired_vs_by_metric"]) >= {"tracking_err_m", "z_pass_err_m", "separation_violations"}
    # the two directions are the same differences with opposite sign
    a, b = rows["hold"]["paired_vs"]["dnmpc"], rows["dnmpc"]["paired_vs"]["hold"]
    assert a["mean_diff"] == pytest.approx(-b["mean_diff"]) and a["wins"] + b["wins"] <= 2
    trials = res["trials"]
    assert len({t["pairing_key"] for t in trials if t["seed"] == 0}) == 1  # paired by design
    assert len({t["pairing_key"] for t in trials}) == 2  # and the seeds differ
    assert all(t["pass_ticks"] > 0 for t in trials)
    # the partial file has every trial; the rows rebuilt from it are the JSON's
    from swarmrt.evaluation.paired_merge import merge

    assert len(part.read_text().splitlines()) == 4
    again = {r["method"]: r for r in merge([str(part)], [])["rows"]}
    for m, r in rows.items():
        assert again[m]["tracking_err_m"] == r["tracking_err_m"] and again[m]["paired_vs"] == r["paired_vs"]


def test_scoring_uses_the_true_positions():
    from swarmrt.config import RunConfig
    from swarmrt.dataset.paper import _merge
    from swarmrt.run.inprocess import run_inprocess

    tree = _merge(scenario_tree("stack-tight", 1000, 3.0, "regime2"), {"agent": {"residual": "hold"}})
    out = run_case(Case({"method": "hold"}, tree))
    rec = run_inprocess(RunConfig.model_validate(tree))  # lockstep in-process: the same run again
    k0 = 40
    true = np.sqrt(np.mean(np.sum((rec.true_pos[k0:] - rec.ref[k0:]) ** 2, axis=-1)))
    est = np.sqrt(np.mean(np.sum((rec.pos[k0:] - rec.ref[k0:]) ** 2, axis=-1)))
    assert abs(true - est) > 1e-4  # the sensor model is on: estimate and truth differ
    assert out["tracking_err_m"] == pytest.approx(true, rel=1e-9)
    assert out["d_min_m"] == 0.5 and out["separation_violations"] >= 0
    # the whole forecast: row 0 is delta_hat, rows past the model's 8 are its last row held to N = 16
    assert rec.forecast.shape[2] == 16 and np.array_equal(rec.forecast[:, :, 0], rec.delta_hat)
    assert np.abs(rec.forecast[k0:, :, 7]).max() > 0
    assert np.array_equal(rec.forecast[:, :, 8:], np.repeat(rec.forecast[:, :, 7:8], 8, axis=2))


def test_training_seed_and_bad_names():
    assert training_seed("hold", None) is None
    assert training_seed("dm", None) == 0  # the shipped checkpoint's config
    with pytest.raises(SystemExit, match="downwash-cross"):
        main(["eval", "control", "--methods", "hold", "--scenarios", "nope", "--seeds", "1"])
    with pytest.raises(SystemExit, match="--regime 'nope'"):
        main(["eval", "control", "--methods", "hold", "--regime", "nope", "--seeds", "1"])


def test_formation_rows_have_paired_vs(tmp_path):
    res = _run(tmp_path, "eval", "formation", "--methods", "dnmpc,hold", "--seeds", "2", "--duration", "2.5")
    assert len(res["rows"]) == 8
    for r in res["rows"]:
        other = "hold" if r["method"] == "dnmpc" else "dnmpc"
        assert r["paired_vs"][other]["trials"] == 2 and r["paired_metric"] == "formation_rmse_m"
        assert "separation_violations" in r and r["training_seed"] is None
