"""``swarmrt bench nmpc``: the JSON contract and that every row is an ordinary run config (a few ticks only)."""

from __future__ import annotations

import argparse

import pytest

from swarmrt.bench import nmpc
from swarmrt.cli import build_parser
from swarmrt.config import load_config

ROW_KEYS = {
    "N", "neighbours", "uavs", "solver", "steps", "solve_ms", "tracking_rmse_m", "formation_rmse_m",
    "min_separation_m", "d_min_m", "failures", "fallback_ticks", "speedup_vs_baseline",
    "tracking_rmse_vs_converged", "tick_ms", "tick_cpu_ms", "overrides",
}  # fmt: skip
SUMMARY_KEYS = {"min", "median", "p90", "p99", "max"}


def parse(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(["bench", "nmpc", *argv])


def test_main_run_rows_go_through_the_agent_path_with_all_neighbours():
    out = nmpc.run_main(parse("--steps", "24", "--solvers", "rti,ipopt"))  # 1.2 s: the RMSE skips 1 s
    assert set(out) == {"benchmark", "protocol", "machine", "configs"} and out["benchmark"] == "nmpc"
    assert "measured" in out["protocol"].lower() and "Horizon sweep" not in out["protocol"]
    rows = out["configs"]
    assert [(r["N"], r["uavs"], r["solver"]) for r in rows] == [
        (N, M, s) for N, M in nmpc.CONFIGS for s in ("rti", "ipopt")
    ]
    for r in rows:
        assert ROW_KEYS <= set(r)
        assert SUMMARY_KEYS <= set(r["solve_ms"]) and SUMMARY_KEYS <= set(r["tick_ms"])
        assert r["neighbours"] == r["uavs"] - 1 and r["steps"] == 24
        assert r["solve_ms"]["n"] == 24 * r["uavs"] and r["failures"] == 0
        assert r["tick_ms"]["median"] >= r["solve_ms"]["median"]
        assert r["speedup_vs_baseline"] is None  # no opti row
        if r["solver"] == "ipopt":
            assert r["tracking_rmse_vs_converged"] == pytest.approx(1.0)
        cfg = load_config(None, r["overrides"])  # reproducible with `swarmrt run --set ...`
        assert cfg.scenario.name == "polygon-circle-swap" and cfg.n_uav == r["uavs"]
        assert cfg.nmpc.horizon == r["N"] and cfg.nmpc.solver == r["solver"] and cfg.steps == 24
        assert cfg.agent.max_neighbours is None


def test_horizon_sweep_rows(monkeypatch):
    monkeypatch.setattr(nmpc, "HORIZONS", (4, 8))
    out = nmpc.run_sweep(parse("--horizon-sweep", "--duration", "0.2"))
    assert out["benchmark"] == "nmpc-horizon-sweep"
    assert [r["N"] for r in out["configs"]] == [4, 8]
    for r in out["configs"]:
        assert r["uavs"] == 3 and r["neighbours"] == 2 and r["steps"] == 4 and r["solver"] == "rti"
        assert load_config(None, r["overrides"]).scenario.name == "triangle-hover"
