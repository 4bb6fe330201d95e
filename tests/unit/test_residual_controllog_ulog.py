"""PX4 ULog -> residual (swarmrt/dataset/ulog_residual.py): the pure conversion with known answers, a
synthetic ULog-like input, and the two real sample logs (skipped when /work/shared/data/real is absent)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from swarmrt.dataset.controllog import ControlLogError
from swarmrt.dataset.ulog_residual import (
    calibrate_hover,
    quat_to_rot,
    read_ulog_residual,
    residual_track,
    thrust_force_enu,
    ulog_control_log,
)
from swarmrt.frames import ned_to_enu

G0, M, DT = 9.81, 1.5, 0.05
REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real" / "px4_ulog"


def _roll(phi: float, n: int) -> np.ndarray:
    return np.tile([np.cos(phi / 2), np.sin(phi / 2), 0.0, 0.0], (n, 1))


def test_quaternion_rotation_matches_known_rotations():
    r = quat_to_rot(np.array([[1, 0, 0, 0], [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]]))
    assert np.allclose(r[0], np.eye(3))
    assert np.allclose(r[1] @ [1, 0, 0], [0, 1, 0])  # 90 deg about z: x -> y
    assert np.allclose(np.einsum("nij,nkj->nik", r, r), np.eye(3))


def test_level_hover_thrust_is_weight_up_in_enu():
    u = thrust_force_enu(_roll(0.0, 3), np.full(3, 0.4), 0.4, M, G0)
    assert np.allclose(u, [[0, 0, M * G0]] * 3)


def test_tilted_hover_with_its_acceleration_gives_zero_delta():
    # roll phi with thrust h / cos(phi): vertical part carries the weight, horizontal part accelerates the UAV
    phi, h, n = 0.3, 0.45, 40
    u = thrust_force_enu(_roll(phi, n), np.full(n, h / np.cos(phi)), h, M, G0)
    f_ned = np.array([0.0, M * G0 * np.tan(phi), -M * G0])  # facing north, rolled right: thrust leans east
    assert np.allclose(u, ned_to_enu(f_ned))
    acc = u[0] / M - [0, 0, G0]
    v = np.arange(n)[:, None] * DT * acc
    p = np.cumsum(v, 0) * DT
    feat = residual_track(p, v, u, M, G0, DT)
    assert feat.shape == (n - 1, 15)
    assert np.allclose(feat[:, 12:15], 0.0, atol=1e-9)
    assert np.allclose(feat[:, 6:9], acc)


def test_an_added_force_appears_in_delta():
    n, push = (
        30,
        np.array([0.7, -0.2, -1.1]),
    )  # a 0.7 N wind in x, 0.2 N in -y, 1.1 N down, in m a = u - Delta + m g
    u = thrust_force_enu(_roll(0.0, n), np.full(n, 0.5), 0.5, M, G0)
    acc = (u[0] - push) / M - [0, 0, G0]
    v = np.arange(n)[:, None] * DT * acc
    feat = residual_track(np.zeros((n, 3)), v, u, M, G0, DT)
    assert np.allclose(feat[:, 12:15], push, atol=1e-9)


def test_hover_calibration_recovers_the_hover_thrust():
    rng = np.random.default_rng(0)
    h, n = 0.42, 200
    az = rng.normal(0, 0.05, n)  # small vertical accelerations around hover
    w_z = h * (G0 + az) / G0  # the thrust that produced them with hover thrust h
    assert calibrate_hover(w_z, az, G0) == pytest.approx(h, rel=1e-12)


def _topic(name: str, t_s: np.ndarray, **fields) -> SimpleNamespace:
    data = {
        "timestamp": (np.asarray(t_s) * 1e6).astype(np.uint64),
        **{k: np.asarray(v) for k, v in fields.items()},
    }
    return SimpleNamespace(name=name, multi_id=0, data=data)


def _fake_ulog(hover: float = 0.4, hte: bool = True, landed_until: float | None = None, n: int = 400):
    """A level hover at 2 m (NED z = -2) drifting north 0.1 m/s, 200 Hz topics, with a known hover thrust."""
    t = 10.0 + np.arange(n) * 0.005
    z = np.zeros(n)
    q = _roll(0.0, n)
    topics = [
        _topic("vehicle_local_position", t, x=0.1 * (t - t[0]), y=z, z=z - 2, vx=z + 0.1, vy=z, vz=z),
        _topic("vehicle_attitude", t, **{f"q[{i}]": q[:, i] for i in range(4)}),
        _topic("actuator_controls_0", t, **{"control[3]": np.full(n, hover)}),
    ]
    if hte:
        topics.append(
            _topic("hover_thrust_estimate", t[::50], hover_thrust=np.full(8, hover), valid=np.ones(8))
        )
    if landed_until is not None:
        topics.append(_topic("vehicle_land_detected", [t[0], landed_until], landed=np.array([1, 0])))
    return SimpleNamespace(data_list=topics, initial_parameters={"MPC_THR_HOVER": 0.9})


@pytest.mark.parametrize("hte", [True, False])
def test_synthetic_ulog_hover_gives_zero_residual_and_enu_state(hte):
    log, meta = ulog_control_log(_fake_ulog(hte=hte), "fake", M, G0)
    assert meta["hover_thrust"] == pytest.approx(0.4, rel=1e-9)
    assert meta["hover_thrust_source"].startswith("hover_thrust_estimate" if hte else "calibrated")
    assert meta["thrust_topic"] == "actuator_controls_0 control[3]"
    assert np.all(np.diff(log.t) == pytest.approx(DT))
    assert np.allclose(log.omega[:, 2], 2.0) and np.allclose(log.omega[:, 4], 0.1)  # z up, north = ENU y
    assert np.allclose(log.delta, 0.0, atol=1e-9)
    assert np.allclose(log.u, [0, 0, M * G0])


def test_landed_ticks_are_dropped_and_leave_a_gap():
    ul = _fake_ulog(landed_until=10.5)
    log, meta = ulog_control_log(ul, "fake", M, G0)
    assert meta["airborne_ticks"] == meta["kept_ticks"] == len(log.k) < meta["grid_ticks"]
    assert log.t[0] >= 10.5 and np.all(np.diff(log.k) == 1)
    all_ticks, _ = ulog_control_log(ul, "fake", M, G0, ticks="all")
    assert len(all_ticks.k) == meta["grid_ticks"]


def test_missing_topics_are_named():
    ul = _fake_ulog()
    ul.data_list = [d for d in ul.data_list if d.name != "actuator_controls_0"]
    with pytest.raises(ControlLogError, match="no thrust topic"):
        ulog_control_log(ul, "fake", M, G0)
    ul.data_list = [d for d in ul.data_list if d.name != "vehicle_attitude"]
    with pytest.raises(ControlLogError, match="vehicle_attitude"):
        ulog_control_log(ul, "fake", M, G0)


@pytest.mark.skipif(not REAL.is_dir(), reason="real PX4 sample logs not present")
def test_real_sample_logs():
    small = read_ulog_residual(REAL / "sample_log_small.ulg", M, ticks="all")
    assert small.meta["thrust_topic"] == "actuator_controls_0 control[3]"
    assert small.meta["grid_ticks"] == 129 and small.meta["airborne_ticks"] == 23
    assert np.isfinite(small.delta).all() and small.omega.shape == (129, 9)
    # the other log is disarmed on the ground: thrust 0, no airborne tick, Delta_z = -m g (the ground holds it)
    app = read_ulog_residual(REAL / "sample_appended_multiple.ulg", M, ticks="all")
    assert app.meta["airborne_ticks"] == 0 and "MPC_THR_HOVER" in app.meta["hover_thrust_source"]
    assert np.allclose(app.u, 0.0) and abs(app.delta[:, 2].mean() + M * G0) < 0.05
    assert len(read_ulog_residual(REAL / "sample_appended_multiple.ulg", M).k) == 0
