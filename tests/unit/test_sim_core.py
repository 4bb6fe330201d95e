"""``Simulator``: command ages, the position-hold failsafe (both clock modes), vehicle limits, absurd commands."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from agents.drone import DroneAgent
from agents.sim_vehicle import command_for, vehicle_state
from bus_schemas import Command, Header, SimReport, keys, pack, unpack
from sim.core import Simulator
from sim.limits import clamp_force
from sim.server import sim_reports
from swarmrt.config import load_config
from swarmrt.run.inprocess import run_inprocess
from swarmrt.run.report import assemble, formation_metrics

# the demo's flight (deploy/configs/local_sim.yaml): 3 UAVs, 2 m/s on a 6 m circle, moderate disturbances
DEMO = ["scenario.params.d_ref=1.5", "scenario.params.speed=2.0", "scenario.params.radius=6.0"]


def _cmd(uav: int, k: int, force, dt: float = 0.05) -> Command:
    return Command(
        header=Header(src=f"uav{uav}", seq=k, stamp=k * dt), uav=uav, k=k, t=k * dt, force=force, status="ok",
        solve_ms=0.0,
    )  # fmt: skip


def _fly(cfg, ticks: int, silent, lost=lambda k: ()):
    """Real agents in-process (as ``run_inprocess``); agent i skips tick k (no command, no plan) when
    ``silent(i, k)``. Returns the sim and the true positions (ticks + 1, M, 3) at ticks 0..ticks."""
    sim = Simulator(cfg)
    agents = [DroneAgent(i, cfg, sim.scenario) for i in range(sim.n_uav)]
    traj = [sim.world.state[:, :3].copy()]
    for k in range(ticks):
        states, cmds = sim.states(), {}
        for i, a in enumerate(agents):
            if silent(i, k):
                continue
            out = a.tick(vehicle_state(states[i]))
            cmds[i] = command_for(out.setpoint, i, a.src)
            if out.plan is not None:
                for b in agents:
                    if i in b.neighbours:
                        b.inbox.put(out.plan)
        sim.step(cmds, lost(k))
        traj.append(sim.world.state[:, :3].copy())
    return sim, np.array(traj)


def _ticks(s: float, dt: float = 0.05) -> int:
    return int(round(s / dt))


def test_sim_holds_a_missing_command_then_engages_the_position_hold(failsafe_sim):
    sim, push = failsafe_sim
    sim.step({i: push(0, i) for i in range(3)})
    sim.step({1: push(1, 1), 2: push(1, 2)})  # UAV 0 silent: its last force is held ...
    assert sim.u[0, 0] == 3.0 and sim.held == 1 and sim.command_age(0) == 2  # at tick 2 now
    for k in range(2, 5):
        sim.step({1: push(k, 1), 2: push(k, 2)})
    assert sim.in_failsafe.tolist() == [True, False, False]  # ... then the flight controller holds it
    assert sim.u[0, 0] != 3.0 and sim.failsafe_ticks >= 1
    r = sim.report()[0]
    assert r.failsafe_entries == 1 and r.failsafe_releases == 0 and r.failsafe_time_s > 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_uav_whose_agent_stops_commanding_holds_within_half_a_metre(seed):
    """Moderate disturbances (5 % heavier, wind, drag, force noise), the demo's 2 m/s circle: UAV 0's agent
    stops at t = 3 s. 0.5 s later the failsafe holds it: measured worst drift from the entry point over the
    next 20 s 0.216 / 0.231 / 0.221 m (seeds 0 / 1 / 2), back to within 1 cm. The sim's old failsafe, an
    open-loop hover with the nominal mass, drifted 48 / 55 / 61 m in the same 20 s, sinking 48 / 54 / 59 m."""
    cfg = load_config(None, [*DEMO, f"seed={seed}"])
    stop, thr = _ticks(3.0), _ticks(cfg.sim.failsafe_after_s)
    sim, traj = _fly(cfg, stop + thr + 1 + _ticks(20.0), lambda i, k: i == 0 and k >= stop)
    entry = stop + thr  # the failsafe engages on this tick, at the position of its start
    assert sim.in_failsafe.tolist() == [True, False, False]
    drift = np.linalg.norm(traj[entry:, 0] - traj[entry, 0], axis=1)
    assert drift.max() < 0.5 and drift[-20:].max() < 0.05
    r = sim.report()[0]
    assert r.failsafe_entries == 1 and r.held == thr
    assert r.failsafe_time_s == pytest.approx(20.05)
    assert r.failsafe_worst_drift_m == pytest.approx(drift.max())
    assert all(s.failsafe_entries == 0 for s in sim.report()[1:])


def test_uav_never_commanded_holds_within_half_a_metre():
    """UAV 0 never gets a command (its agent never came up): 0.5 s of nominal hover from its start state
    (2 m/s along the circle), then the hold. Measured: worst drift from the entry point 0.209 m over 20 s
    (seed 0); the old open-loop failsafe drifted 56 m, sinking 52 m."""
    cfg = load_config(None, DEMO)
    thr = _ticks(cfg.sim.failsafe_after_s)
    sim, traj = _fly(cfg, thr + 1 + _ticks(20.0), lambda i, k: i == 0)
    drift = np.linalg.norm(traj[thr:, 0] - traj[thr, 0], axis=1)
    assert drift.max() < 0.5 and sim.report()[0].failsafe_entries == 1


def test_lost_agent_engages_the_failsafe_at_once():
    """With the agent known gone (liveliness, passed as ``lost``) the hold starts on the first missing tick:
    the UAV stays within 0.5 m of where it was at its last command (measured 0.21 m from 2 m/s)."""
    cfg = load_config(None, DEMO)
    stop = _ticks(3.0)
    sim, traj = _fly(
        cfg, stop + _ticks(10.0), lambda i, k: i == 0 and k >= stop, lost=lambda k: {0} if k >= stop else ()
    )
    drift = np.linalg.norm(traj[stop:, 0] - traj[stop, 0], axis=1)
    assert drift.max() < 0.5
    assert sim.report()[0].held == 0 and sim.report()[0].failsafe_entries == 1
    cfg = load_config(None, [*DEMO, "sim.failsafe_on_agent_loss=false"])  # off: after failsafe_after_s
    sim, _ = _fly(cfg, stop + 3, lambda i, k: i == 0 and k >= stop, lost=lambda k: {0} if k >= stop else ())
    assert not sim.in_failsafe[0] and sim.report()[0].held == 3


def test_realtime_newest_command_ages_out_and_a_fresh_one_releases(failsafe_sim, caplog):
    """Realtime hands the sim the newest command of each UAV every tick, also when it is old: the sim ages it
    by its own tick, so a dead agent's last command is not applied forever."""
    sim, push = failsafe_sim
    latest = {i: push(0, i) for i in range(3)}
    with caplog.at_level(logging.INFO, logger="sim.core"):
        for _ in range(10):
            sim.step(latest)
        assert sim.in_failsafe.all() and sim.command_age(0) == 10
        assert sim.report()[0].failsafe_entries == 1 and sim.held == 3 * 2
        late = {i: push(sim.k - 3, i) for i in range(3)}  # newer but already 3 ticks old (> 2): no use
        sim.step(late)
        assert sim.in_failsafe.all()
        sim.step({i: push(sim.k - 1, i) for i in range(3)})  # one tick late: fresh enough, releases
    assert not sim.in_failsafe.any()
    r = sim.report()[0]
    assert (r.failsafe_entries, r.failsafe_releases) == (1, 1) and r.failsafe_time_s == pytest.approx(0.4)
    released = [m for m in caplog.messages if "failsafe released" in m]
    assert len(released) == 3 and "uav0: commands back at tick 11 after 10 missing ticks" in released[0]


