"""Local DNMPC: solver agreement, residual compensation, collision avoidance, bad input and faults."""

import numpy as np
import pytest
from pydantic import ValidationError

from swarmrt.config import load_config
from swarmrt.dynamics import step_np
from swarmrt.neighbours import NeighbourInput
from swarmrt.nmpc import NmpcConfig, NmpcController
from swarmrt.nmpc.solvers import SolveOutput
from swarmrt.run.inprocess import run_inprocess
from swarmrt.trajectory import Trajectory4D


def hover_ref(N, z=1.0, x=0.0):
    ref = np.zeros((N + 1, 6))
    ref[:, 0], ref[:, 2] = x, z
    return ref


def test_gn_rti_iterated_matches_converged_ipopt_on_the_same_problem():
    # a problem with an active separation constraint: a neighbour sits between us and the target.
    # Repeated RTI steps at the same time warm-start from their own solution (shift 0), i.e. a full
    # Gauss-Newton SQP: its fixed point must be the converged solver's KKT point.
    cfg = dict(horizon=12, max_neighbours=2)
    fast = NmpcController(NmpcConfig(**cfg, solver="rti"))
    conv = NmpcController(NmpcConfig(**cfg, solver="ipopt"))
    x0 = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    ref = hover_ref(12, x=1.2)
    nb = [
        NeighbourInput(1, Trajectory4D.from_grid(0.0, 0.05, np.tile([0.6, 0.3, 1.0], (13, 1))), d_ref=None),
        NeighbourInput(2, Trajectory4D.from_grid(0.0, 0.05, np.tile([-1.5, 0.0, 1.0], (13, 1))), d_ref=1.5),
    ]
    b = conv.step(0.0, x0, ref, nb)
    first = fast.step(0.0, x0, ref, nb)
    for _ in range(15):
        a = fast.step(0.0, x0, ref, nb)
    assert a.ok and b.ok
    assert np.abs(first.x_plan - b.x_plan).max() > 1e-2  # one RTI step from a cold start is not converged
    np.testing.assert_allclose(a.x_plan, b.x_plan, atol=1e-4)
    np.testing.assert_allclose(a.u0, b.u0, atol=1e-3)
    assert np.linalg.norm(b.x_plan[:, :3] - [0.6, 0.3, 1.0], axis=1).min() >= 0.55 - 1e-3  # constraint held


def test_fast_solver_tracks_as_well_as_converged_in_closed_loop():
    # the agent path (measured states, broadcast plans), 3 UAVs hovering, start positions jittered by 0.2 m
    base = ["scenario.name=triangle-hover", "scenario.params.d_ref=1.5", "sim.x0_jitter=0.2", "seed=3"]
    out = {}
    for solver in ("rti", "ipopt"):
        cfg = load_config(None, [*base, f"nmpc.solver={solver}", "nmpc.horizon=10", "duration_s=4"])
        rec = run_inprocess(cfg)
        assert sum(a.ctrl.stats.failures for a in rec.agents) == 0 and np.all(rec.status == "ok")
        out[solver] = np.sqrt(np.mean(np.sum((rec.pos - rec.ref) ** 2, axis=-1)))
    assert out["ipopt"] > 0.05  # the jitter makes the start an actual transient
    assert abs(out["rti"] - out["ipopt"]) <= 0.05 * out["ipopt"]


@pytest.mark.parametrize("dt", [0.05, 0.02])
def test_zero_steady_state_error_when_delta_hat_equals_true_residual(dt):
    delta = np.array([0.6, -0.4, 1.5])  # constant true residual force [N]
    errs = {}
    for known in (True, False):
        c = NmpcController(NmpcConfig(dt=dt, horizon=16))
        x = np.array([0.2, -0.1, 1.2, 0, 0, 0.0])
        for k in range(int(6.0 / dt)):
            r = c.step(k * dt, x, hover_ref(16), (), delta[None] if known else None)
            assert r.ok
            x = step_np(c.params, x, r.u0, delta, dt)
        errs[known] = np.linalg.norm(x[:3] - [0, 0, 1.0])
        if known:  # steady hover: force is gravity + residual
            np.testing.assert_allclose(r.u0, c.params.hover_force(delta), atol=1e-6)
    assert errs[True] < 1e-6
    assert errs[False] > 1e-2  # without compensation a constant residual leaves an offset


