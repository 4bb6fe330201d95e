"""``swarmrt bench swarm``: argument parsing, run overrides and the JSON row builder (no processes spawned)."""

from __future__ import annotations

import argparse

import pytest

from swarmrt.bench import swarm
from swarmrt.cli import build_parser
from swarmrt.config import load_config


def parse(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(["bench", "swarm", *argv])


def fake_metrics(m: int = 4, k: int = 2, pid0: int = 100) -> dict:
    """A synthetic metrics.json dict shaped like swarmrt.run.report.assemble's output."""
    per_uav, links = {}, {}
    for i in range(m):
        per_uav[str(i)] = {
            "tick_ms": {"median": 1.0 + i, "p99": 10.0 + i, "max": 20.0 + i},
            "solve_ms": {"median": 0.5 + i, "p99": 5.0 + i},
            "tick_cpu_ms": {"median": 0.8 + i, "p99": 3.0 + i},
            "deadline_misses": 0,
            "solver_failures": 0,
            "stale_neighbour_ticks": i,
            "rejected_plans": 0,
            "ticks": 100,
            "torch_loaded": False,
            "peak_rss_mb": 80.0 + 2 * i,
        }
        for j in [(i + d) % m for d in range(1, k + 1)]:
            links[f"{j}->{i}"] = {"sent": 100, "received": 100}
    procs = [
        {"role": "supervisor", "id": "supervisor", "pid": pid0},
        {"role": "sim", "id": "sim", "pid": pid0 + 1},
    ]
    procs += [{"role": "agent", "id": i, "pid": pid0 + 2 + i} for i in range(m)]
    return {
        "per_uav": per_uav,
        "links": links,
        "processes": procs,
        "sim_time_s": 4.95,
        "wall_time_s": 9.9,
        "deadline_miss_rate": 0.0,
        "formation_rmse_m": 0.01,
        "min_separation_m": 1.1,
    }


def test_defaults_and_options_parse():
    a = parse()
    assert a.sizes == [3, 10, 30] and a.duration == 10.0 and a.neighbours == 6 and a.json is None
    a = parse(
        "--sizes",
        "3,10",
        "--duration",
        "5",
        "--neighbours",
        "4",
        "--json",
        "x.json",
        "--out",
        "d",
        "--set",
        "nmpc.horizon=8",
    )
    assert a.sizes == [3, 10] and a.duration == 5.0 and a.neighbours == 4
    assert str(a.json) == "x.json" and str(a.out) == "d" and a.set == ["nmpc.horizon=8"]
    assert a._module == "swarmrt.bench.swarm"


@pytest.mark.parametrize("bad", ["", "3,x", "1", "0,3"])
def test_bad_sizes_are_rejected(bad):
    with pytest.raises(SystemExit):
        parse("--sizes", bad)


def test_overrides_make_a_valid_config_with_m_uavs():
    args = parse("--sizes", "30", "--duration", "5")
    cfg = load_config(None, swarm.size_overrides(30, args))
    assert cfg.n_uav == 30 and cfg.scenario.name == "grid-hover" and cfg.clock == "lockstep"
    assert cfg.agent.max_neighbours == 6 and cfg.duration_s == 5.0
    assert cfg.sim.lockstep_timeout_s >= 5.0 and cfg.sim.startup_timeout_s >= 120.0
    assert cfg.links.default.loss == 0.0 and cfg.links.default.delay_ms == 0.0


def test_row_from_synthetic_metrics():
    obs = {"pids": {"agent": [102, 103, 104, 105], "sim": [101], "supervisor": [100]}}
    r = swarm.build_row(fake_metrics(4, 2), uavs=4, neighbours=2, observed=obs)
    assert r["uavs"] == 4 and r["neighbours"] == 2 and r["processes"] == 6
    assert r["processes_ok"], r["problems"]
    assert r["agent_tick_ms"] == {"median": 2.5, "p99": 13.0, "max": 23.0}
    assert r["agent_solve_ms"] == {"median": 2.0, "p99": 8.0}
    assert r["peak_rss_mb_per_agent"] == pytest.approx(83.0) and r["peak_rss_mb_per_agent_max"] == 86.0
    assert r["sim_over_wall"] == pytest.approx(0.5)
    assert r["agent_tick_cpu_ms"] == {"median": pytest.approx(2.3), "p99": pytest.approx(6.0)}
    assert r["stale_neighbour_ticks"] == 6 and r["ticks_per_agent"] == {"min": 100, "max": 100}


def test_row_neighbours_capped_by_swarm_size():
    r = swarm.build_row(fake_metrics(3, 2), uavs=3, neighbours=6)
    assert r["neighbours"] == 2 and r["processes_ok"]


def test_row_flags_missing_and_duplicate_processes():
    m = fake_metrics(4, 2)
    m["processes"] = m["processes"][:-1]
    r = swarm.build_row(m, uavs=4, neighbours=2)
    assert not r["processes_ok"] and any("3 agent processes" in p for p in r["problems"])
    m = fake_metrics(4, 2)
    m["processes"][-1]["pid"] = m["processes"][-2]["pid"]
    r = swarm.build_row(m, uavs=4, neighbours=2)
    assert not r["processes_ok"] and any("distinct" in p for p in r["problems"])
    r = swarm.build_row(fake_metrics(4, 2), uavs=4, neighbours=2, observed={"pids": {"sim": [999]}})
    assert not r["processes_ok"] and any("launched" in p for p in r["problems"])
    r = swarm.build_row(fake_metrics(4, 1), uavs=4, neighbours=2)
    assert not r["processes_ok"] and any("plan links" in p for p in r["problems"])


def test_compare_ratio_and_line():
    rows = [swarm.build_row(fake_metrics(10, 6), 10, 6), swarm.build_row(fake_metrics(30, 6), 30, 6)]
    c = swarm.compare(rows)
    assert c["small"] == 10 and c["large"] == 30 and c["neighbours"] == [6, 6]
    assert c["tick_median_ratio"] == pytest.approx(15.5 / 5.5)
    assert c["tick_cpu_median_ratio"] == pytest.approx(15.3 / 5.3)
    assert "M=30 / M=10" in swarm.compare_line(c)
    assert swarm.compare(rows[:1]) is None and "not both" in swarm.compare_line(None)
    assert swarm.compare([rows[0], swarm.failed_row(30, 6, "boom")]) is None


def test_controller_baseline_measures_the_bare_step_in_process():
    from swarmrt.bench.swarm import controller_baseline
    from swarmrt.config import load_config

    cfg = load_config(None, ["duration_s=1.5", "scenario.name=grid-hover", "scenario.params.n_uav=3"])
    out = controller_baseline(cfg, skip_s=0.5, cold_steps=4)
    step, tick = out["controller_step_cpu_ms"], out["inprocess_tick_cpu_ms"]
    assert step["n"] == tick["n"] == 3 * 20  # every agent, every tick after 0.5 s
    assert 0.0 < step["median"] < tick["median"]  # the step is part of the tick
    assert out["controller_step_cpu_ms_cold"]["n"] == 3 * 4
