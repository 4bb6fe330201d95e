"""Verdicts of metrics.json (swarmrt.run.report.verdict / gaps) and the exit codes they give."""

from __future__ import annotations

import json

import pytest

from swarmrt.run.launch import exit_code
from swarmrt.run.report import EXIT_CODES, gaps, verdict

KW = dict(d_min=0.5, degraded_rmse_m=0.10, n_uav=3, expected_ticks=100)


def metrics(**over) -> dict:
    m = {
        "status": "complete",
        "ticks_recorded": 100,
        "per_uav": {"0": {}, "1": {}, "2": {}},
        "min_separation_m": 1.2,
        "min_separation_pair": [0, 2],
        "min_separation_t_s": 3.25,
        "formation_rmse_m": 0.02,
    }
    m.update(over)
    return m


def test_ok_and_degraded():
    assert verdict(metrics(), **KW)[0] == "ok"
    v, why = verdict(metrics(formation_rmse_m=0.12), **KW)
    assert v == "degraded" and "0.120 m is above 0.1 m" in why
    assert verdict(metrics(formation_rmse_m=0.12), **{**KW, "degraded_rmse_m": 0.2})[0] == "ok"


def test_safety_violation_names_the_pair_and_wins_over_incomplete():
    v, why = verdict(metrics(min_separation_m=0.35), **KW)
    assert (
        v == "safety_violation"
        and why == "min separation 0.350 m is below d_min 0.5 m (UAVs 0-2 at t=3.25 s)"
    )
    v, why = verdict(metrics(min_separation_m=0.35, status="aborted"), **KW)
    assert v == "safety_violation" and "also incomplete: the run was aborted" in why


@pytest.mark.parametrize(
    "over,words",
    [
        ({"status": "aborted"}, "aborted before its end"),
        ({"status": "running"}, "still going"),
        ({"ticks_recorded": 60}, "40 of 100 ticks missing"),
        ({"per_uav": {"0": {}}}, "no final report from UAV(s) 1, 2"),
    ],
)
def test_incomplete(over, words):
    v, why = verdict(metrics(**over), **KW)
    assert v == "incomplete" and words in why and "\n" not in why
    assert gaps(metrics(**over), n_uav=3, expected_ticks=100)


def test_short_run_without_formation_rmse_is_ok_and_says_why():
    v, why = verdict(metrics(formation_rmse_m=None), **KW)
    assert v == "ok" and "not computed" in why


@pytest.mark.parametrize("v,rc", [("ok", 0), ("degraded", 0), ("safety_violation", 3), ("incomplete", 4)])
def test_exit_code_from_the_verdict(tmp_path, capsys, v, rc):
    m = metrics(verdict=v, verdict_reason="because", d_min_m=0.5, links={}, deadline_miss_rate=0.0,
                wall_time_s=1.0, tracking_rmse_m=None)  # fmt: skip
    (tmp_path / "metrics.json").write_text(json.dumps(m))
    assert exit_code(0, tmp_path) == rc == EXIT_CODES[v]
    out = capsys.readouterr()
    assert f"verdict {v}: because" in out.out + out.err
    assert "tracking RMSE n/a" in out.out  # a null metric does not crash the summary
    assert exit_code(1, tmp_path) == 1  # a crashed child stays 1
    assert exit_code(4, tmp_path / "none") == 4  # no metrics.json: incomplete
