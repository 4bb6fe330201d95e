"""Open-loop probes of the second-round simulator effects (``python -m swarmrt.bench.regime``): each effect
alone, on prescribed motions, so its magnitude is the effect's and not the controller's.

* :func:`wake_pass` -- a UAV moving at ``speed`` [m/s] in a straight line ``dz`` [m] under a hovering one: the
  downward wake force over time (the effect's own filter, stepped at the world's substep rate exactly as the
  world does), its peak [N], its 10-90 % rise time [s] and the static model's peak for comparison;
* :func:`lag_step` -- the actuator lag's response to a command step: the time to 63.2 % per axis [s] and the
  residual it leaves in the first tick [N] (through the world);
* :func:`drag_table` -- linear, quadratic and rotor drag [N] at given air speeds and thrusts;
* :func:`wind_field_table` -- the field's wind speed with height and in the building's wake [m/s];
* :func:`sensor_noise` -- the residual noise an agent observes from the sensor noise: sqrt(2) m vel_std / dt
  per axis, and the same measured from a world at rest [N].
"""

from __future__ import annotations

import numpy as np

from sim.actuator import ActuatorLag
from sim.aero import AeroDrag, WindField
from sim.disturbances import Disturbances, Downwash
from sim.wake import WakeLag
from sim.world import World
from swarmrt.config.disturbances import DisturbanceConfig
from swarmrt.dynamics import PointMassParams

OFF = {"enabled": False}


def _only(cfg: DisturbanceConfig, **keep: bool) -> DisturbanceConfig:
    """``cfg`` with every effect off but the ``keep`` ones."""
    tree = cfg.model_dump()
    for k in ("mass", "drag", "wind", "noise", "downwash", "sensor", "actuator", "aero", "wind_field"):
        if not keep.get(k):
            tree[k]["enabled"] = False
    return DisturbanceConfig.model_validate(tree)


def wake_pass(cfg: DisturbanceConfig, dz: float, speed: float, dt: float = 0.05, substeps: int = 10,
              span: float = 1.5) -> dict[str, float]:  # fmt: skip
    """UAV 1 hovers at (0, 0, 2 + dz); UAV 0 flies (x, 0, 2) with x = speed t from -span to +span [m]."""
    d = Disturbances(_only(cfg, downwash=True), 2, 1.0, 0)
    (eff,) = d.effects
    static = Downwash(cfg.downwash).static
    h = dt / substeps
    t = np.arange(-span / speed, span / speed, h)
    fz, sz = np.zeros(t.size), np.zeros(t.size)
    for n, tn in enumerate(t):
        pos = np.array([[speed * tn, 0.0, 2.0], [0.0, 0.0, 2.0 + dz]])
        z = np.zeros((2, 3))
        d.pre_substep(tn, pos, z, z)
        fz[n], sz[n] = -eff.force(tn, pos, z, z)[0, 2], -static(pos)[0, 2]
        d.advance(h)
    peak = float(fz.max())
    i_pk = int(np.argmax(fz))
    lo, hi = np.flatnonzero(fz[: i_pk + 1] >= 0.1 * peak), np.flatnonzero(fz[: i_pk + 1] >= 0.9 * peak)
    rise = float(t[hi[0]] - t[lo[0]]) if peak > 0 else float("nan")
    return {"dz_m": dz, "speed_mps": speed, "peak_n": peak, "static_peak_n": float(sz.max()),
            "rise_10_90_s": rise, "peak_after_crossing_s": float(t[i_pk]),
            "above_1n_s": float(np.sum(fz >= 1.0) * h), "dynamic": isinstance(eff, WakeLag)}  # fmt: skip