def test_bad_commands_are_rejected_counted_and_treated_as_missing(failsafe_sim, caplog):
    sim, push = failsafe_sim
    nan = Command.model_construct(**{**push(0, 1).__dict__, "force": (float("nan"), 0.0, 9.81)})
    inf = Command.model_construct(**{**push(0, 2).__dict__, "force": (0.0, float("inf"), 9.81)})
    with caplog.at_level(logging.WARNING, logger="sim.core"):
        sim.step({0: push(5, 0), 1: nan, 2: inf})  # a tick from the future, non-finite forces
        sim.step({0: push(1, 1), 1: push(1, 1), 2: "junk"})  # another UAV's command, not a command
    assert sim.rejected == 5 and [r.rejected for r in sim.report()] == [2, 1, 2]
    assert sum("command rejected" in m for m in caplog.messages) == 3  # the first per UAV only
    assert np.all(np.isfinite(sim.world.state)) and sim.held == 3 + 2  # all at tick 0, UAVs 0 and 2 at tick 1
    np.testing.assert_array_equal(sim.u[[0, 2]], [sim.hover, sim.hover])


ABSURD = [(1e308, 1e308, 1e308), (-1e308, 0.0, 0.0), (0.0, 0.0, -1e6), (1e6, -1e6, 1.0), (-50.0, 30.0, 9.81)]