def test_swap_keeps_minimum_separation():
    # the agent path: each UAV knows the other only through its broadcast plans
    cfg = load_config(None, [
        "scenario.name=triangle-swap", "scenario.params.d_ref=1.5", "scenario.params.t_start=0.5",
        "scenario.params.swap_duration=2.0", "nmpc.horizon=16", "nmpc.d_min=0.5", "duration_s=4", "seed=0",
    ])  # fmt: skip
    rec = run_inprocess(cfg)
    offsets = rec.agents[0].scenario.reference.offsets
    d01 = np.linalg.norm(rec.pos[:, 0] - rec.pos[:, 1], axis=-1)
    assert d01.min() >= cfg.nmpc.d_min - 0.01
    # and the swap did happen: they ended up in each other's slot
    np.testing.assert_allclose(rec.pos[-1, 0, :2], offsets[1, :2], atol=0.25)
    # without the separation constraint the reference itself would collide
    assert np.linalg.norm(rec.ref[:, 0] - rec.ref[:, 1], axis=-1).min() < 0.05


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(x0=np.array([0, 0, np.nan, 0, 0, 0.0])), "x0 contains NaN"),
        (dict(x0=np.zeros(5)), "x0 must have shape"),
        (dict(x_ref=np.full((17, 6), np.inf)), "x_ref contains NaN/inf"),
        (dict(x_ref=np.zeros((16, 6))), "x_ref must have shape"),
        (dict(delta=np.zeros((20, 3))), "delta must have shape"),
        (dict(delta=np.array([[np.nan, 0, 0]])), "delta contains NaN"),
    ],
)
def test_bad_runtime_input_gives_safe_fallback_not_exception(bad, match):
    c = NmpcController()
    args = dict(x0=np.array([0, 0, 1.0, 0, 0, 0]), x_ref=hover_ref(16), delta=None)
    args.update(bad)
    r = c.step(0.0, args["x0"], args["x_ref"], (), args["delta"])
    assert r.status == "bad_input" and match in r.detail
    np.testing.assert_allclose(r.u0, c.params.hover_force())  # no previous plan: hover
    assert c.stats.bad_inputs == 1


def test_nan_neighbour_plan_is_rejected_and_counted():
    c = NmpcController()
    bad = Trajectory4D.from_grid(0.0, 0.05, np.full((17, 3), np.nan))
    r = c.step(
        0.0,
        np.array([0, 0, 1.0, 0, 0, 0]),
        hover_ref(16),
        [NeighbourInput(1, bad, d_ref=1.5, last_pos=np.array([1.0, 0, 1]))],
    )
    assert r.ok and c.stats.rejected_plans == 1 and r.neighbours[0].stale


@pytest.mark.parametrize(
    "kw, key",
    [
        (dict(u_min=(1.0, -12.0, 0.0), u_max=(-1.0, 12.0, 25.0)), "u_min[0]"),
        (dict(u_max=(12.0, 12.0, 5.0)), "hover force"),
        (dict(horizon=64), "horizon"),
        (dict(dt=-0.1), "dt"),
        (dict(solver="qrqp"), "solver"),
        (dict(horizon_steps=8), "horizon_steps"),
    ],
)
def test_bad_config_names_the_key(kw, key):
    with pytest.raises(ValidationError, match=key.replace("[", r"\[")):
        NmpcConfig(**kw)


def test_solver_failure_falls_back_to_shifted_plan_then_hover_and_counts():
    c = NmpcController()
    x0, ref = np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0]), hover_ref(16)
    good = c.step(0.0, x0, ref)
    assert good.ok
    c.solver.solve = lambda *a, **k: SolveOutput(np.zeros(1), False, "injected failure")
    r1 = c.step(0.05, x0, ref)
    assert r1.status == "fallback_shift" and r1.detail == "injected failure"
    np.testing.assert_allclose(r1.u0, good.u_plan[1])
    c.solver.solve = lambda *a, **k: (_ for _ in ()).throw(RuntimeError("plugin crashed"))
    r2 = c.step(0.10, x0, ref)
    assert r2.status == "fallback_shift" and "plugin crashed" in r2.detail
    np.testing.assert_allclose(r2.u0, good.u_plan[2])
    c.reset()
    r3 = c.step(5.0, x0, ref)
    assert r3.status == "fallback_hover"
    np.testing.assert_allclose(r3.u0, c.params.hover_force())
    assert c.stats.failures == 3


def test_stale_neighbour_widens_margin_and_is_avoided():
    cfg = NmpcConfig(horizon=16, d_min=0.5, sep_margin=0.05, stale_margin=0.3)
    c = NmpcController(cfg)
    old = Trajectory4D.from_grid(0.0, 0.05, np.tile([0.6, 0.0, 1.0], (17, 1)))
    x = np.array([0.0, 0, 1.0, 0, 0, 0])
    for k in range(60):
        t = 1.0 + 0.05 * k  # the plan is 1 s old: stale
        r = c.step(t, x, hover_ref(16, x=1.2), [NeighbourInput(1, old, d_ref=1.5)])
        x = step_np(c.params, x, r.u0, np.zeros(3), 0.05)
    assert r.neighbours[0].stale and r.neighbours[0].d_sep == pytest.approx(0.85)
    assert np.linalg.norm(x[:3] - [0.6, 0, 1.0]) >= 0.85 - 0.02


def test_rti_takes_a_second_iteration_only_when_the_force_step_is_large():
    x0, ref = np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0]), hover_ref(16)
    always = NmpcController(NmpcConfig(rti_iterations=3, rti_tol=0.0)).step(0.0, x0, ref)
    never = NmpcController(NmpcConfig(rti_iterations=3, rti_tol=1e9)).step(0.0, x0, ref)
    assert always.ok and never.ok and always.iterations == 3 and never.iterations == 1
    c = NmpcController(NmpcConfig(rti_iterations=2, rti_tol=0.5))
    x = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])  # at the reference: after the first tick, steps are tiny
    its = [c.step(0.05 * k, x, ref).iterations for k in range(10)]
    assert its[-1] == 1
