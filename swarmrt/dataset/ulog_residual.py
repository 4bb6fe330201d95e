"""PX4 ULog -> residual control log: Delta formed from the thrust setpoint with a hover-thrust calibration.

Topics read (pyulog): ``vehicle_local_position`` (timestamp [us], x y z [m], vx vy vz [m/s], NED),
``vehicle_attitude`` (q[0..3] = w x y z, body FRD -> NED), the normalised thrust from the first of
``vehicle_thrust_setpoint`` (xyz[0..2], body FRD), ``actuator_controls_0`` (control[3], collective along -z
body), ``vehicle_rates_setpoint`` (thrust_body[0..2], or the older scalar ``thrust``), and, when present,
``hover_thrust_estimate`` (hover_thrust, hover_thrust_var, valid) and ``vehicle_land_detected`` (landed).

Conversion (:func:`thrust_force_enu`, :func:`residual_track`), all on a 20 Hz grid (dt = 0.05 s, the
controller's tick, ``nmpc.dt``) from the latest topic start to the earliest end, linear interpolation
(quaternions: sign-aligned, normalised), landed flag held from its last message:

* ``u_world = R(q) (thrust_norm_body * m_bar g0 / hover_thrust)``, converted NED -> ENU [N];
* ``a_k = (v_{k+1} - v_k) / dt`` from the resampled velocity (the residual contract's definition, not the
  EKF's ax/ay/az); ``Delta = u + m_bar g - m_bar a`` (:func:`swarmrt.dynamics.observed_residual`).

Hover thrust, in this order (the source is stated in ``log.meta["hover_thrust_source"]``):
``hover_thrust_estimate`` (median of its valid samples); else calibrated so that mean Delta_z = 0 over hover
ticks (airborne, |v| < 0.3 m/s, |a| < 1 m/s^2, thrust > 0.05; at least 10 of them); else the parameter
``MPC_THR_HOVER``; else :class:`~swarmrt.dataset.controllog.ControlLogError`.

``ticks``: ``"airborne"`` (default) keeps ticks the land detector calls airborne (all when it is absent),
``"armed"`` those with ``vehicle_status.arming_state == 2``, ``"all"`` every tick. Dropped ticks leave gaps
in ``k`` that no window crosses. On the ground Delta holds the ground's reaction, so ``all`` is for tests.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swarmrt.dataformat import ControlLog
from swarmrt.dataset.controllog import ControlLogError
from swarmrt.dynamics import mean_acceleration, observed_residual
from swarmrt.frames import ned_to_enu

DT = 0.05  # s, the controller tick the residual models were trained at
THRUST_TOPICS = (
    ("vehicle_thrust_setpoint", ("xyz[0]", "xyz[1]", "xyz[2]")),
    ("actuator_controls_0", ("control[3]",)),
    ("vehicle_rates_setpoint", ("thrust_body[0]", "thrust_body[1]", "thrust_body[2]")),
    ("vehicle_rates_setpoint", ("thrust",)),
)
TICKS = ("airborne", "armed", "all")


def quat_to_rot(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of unit quaternions q (N, 4) = (w, x, y, z): body -> world."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def thrust_force_enu(
    q_ned: np.ndarray, thrust_body: np.ndarray, hover_thrust: float, m_bar: float, g0: float
):
    """World-frame thrust force u (N, 3) [N, ENU] from PX4 attitude q_ned (N, 4) (w x y z, FRD -> NED) and the
    normalised body thrust (N, 3) (FRD, so -z is up) or (N,) (collective along -z body), scaled so that
    ``hover_thrust`` gives m_bar g0."""
    tb = np.asarray(thrust_body, dtype=np.float64)
    if tb.ndim == 1:
        tb = np.stack([np.zeros_like(tb), np.zeros_like(tb), -np.abs(tb)], -1)
    if not (np.isfinite(hover_thrust) and hover_thrust > 0):
        raise ValueError(f"hover thrust must be a positive number, got {hover_thrust!r}")
    f_ned = np.einsum("nij,nj->ni", quat_to_rot(q_ned), tb) * (m_bar * g0 / hover_thrust)
    return ned_to_enu(f_ned)


def residual_track(p: np.ndarray, v: np.ndarray, u: np.ndarray, m_bar: float, g0: float, dt: float = DT):
    """(p, v, a, u, Delta) features (K-1, 15) of one vehicle's grid arrays p, v, u (K, 3) [m, m/s, N, ENU]:
    a from the change of v over each tick, Delta = u + m_bar g - m_bar a; the last tick is dropped."""
    a = mean_acceleration(v[:-1], v[1:], dt)
    return np.concatenate([p[:-1], v[:-1], a, u[:-1], observed_residual(u[:-1], a, m_bar, g0)], axis=1)


def calibrate_hover(w_z: np.ndarray, a_z: np.ndarray, g0: float) -> float:
    """Hover thrust h such that mean Delta_z = 0 over hover ticks: Delta_z = w_z m g0 / h - m g0 - m a_z with
    w_z (N,) the world-z (up) component of R(q) thrust_norm, a_z (N,) [m/s^2]; h = g0 mean(w_z) / mean(g0 + a_z)."""
    return float(g0 * np.mean(w_z) / np.mean(g0 + a_z))


def _topic(ulog, name: str) -> dict | None:
    ds = [d for d in ulog.data_list if d.name == name]
    return min(ds, key=lambda d: d.multi_id).data if ds else None


def _interp(tg: np.ndarray, t: np.ndarray, cols: list[np.ndarray]) -> np.ndarray:
    return np.stack([np.interp(tg, t, np.asarray(c, dtype=np.float64)) for c in cols], -1)


def _held(tg: np.ndarray, t: np.ndarray, x: np.ndarray, before) -> np.ndarray:
    """Value of a step signal x (at times t) at each tg; ``before`` where tg precedes its first message."""
    i = np.searchsorted(t, tg, side="right") - 1
    return np.where(i >= 0, np.asarray(x)[np.clip(i, 0, None)], before)


def _thrust(ulog) -> tuple[str, dict, tuple[str, ...]]:
    for name, fields in THRUST_TOPICS:
        d = _topic(ulog, name)
        if d is not None and all(f in d for f in fields):
            return name, d, fields
    raise ControlLogError("no thrust topic: need one of " + ", ".join(f"{n} {f}" for n, f in THRUST_TOPICS))


def ulog_control_log(
    ulog, name: str, m_bar: float, g0: float = 9.81, dt: float = DT, ticks: str = "airborne"
):
    """A pyulog ``ULog`` (or anything with ``data_list`` of items with ``name``, ``multi_id``, ``data`` {field:
    array} and ``initial_parameters``) -> (ControlLog of one vehicle (uav 0, scenario ``name``), meta dict)."""
    if ticks not in TICKS:
        raise ValueError(f"ticks must be one of {TICKS}, got {ticks!r}")
    lp, att = _topic(ulog, "vehicle_local_position"), _topic(ulog, "vehicle_attitude")
    for topic, d in (("vehicle_local_position", lp), ("vehicle_attitude", att)):
        if d is None:
            raise ControlLogError(f"{name}: no topic {topic!r}")
    tname, th, tfields = _thrust(ulog)
    us = {
        k: np.asarray(d["timestamp"], dtype=np.float64) * 1e-6
        for k, d in (("lp", lp), ("att", att), ("th", th))
    }
    t0, t1 = max(x[0] for x in us.values()), min(x[-1] for x in us.values())
    tg = t0 + dt * np.arange(int(np.floor((t1 - t0) / dt + 1e-9)) + 1) if t1 > t0 else np.zeros(0)
    if len(tg) < 2:
        raise ControlLogError(f"{name}: the position, attitude and thrust topics overlap for < 2 ticks")
    p = ned_to_enu(_interp(tg, us["lp"], [lp[k] for k in "xyz"]))
    v = ned_to_enu(_interp(tg, us["lp"], [lp[k] for k in ("vx", "vy", "vz")]))
    q = np.stack([np.asarray(att[f"q[{i}]"], dtype=np.float64) for i in range(4)], -1)
    q[1:] *= np.where(np.cumsum(np.sum(q[1:] * q[:-1], 1) < 0) % 2 == 1, -1.0, 1.0)[:, None]  # one hemisphere
    qg = _interp(tg, us["att"], list(q.T))
    tb = _interp(tg, us["th"], [th[f] for f in tfields])
    tb = tb[:, 0] if tb.shape[1] == 1 else tb
    land = _topic(ulog, "vehicle_land_detected")
    airborne = (
        _held(tg, land["timestamp"] * 1e-6, np.asarray(land["landed"]) == 0, True)
        if land
        else np.ones(len(tg), bool)
    )
    w_z = thrust_force_enu(qg, tb, 1.0, 1.0, 1.0)[:, 2]  # world-up component of the normalised thrust
    a = mean_acceleration(v[:-1], v[1:], dt)
    hte = _topic(ulog, "hover_thrust_estimate")
    hover_ok = airborne[:-1] & (np.linalg.norm(v[:-1], axis=1) < 0.3) & (np.linalg.norm(a, axis=1) < 1.0)
    hover_ok &= w_z[:-1] > 0.05
    if hte is not None and np.any(np.asarray(hte.get("valid", np.ones(1))) != 0):
        valid = np.asarray(hte.get("valid", np.ones(len(hte["hover_thrust"])))) != 0
        hover, source = float(np.median(np.asarray(hte["hover_thrust"])[valid])), "hover_thrust_estimate"
    elif hover_ok.sum() >= 10:
        hover = calibrate_hover(w_z[:-1][hover_ok], a[hover_ok, 2], g0)
        source = f"calibrated: mean Delta_z = 0 over {int(hover_ok.sum())} hover ticks"
    elif "MPC_THR_HOVER" in getattr(ulog, "initial_parameters", {}):
        hover, source = (
            float(ulog.initial_parameters["MPC_THR_HOVER"]),
            "parameter MPC_THR_HOVER (no hover ticks)",
        )
    else:
        raise ControlLogError(f"{name}: no hover_thrust_estimate, < 10 hover ticks and no MPC_THR_HOVER")
    u = thrust_force_enu(qg, tb, hover, m_bar, g0)
    feat = residual_track(p, v, u, m_bar, g0, dt)
    keep = np.ones(len(feat), bool)
    if ticks == "airborne":
        keep = airborne[:-1]
    elif ticks == "armed":
        st = _topic(ulog, "vehicle_status")
        keep = (
            _held(tg[:-1], st["timestamp"] * 1e-6, np.asarray(st["arming_state"]) == 2, False) if st else keep
        )
    k = np.flatnonzero(keep)
    log = ControlLog(name, tg[:-1][k], k, np.zeros(len(k), int), feat[k, :9], feat[k, 9:12], feat[k, 12:15])
    meta = {
        "thrust_topic": f"{tname} {','.join(tfields)}",
        "hover_thrust": hover,
        "hover_thrust_source": source,
        "ticks": ticks,
        "grid_ticks": int(len(feat)),
        "kept_ticks": int(len(k)),
        "airborne_ticks": int(airborne[:-1].sum()),
        "hover_ticks": int(hover_ok.sum()),
        "duration_s": float(tg[-1] - tg[0]),
        "xy_valid": bool(np.all(np.asarray(lp.get("xy_valid", [1])) != 0)),
        "mass_kg": m_bar,
        "mpc_thr_hover": getattr(ulog, "initial_parameters", {}).get("MPC_THR_HOVER"),  # for comparison
    }
    return log, meta


def read_ulog_residual(
    path: str | Path, mass: float, dt: float = DT, ticks: str = "airborne", g0: float = 9.81
):
    """A .ulg file -> ControlLog (scenario = file stem; ``log.meta`` as :func:`ulog_control_log`). Needs pyulog."""
    from pyulog import ULog

    path = Path(path)
    try:
        ulog = ULog(str(path))
    except Exception as e:  # pyulog raises ULogException, struct.error, ... on corrupt files
        raise ControlLogError(f"{path}: not a readable ULog file ({e})") from e
    try:
        log, meta = ulog_control_log(ulog, path.stem, float(mass), g0, dt, ticks)
    except ControlLogError as e:
        raise ControlLogError(f"{path}: {e}") from None
    log.meta = {"source": str(path), **meta}
    return log
