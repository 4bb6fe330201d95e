"""Second-round simulator effects (sim.sensing, sim.actuator, sim.aero, sim.wake) and the regime2 preset: each
effect's magnitude, zero effect when off, determinism by seed."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from sim.actuator import ActuatorLag
from sim.aero import AeroDrag, WindField
from sim.core import Simulator
from sim.disturbances import Disturbances
from sim.world import World
from swarmrt.bench.regime_probes import wake_pass
from swarmrt.config import load_config
from swarmrt.config.disturbances import ActuatorConfig, AeroConfig, DisturbanceConfig, WindFieldConfig
from swarmrt.dynamics import PointMassParams

P = PointMassParams(mass=1.0, g0=9.81)
OFF = {k: {"enabled": False} for k in ("mass", "drag", "wind", "noise")}
NEW = ("sensor", "actuator", "aero", "wind_field")


def _only(**kw: dict) -> DisturbanceConfig:
    return DisturbanceConfig.model_validate({**OFF, **kw})


def _fly(cfg: DisturbanceConfig, seed: int = 0, n: int = 40, m: int = 3) -> np.ndarray:
    """States, measurements and residuals (n, M, 15) of a world under seeded random commands."""
    rng = np.random.default_rng(5)
    x0 = np.concatenate([rng.normal(0, 0.3, (m, 3)) + [0, 0, 2], rng.normal(0, 1, (m, 3))], axis=1)
    x0[1, :3] = x0[0, :3] + [0.1, 0.0, 0.4]  # UAV 1 over UAV 0: downwash
    w = World(P, cfg, m, 0.05, 10, seed, x0)
    out = []
    for _ in range(n):
        w.step(np.tile(P.hover_force(), (m, 1)) + rng.normal(0, 1.0, (m, 3)))
        out.append(np.concatenate([w.state, w.measured_state, w.last_residual], axis=1))
    return np.array(out)


def test_off_by_default_and_the_preset_turns_all_on() -> None:
    d = DisturbanceConfig()
    assert not any(getattr(d, k).enabled for k in NEW) and d.downwash.tau_rise == d.downwash.tau_decay == 0.0
    r = DisturbanceConfig.preset("regime2")
    assert all(getattr(r, k).enabled for k in NEW) and r.downwash.enabled and r.downwash.tau_rise > 0
    assert DisturbanceConfig.model_validate("regime2") == r
    over = DisturbanceConfig.model_validate({"preset": "regime2", "actuator": {"tau": 0.02}})
    assert over.actuator.tau == (0.02,) * 3 and over.aero == r.aero
    cfg = load_config(None, ["sim.disturbances.preset=regime2", "sim.disturbances.sensor.delay_ticks=2"])
    assert cfg.sim.disturbances.sensor.delay_ticks == 2 and cfg.sim.disturbances.aero.enabled
    with pytest.raises(ValidationError, match="preset"):
        DisturbanceConfig.model_validate({"preset": "bogus"})
    with pytest.raises(ValidationError, match="wind_field.enabled requires"):
        _only(wind_field={"enabled": True})
    with pytest.raises(ValidationError, match="tau"):
        ActuatorConfig(tau=0.0)


def test_zero_effect_when_off_or_zero() -> None:
    base = _only(drag={"k": 0.1}, downwash={"enabled": True})
    np.testing.assert_array_equal(_fly(base), _fly(base.model_copy(update={"aero": AeroConfig()})))
    zero = base.model_copy(update={"aero": AeroConfig(enabled=True, quadratic=0.0, rotor=0.0)})
    np.testing.assert_array_equal(_fly(base), _fly(zero))
    # a field with no wind at all, no building: the drag sees the same air
    calm = WindFieldConfig(enabled=True, ref_speed=0.0, building_radius=0.0, wake_downdraft=0.0)
    np.testing.assert_array_equal(_fly(base), _fly(base.model_copy(update={"wind_field": calm})))
    a = _fly(base)
    np.testing.assert_array_equal(a[..., :6], a[..., 6:12])  # no sensor: measured == true


def test_determinism_by_seed() -> None:
    r = DisturbanceConfig.preset("regime2")
    a, b, c = _fly(r, 3), _fly(r, 3), _fly(r, 4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_actuator_lag_step_reaches_63_percent_at_tau() -> None:
    tau = np.array([0.02, 0.03, 0.04])
    lag = ActuatorLag(ActuatorConfig(enabled=True, tau=tau.tolist()), np.zeros((1, 3)))
    lag.begin(np.ones((1, 3)), 0.0)
    np.testing.assert_allclose(lag.applied(0.0), 0.0)
    for a in range(3):
        assert lag.applied(tau[a])[0, a] == pytest.approx(1 - np.exp(-1), abs=1e-12)
    # through the world: tau = dt, a 2 N step; the applied force after one tick and the tick's residual
    # (the lag's mean shortfall, exact: 2 tau/dt (1 - e^{-dt/tau}))
    dt, step = 0.05, 2.0
    w = World(P, _only(actuator={"enabled": True, "tau": dt}), 1, dt, 10, 0, np.zeros((1, 6)))
    w.step(P.hover_force()[None] + step)
    np.testing.assert_allclose(w.applied_force - P.hover_force(), step * (1 - np.exp(-1)), rtol=1e-12)
    np.testing.assert_allclose(w.last_residual, step * (1 - np.exp(-1)), rtol=1e-6)
    w.step(P.hover_force()[None] + step)  # the shortfall decays: e^{-1} of the first tick's
    np.testing.assert_allclose(w.last_residual, step * np.exp(-1) * (1 - np.exp(-1)), rtol=1e-6)


def test_quadratic_and_rotor_drag() -> None:
    aero = AeroDrag(AeroConfig(enabled=True, quadratic=[0.04, 0.05, 0.06], rotor=0.0), None, 9.81)
    v = np.array([[3.0, -2.0, 1.0]])
    u = np.array([[0.0, 0.0, 9.81]])
    np.testing.assert_allclose(aero.force(0, np.zeros((1, 3)), v, u), -np.array([[0.36, -0.2, 0.06]]))
    rot = AeroDrag(AeroConfig(enabled=True, quadratic=0.0, rotor=0.3), None, 9.81)
    f1 = rot.force(0, np.zeros((1, 3)), v, u)
    np.testing.assert_allclose(f1, [[-0.9, 0.6, 0.0]])  # in the rotor plane only (u vertical)
    np.testing.assert_allclose(rot.force(0, np.zeros((1, 3)), v, 2 * u), 2 * f1)  # grows with thrust
    np.testing.assert_allclose(rot.force(0, np.zeros((1, 3)), v, 0 * u), 0.0)  # no thrust, no rotor drag
    tilt = np.array([[9.81, 0.0, 0.0]])  # along the thrust axis: no rotor drag
    np.testing.assert_allclose(rot.force(0, np.zeros((1, 3)), np.array([[2.0, 0.0, 0.0]]), tilt), 0.0)


def test_wind_field_shear_and_building_wake() -> None:
    c = WindFieldConfig(enabled=True)
    f = WindField(c)
    far = np.array([[0.0, 80.0, 2.0], [0.0, 80.0, 10.0], [0.0, 80.0, 0.1]])
    sp = np.linalg.norm(f.velocity(far), axis=1)
    np.testing.assert_allclose(sp, c.ref_speed * (np.array([2.0, 10.0, c.z_min]) / c.z_ref) ** c.shear_alpha)
    bx, by = c.building_xy
    core = f.velocity(np.array([[bx, by, 2.0], [bx + 6.0, by, 2.0], [bx - 20.0, by, 2.0]]))
    assert core[0, 0] == pytest.approx(c.ref_speed * 0.2**0.25 * (1 - c.wake_deficit))
    assert core[0, 2] == pytest.approx(-c.wake_downdraft)
    assert core[0, 0] < core[1, 0] < core[2, 0]  # the wake recovers downstream; upwind it is free
    assert abs(core[2, 2]) < 1e-9
    # through the drag: the world's air velocity adds the gusts and the field
    d = Disturbances(_only(drag={"k": 0.1}, wind={"mean": [1.0, 0, 0], "sigma": 0.0},
                           wind_field={"enabled": True}), 3, 1.0, 0)  # fmt: skip
    np.testing.assert_allclose(d.air_velocity(far), f.velocity(far) + [1.0, 0.0, 0.0])


def test_wake_rises_and_decays_first_order() -> None:
    cfg = _only(downwash={"enabled": True, "amplitude": 3.0, "tau_rise": 0.08, "tau_decay": 0.15})
    d = Disturbances(cfg, 2, 1.0, 0)
    (eff,) = d.effects
    z = np.zeros((2, 3))
    under = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 2.45]])
    apart = np.array([[5.0, 0.0, 2.0], [0.0, 0.0, 2.45]])
    h, t, fz = 0.005, 0.0, []
    for pos, span in ((under, 0.6), (apart, 0.6)):  # a step on, then off
        for _ in range(int(round(span / h))):
            d.pre_substep(t, pos, z, z)
            fz.append(eff.force(t, pos, z, z)[0, 2])
            d.advance(h)
            t += h
    fz = -np.array(fz)
    target = -eff.static(under)[0, 2]
    assert fz[0] == 0.0 and fz[int(round(0.08 / h))] == pytest.approx(target * (1 - np.exp(-1)), rel=1e-9)
    n_off = int(round(0.6 / h))
    assert fz[n_off + int(round(0.15 / h))] == pytest.approx(fz[n_off] * np.exp(-1), rel=1e-6)
    # a pass 0.3-0.6 m under another at 2-4 m/s: a 2-4 N wake rising within 0.3 s (regime2's wake)
    r2 = DisturbanceConfig.preset("regime2")
    for dz in (0.3, 0.6):
        for v in (2.0, 4.0):
            p = wake_pass(r2, dz, v)
            assert 2.0 <= p["peak_n"] <= 4.0 and p["rise_10_90_s"] <= 0.32 and p["peak_after_crossing_s"] > 0
    static = wake_pass(r2.model_copy(update={"downwash": r2.downwash.model_copy(update={"tau_rise": 0.0,
                       "tau_decay": 0.0})}), 0.45, 3.0)  # fmt: skip
    assert not static["dynamic"] and static["peak_n"] == pytest.approx(static["static_peak_n"], rel=1e-3)


def test_sensor_noise_and_delay() -> None:
    d = 2
    cfg = _only(
        drag={"k": 0.1}, sensor={"enabled": True, "pos_std": 0.005, "vel_std": 0.02, "delay_ticks": d}
    )
    rng = np.random.default_rng(1)
    w = World(P, cfg, 2, 0.05, 10, 7, np.array([[0, 0, 2.0, 1.0, 0, 0], [3.0, 0, 2.0, 0, 0, 0]]))
    truth, meas, noise = [w.state], [w.measured_state], [w.measurement_noise]
    for _ in range(1500):
        w.step(np.tile(P.hover_force(), (2, 1)) + rng.normal(0, 0.5, (2, 3)))
        truth.append(w.state)
        meas.append(w.measured_state)
        noise.append(w.measurement_noise)
    truth, meas, noise = np.array(truth), np.array(meas), np.array(noise)
    np.testing.assert_allclose(meas[d:] - noise[d:], truth[:-d], atol=1e-12)  # d ticks late
    np.testing.assert_allclose(meas[:d] - noise[:d], truth[:1].repeat(d, 0), atol=1e-12)  # held at tick 0
    std = noise[d:].reshape(-1, 6).std(axis=0)
    np.testing.assert_allclose(std, [0.005] * 3 + [0.02] * 3, rtol=0.08)
    assert not np.allclose(meas[d:], truth[d:], atol=1e-3)


def test_simulator_publishes_the_measured_states_once_per_tick() -> None:
    cfg = load_config(None, ["sim.disturbances.preset=regime2", "scenario.name=triangle-hover"])
    sim = Simulator(cfg)
    for _ in range(3):
        sim.step({})
    a, b = sim.states(), sim.states()
    assert a == b  # a republished state (lockstep restarts) is the same state, not a new draw
    x = sim.world.measured_state
    np.testing.assert_array_equal(np.array([s.pos for s in a]), x[:, :3])
    assert not np.array_equal(x, sim.world.state)
    np.testing.assert_array_equal(np.array([s.acc for s in a]), sim.world.measured_acc)


def test_bench_reproduces_the_noise_draws_of_a_flight() -> None:
    """``swarmrt.bench.regime`` splits hold's error with the noise draws of a second world of the same seed;
    they must be the flight's own, whatever the commands were."""
    from sim.disturbances import ForceNoise
    from swarmrt.bench.regime import _noise

    cfg = load_config(None, ["sim.disturbances.preset=regime2", "scenario.name=triangle-hover", "seed=9"])
    K, d = 30, cfg.sim.disturbances.sensor.delay_ticks
    eps, force, mass = _noise(cfg, K)
    sim = Simulator(cfg)
    (fn,) = [e for e in sim.world.disturbances.effects if isinstance(e, ForceNoise)]
    rng = np.random.default_rng(0)
    truth, pub = [sim.world.state], [sim.world.measured_state]
    for k in range(K):
        u = np.tile(sim.hover, (3, 1)) + rng.normal(0, 1.0, (3, 3))
        sim.world.step(u)
        np.testing.assert_array_equal(fn.value, force[k])
        truth.append(sim.world.state)
        pub.append(sim.world.measured_state)
    truth, pub = np.array(truth), np.array(pub)
    np.testing.assert_allclose(pub[d:] - eps[d:], truth[: K + 1 - d], atol=1e-12)
    np.testing.assert_array_equal(mass, sim.world.true_mass)