@pytest.mark.parametrize("force", ABSURD, ids=[str(f) for f in ABSURD])
def test_absurd_commands_are_clamped_and_never_break_the_simulator(force, caplog):
    """Schema-valid absurd forces (1 s of them, every UAV), then silence: every force the world gets is finite
    and within the limits, the state stays finite and bounded, and the failsafe brings every UAV back to rest
    at its hold point (the worst, 1 s at full thrust straight up, coasts ~40 m above it and flies back at
    v_max)."""
    cfg = load_config(None, DEMO)
    sim = Simulator(cfg)
    p0 = sim.world.state[:, :3].copy()
    with caplog.at_level(logging.WARNING, logger="sim.core"):
        for k in range(_ticks(1.0)):
            sim.step({i: _cmd(i, k, force) for i in range(3)})
            assert np.all(np.isfinite(sim.world.state))
            np.testing.assert_array_equal(clamp_force(sim.u, sim.limits), sim.u)
        for _ in range(_ticks(45.0)):
            sim.step({})
            assert np.all(np.isfinite(sim.world.state))
    assert sim.clamped == 3 * _ticks(1.0) and [r.clamped for r in sim.report()] == [_ticks(1.0)] * 3
    assert sum("clamped to the vehicle limits" in m for m in caplog.messages) == 3  # first per UAV
    x = sim.world.state
    r = sim.report()
    assert max(s.failsafe_worst_drift_m for s in r) < 50.0
    assert np.linalg.norm(x[:, :3] - p0, axis=1).max() < 100.0
    assert np.linalg.norm(x[:, 3:], axis=1).max() < 0.1 and sim.in_failsafe.all()
    assert np.linalg.norm(x[:, :3] - sim.hold.target, axis=1).max() < 0.1


@pytest.mark.parametrize(
    "over",
    [
        ["--config", "deploy/configs/local_sim.yaml"],
        [
            "--config",
            "deploy/configs/local_sim.yaml",
            "scenario.name=polygon-circle-swap",
            "scenario.params={}",
        ],
    ],
    ids=["local_sim", "polygon-circle-swap"],
)
def test_normal_flight_is_never_clamped(over):
    """The NMPC's forces stay inside the vehicle limits (measured: max tilt 7.2 deg in local_sim, 46.5 deg
    in polygon-circle-swap during a swap, max |u| 17.2 N; limits 60 deg, 31 N)."""
    cfg = load_config(over[1], over[2:])
    rec = run_inprocess(cfg)
    f = rec.force.reshape(-1, 3)
    assert np.array_equal(clamp_force(f, Simulator(cfg).limits), f)


def test_sim_report_parts_and_metrics_sections(failsafe_sim):
    sim, push = failsafe_sim
    for k in range(6):
        sim.step({1: push(k, 1), 2: push(k, 2)})
    parts = sim_reports(sim, pid=123, decode_errors=2)
    assert len(parts) == 1 and unpack(pack(parts[0]), SimReport) == parts[0]
    assert keys.sim_report("s") == "swarmrt/v1/s/sim/report"
    t = np.arange(3) * 0.05
    pos = np.tile(sim.world.state[:, :3], (3, 1, 1))
    form = formation_metrics(t, pos, pos, np.ones((3, 3)), 0.05)
    m = assemble(form, 0.5, {}, [], 0.3, 0.3, sim_report=parts)
    fs = m["sim"]["per_uav"]["0"]["failsafe"]
    assert fs["entries"] == 1 and fs["time_s"] == pytest.approx(0.2) and fs["worst_drift_m"] >= 0
    assert m["sim"]["failsafe_ticks"] == 4 and m["sim"]["decode_errors"] == 2 and m["sim"]["parts"] == 1
    assert m["per_uav"] == {}  # per_uav is the agents that reported; sim.per_uav has every UAV
    assert assemble(form, 0.5, {}, [], 0.3, 0.3)["sim"] is None


def test_sim_report_splits_large_swarms_into_parts():
    sim = Simulator(load_config(None, ["scenario.name=grid-hover", "scenario.params.n_uav=300"]))
    parts = sim_reports(sim, pid=1)
    assert [p.parts for p in parts] == [2, 2] and [len(p.uavs) for p in parts] == [256, 44]
    assert [u.uav for p in parts for u in p.uavs] == list(range(300))
    assert all(len(pack(p)) < 64 * 1024 for p in parts)
