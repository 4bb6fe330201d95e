"""A shared geodetic origin (``vehicle.geo_origin``): the agent's ``MavlinkVehicle`` takes each autopilot's
LOCAL_NED origin from its HOME_POSITION (flat earth about the swarm's geodetic origin), not from a per-drone
offset. Two simulated PX4 autopilots whose homes differ by (5, -3, 0.4) m, a geodetic origin away from the
default, the agents given a deliberately wrong offset."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

from agents.mavlink_vehicle import MavlinkVehicle
from sim.mavlink.fleet import Fleet
from swarmrt.mavlink_codec import enu_from_geodetic, geodetic
from swarmrt.run.launch import free_ports

pytestmark = pytest.mark.integration
GEO = (-35.363262, 149.165237, 584.0)  # lat, lon [deg], alt [m AMSL] of world ENU's origin
HOMES = np.array([[2.0, 1.0, 0.0], [7.0, -2.0, 0.4]])  # world ENU [m]


def test_flat_earth_round_trip():
    for enu in ([0.0, 0.0, 0.0], [250.0, -120.0, 30.0], [-3.5, 7.25, -1.0]):
        np.testing.assert_allclose(enu_from_geodetic(GEO, *geodetic(GEO, np.array(enu))), enu, atol=1e-6)


def test_origins_from_home_position_with_a_shared_geodetic_origin():
    ports = free_ports(2, udp=True)
    fleet = Fleet(HOMES, "px4", remotes=[("127.0.0.1", p) for p in ports], sysids=[1, 2], origin=GEO)
    flag = SimpleNamespace(requested=False)
    th = threading.Thread(target=fleet.run, args=(flag,), daemon=True)
    th.start()
    vs: list[MavlinkVehicle] = []
    try:
        wrong = (100.0, 100.0, 100.0)  # ignored: the origin comes from HOME_POSITION
        vs = [
            MavlinkVehicle(f"udpin:127.0.0.1:{p}", i + 1, wrong, geo_origin=GEO) for i, p in enumerate(ports)
        ]
        end = time.monotonic() + 5.0
        while not all(v.has_origin for v in vs):
            assert time.monotonic() < end, "no HOME_POSITION"
            time.sleep(0.05)
        for v, home in zip(vs, HOMES, strict=True):
            np.testing.assert_allclose(v.origin, home, atol=0.01)  # 1e-7 deg in HOME_POSITION: ~1 cm
            st = v.state(timeout_s=1.0)
            assert st is not None
            np.testing.assert_allclose(st.pos, fleet.autopilots[vs.index(v)].pos, atol=0.01)  # world truth
        d = vs[1].state(timeout_s=1.0).pos - vs[0].state(timeout_s=1.0).pos
        np.testing.assert_allclose(d, HOMES[1] - HOMES[0], atol=0.02)
    finally:
        for v in vs:
            v.close()
        flag.requested = True
        th.join(5.0)
        fleet.close()