def lag_step(cfg: DisturbanceConfig, step_n: float = 2.0, dt: float = 0.05) -> dict[str, object]:
    """A step of ``step_n`` [N] on every axis from hover at t = 0: time to 63.2 % per axis, and the first
    tick's residual through a world with only the lag on."""
    p = PointMassParams()
    hover = p.hover_force()[None]
    lag = ActuatorLag(cfg.actuator, hover)
    lag.begin(hover + step_n, 0.0)
    t = np.arange(0.0, 0.3, 1e-4)
    frac = np.array([(lag.applied(tt) - hover)[0] / step_n for tt in t])  # (K, 3)
    t63 = [float(t[np.argmax(frac[:, a] >= 1.0 - np.exp(-1.0))]) for a in range(3)]
    w = World(p, _only(cfg, actuator=True), 1, dt, 10, 0, np.array([[0, 0, 2.0, 0, 0, 0]]))
    w.step(hover + step_n)
    r1 = w.last_residual[0].tolist()
    w.step(hover + step_n)
    return {"t63_s": t63, "tau_s": list(cfg.actuator.tau), "residual_tick1_n": r1,
            "residual_tick2_n": w.last_residual[0].tolist()}  # fmt: skip


def drag_table(cfg: DisturbanceConfig, speeds=(2.0, 4.0, 8.0), thrust_ratios=(1.0, 1.5)) -> list[dict]:
    """Drag [N] opposing a horizontal air speed (x) at thrust |u| = ratio * hover, u vertical."""
    p = PointMassParams()
    aero = AeroDrag(cfg.aero, None, p.mass * p.g0)
    rows = []
    for v in speeds:
        for r in thrust_ratios:
            vel, pos = np.array([[v, 0.0, 0.0]]), np.zeros((1, 3))
            u = r * p.hover_force()[None]
            quad = -aero.c * np.abs(vel) * vel
            total = aero.force(0.0, pos, vel, u)
            rows.append({"air_speed_mps": v, "thrust_ratio": r, "linear_n": float(cfg.drag.k[0] * v),
                         "quadratic_n": float(-quad[0, 0]), "rotor_n": float(-(total - quad)[0, 0])})  # fmt: skip
    return rows


def wind_field_table(cfg: DisturbanceConfig) -> dict[str, object]:
    """The field's horizontal wind speed at heights over open ground, and along +x through the wake at 2 m."""
    f = WindField(cfg.wind_field)
    far = np.array([[0.0, 50.0, z] for z in (0.5, 1.0, 2.0, 5.0, 10.0)])
    xs = np.array([-10.0, -6.0, -3.0, 0.0, 3.0, 6.0, 12.0])
    line = np.stack([xs, np.zeros(xs.size), np.full(xs.size, 2.0)], axis=1)
    wl = f.velocity(line)
    return {"shear": [{"z_m": float(p[2]), "speed_mps": float(np.linalg.norm(v))}
                      for p, v in zip(far, f.velocity(far), strict=True)],
            "wake_line_z2": [{"x_m": float(x), "wx_mps": float(v[0]), "wz_mps": float(v[2])}
                             for x, v in zip(xs, wl, strict=True)]}  # fmt: skip


def sensor_noise(cfg: DisturbanceConfig, dt: float = 0.05, ticks: int = 2000) -> dict[str, float]:
    """Std per axis [N] of the residual an agent forms from measured velocities at rest (sensor only)."""
    p = PointMassParams()
    w = World(p, _only(cfg, sensor=True), 1, dt, 1, 0, np.array([[0, 0, 2.0, 0, 0, 0]]))
    v = np.zeros((ticks + 1, 3))
    for k in range(ticks + 1):
        v[k] = w.measured_state[0, 3:]
        w.step(p.hover_force()[None] * 0 + np.array([[0.0, 0.0, p.mass * p.g0]]))
    obs = -p.mass * np.diff(v, axis=0) / dt
    return {"pos_std_m": cfg.sensor.pos_std, "vel_std_mps": cfg.sensor.vel_std, "delay_ticks": cfg.sensor.delay_ticks,
            "predicted_n": float(np.sqrt(2.0) * p.mass * cfg.sensor.vel_std / dt),
            "measured_n": float(obs.std(axis=0).mean())}  # fmt: skip
