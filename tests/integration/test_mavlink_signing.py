"""MAVLink 2 signing with a per-drone key file (``vehicle.signing_key_file``): the simulated PX4 autopilot
requires it, our ``MavlinkVehicle`` signs with the drone's key. Signed commands fly; unsigned and wrong-key
commands, spoofing the companion's own system and component ids, are refused, counted and never acted on; a
wrong-key message with a future timestamp does not lock the genuine companion out (pymavlink's own check would)."""

from __future__ import annotations

import os
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from agents.mavlink_vehicle import MavlinkVehicle
from agents.vehicle import Setpoint
from sim.mavlink import px4
from sim.mavlink.fleet import Fleet
from swarmrt.mavlink_codec import SIGNING_EPOCH, force_mavlink2, read_key, setup_signing, write_key
from swarmrt.run.launch import free_ports

pytestmark = pytest.mark.integration


def test_key_files(tmp_path):
    key = write_key(tmp_path / "uav0.key")
    assert read_key(tmp_path / "uav0.key") == key and len(key) == 32
    assert (tmp_path / "uav0.key").stat().st_mode & 0o777 == 0o600
    os.chmod(tmp_path / "uav0.key", 0o644)
    with pytest.raises(PermissionError):
        read_key(tmp_path / "uav0.key")
    with pytest.raises(FileExistsError):
        write_key(tmp_path / "uav0.key")  # never overwrites a provisioned key


def _sp(pos) -> Setpoint:
    z = np.zeros(3)
    return Setpoint(0, 0.0, z, z, np.asarray(pos, float), z, np.zeros((1, 6)), "ok", 0.0)


def _until(pred, timeout: float, what: str, tick=None) -> None:
    end = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < end, f"timed out after {timeout} s: {what}"
        if tick is not None:
            tick()
        time.sleep(0.05)


def _attacker(port: int, key: bytes | None, future_s: float = 0.0):
    """A pymavlink peer spoofing the companion (system 1, component 191) at the autopilot's port."""
    c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=191)
    if key is not None:
        setup_signing(force_mavlink2(c), key)
        c.mav.signing.timestamp = int((time.time() + future_s - SIGNING_EPOCH) * 100_000)
    return c


def _attack(c) -> None:
    """Disarm (forced), LAND, and a setpoint 20 m away: each must be ignored."""
    c.mav.command_long_send(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)
    c.mav.command_long_send(1, 1, mav.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
    c.mav.set_position_target_local_ned_send(
        0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 3072, 20, 20, -5, 0, 0, 0, 0, 0, 0, 0, 0
    )


def test_signed_flies_unsigned_and_wrong_key_refused(tmp_path):
    key = write_key(tmp_path / "uav0.key")
    port = free_ports(1, udp=True)[0]
    fleet = Fleet(np.zeros((1, 3)), "px4", remotes=[("127.0.0.1", port)], sysids=[1], signing_keys=[key])
    ap, ep = fleet.autopilots[0], fleet.endpoints[0]
    flag = SimpleNamespace(requested=False)
    th = threading.Thread(target=fleet.run, args=(flag,), daemon=True)
    th.start()
    v, attackers = None, []
    try:
        v = MavlinkVehicle(f"udpin:127.0.0.1:{port}", 1, signing_key=read_key(tmp_path / "uav0.key"))
        target = np.array([1.0, -1.0, 2.0])
        send = lambda: v.send(_sp(target))  # noqa: E731
        _until(lambda: v.link_up() and v.has_position, 5.0, "signed telemetry")
        _until(lambda: v.request_mode("offboard"), 5.0, "OFFBOARD (signed)", tick=send)
        _until(lambda: v.arm(True), 3.0, "armed (signed)", tick=send)
        _until(lambda: np.linalg.norm(ap.pos - target) < 0.2, 15.0, "target reached", tick=send)
        before = dict(ep.signing_counts())
        assert before["signed_ok"] > 0 and before["unsigned_rejected"] == 0 and before["badsig_rejected"] == 0
        attackers = [_attacker(ep.port, None), _attacker(ep.port, os.urandom(32), future_s=3600.0)]
        for _ in range(5):
            for c in attackers:
                _attack(c)
            send()
            time.sleep(0.05)
        t_end = time.monotonic() + 2.0  # the companion flies on (offboard would fail safe after 1 s unheard)
        while time.monotonic() < t_end:
            send()
            time.sleep(0.05)
        after = ep.signing_counts()
        assert after["unsigned_rejected"] - before["unsigned_rejected"] == 15  # 5 x 3 unsigned, all refused
        assert after["badsig_rejected"] - before["badsig_rejected"] == 15  # 5 x 3 wrong-key, all refused
        assert after["signed_ok"] > before["signed_ok"] + 40  # the genuine companion still heard
        assert ap.armed and ap.mode == px4.OFFBOARD and ap.counts["failsafes"] == 0
        assert np.linalg.norm(ap.pos - target) < 0.2  # the spoofed setpoint was never flown
        assert ap.counts["disarms"] == 0
        assert v.stats.extra["rejections"] == 0
        assert v.conn.mav.signing.goodsig_count > 0  # the autopilot's telemetry was signed and checked
    finally:
        for c in attackers:
            c.close()
        if v is not None:
            v.close()
        flag.requested = True
        th.join(5.0)
        fleet.close()


def test_unsigned_companion_gets_nothing_done(tmp_path):
    """A companion without the key: the autopilot never arms or changes mode for it."""
    key = write_key(tmp_path / "uav0.key")
    port = free_ports(1, udp=True)[0]
    fleet = Fleet(np.zeros((1, 3)), "px4", remotes=[("127.0.0.1", port)], sysids=[1], signing_keys=[key])
    flag = SimpleNamespace(requested=False)
    th = threading.Thread(target=fleet.run, args=(flag,), daemon=True)
    th.start()
    v = None
    try:
        v = MavlinkVehicle(f"udpin:127.0.0.1:{port}", 1)  # no key: it still hears the (signed) telemetry
        _until(lambda: v.link_up() and v.has_position, 5.0, "telemetry")
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            v.send(_sp([0.0, 0.0, 2.0]))
            v.arm(True)
            time.sleep(0.05)
        ap = fleet.autopilots[0]
        assert not ap.armed and ap.counts["setpoints"] == 0 and ap.counts["arms"] == 0
        assert fleet.endpoints[0].signing_counts()["unsigned_rejected"] >= 40
    finally:
        if v is not None:
            v.close()
        flag.requested = True
        th.join(5.0)
        fleet.close()
