"""The Vehicle contract: ENU/NED, the sim vehicle's translation, and newest-state reads."""

import numpy as np

from agents.sim_vehicle import SimBusVehicle, command_for, vehicle_state
from agents.vehicle import Setpoint, Vehicle, VehicleStats
from bus_schemas import Command, DroneState, Header, pack, unpack
from swarmrt.frames import enu_to_ned, ned_to_enu


def test_enu_ned_round_trip_and_axes():
    v = np.array([[1.0, 2.0, 3.0], [-4.0, 5.5, -6.0]])
    np.testing.assert_array_equal(enu_to_ned(v), [[2.0, 1.0, -3.0], [5.5, -4.0, 6.0]])
    np.testing.assert_array_equal(ned_to_enu(enu_to_ned(v)), v)
    np.testing.assert_array_equal(ned_to_enu(np.array([0.0, 0.0, -2.0])), [0.0, 0.0, 2.0])  # 2 m up


def _state(k: int) -> DroneState:
    return DroneState(
        header=Header(src="sim", seq=k, stamp=0.05 * k), uav=1, k=k, t=0.05 * k,
        pos=(1.0, 2.0, 3.0 + k), vel=(0.1, 0.0, 0.0), acc=(0.0, 0.0, 0.0),
    )  # fmt: skip


def test_translation_is_exact_and_the_command_decodes():
    s = vehicle_state(_state(4))
    assert (s.k, s.t, s.health) == (4, 0.2, "ok")
    np.testing.assert_array_equal(s.x, [1.0, 2.0, 7.0, 0.1, 0.0, 0.0])
    sp = Setpoint(4, 0.2, np.array([0.0, 0.1, 9.81]), np.zeros(3), s.pos, s.vel, np.zeros((3, 6)), "ok", 0.3)
    cmd = unpack(pack(command_for(sp, 1, "uav1")), Command)  # validated at decode
    assert (cmd.uav, cmd.k, cmd.t, cmd.force, cmd.status) == (1, 4, 0.2, (0.0, 0.1, 9.81), "ok")
    assert cmd.header.src == "uav1" and cmd.header.seq == 4


class _Sub:
    """A ring subscription stand-in: queued states, drained oldest first."""

    def __init__(self, states):
        self.q, self.decode_errors, self.overwritten = list(states), 2, 0

    def drain(self):
        out, self.q = [("k", s, 0.0) for s in self.q], []
        return out

    def recv(self, timeout=None):
        return ("k", self.q.pop(0), 0.0) if self.q else None

    def close(self):
        pass


def test_state_is_always_the_newest_and_skips_are_counted():
    veh = SimBusVehicle.__new__(SimBusVehicle)  # no bus: the read logic alone
    veh.uav, veh.src, veh.stats, veh._closed = 1, "uav1", VehicleStats(), False
    veh.sub = _Sub([_state(k) for k in range(5)])
    got = veh.state(timeout_s=0.01)
    assert got.k == 4  # never the oldest of a backlog
    assert (veh.stats.states, veh.stats.skipped, veh.stats.decode_errors) == (1, 4, 2)
    assert veh.state(timeout_s=0.01) is None
    assert isinstance(veh, Vehicle)
