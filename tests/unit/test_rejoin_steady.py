"""The agent back from a vehicle loss in flight (agents.process: ``agent.rejoin_steady_s``): a force-holding
vehicle (the simulator) is left to its failsafe until the link was steady that long, a setpoint vehicle
(MAVLink) is held in mode hold; each further loss restarts the wait; an operator's mode meanwhile stays."""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np

from agents.process import AgentProcess
from agents.vehicle import VehicleState
from swarmrt.config import load_config


class _Agent:
    def __init__(self) -> None:
        self.mode, self.changes = "fly", []

    def set_mode(self, mode, t, pos, why="request") -> None:
        if mode != self.mode:
            self.mode = mode
            self.changes.append((mode, t, tuple(pos)))


def _proc(holds_force: bool, steady: float = 2.0, clock: str = "realtime"):
    cfg = load_config(None, [f"agent.rejoin_steady_s={steady}", f"clock={clock}"])
    return SimpleNamespace(cfg=cfg, agent=_Agent(), _holds_force=holds_force, _steady_at=None, _link_holds=0)


def _state(t: float) -> VehicleState:
    return VehicleState(int(t / 0.05), t, np.array([1.0, 2.0, 3.0]), np.zeros(3), np.zeros(3), "ok")


def _over(p) -> None:
    p._steady_at = time.monotonic() - 1e-3


def test_a_force_vehicle_is_left_to_its_failsafe_until_steady():
    p, now = _proc(True), time.monotonic()
    AgentProcess._hold_until_steady(p, _state(4.0), now)
    assert p._link_holds == 1 and p.agent.mode == "fly"  # its mission is kept; it just sends nothing
    assert AgentProcess._waiting_for_steady(p, _state(4.2))
    AgentProcess._hold_until_steady(p, _state(5.0), now + 1.0)  # lost again meanwhile: the wait starts again
    assert p._steady_at == now + 3.0 and p._link_holds == 1
    _over(p)
    assert not AgentProcess._waiting_for_steady(p, _state(4.2)) and p._steady_at is None


def test_a_setpoint_vehicle_is_held_where_it_is_then_flies_on():
    p = _proc(False)
    AgentProcess._hold_until_steady(p, _state(4.0), time.monotonic())
    assert p.agent.mode == "hold" and p.agent.changes[0] == ("hold", 4.0, (1.0, 2.0, 3.0))
    assert not AgentProcess._waiting_for_steady(p, _state(4.2))  # commanded: the hold setpoints
    AgentProcess._waiting_for_steady(p, _state(4.5))
    assert p.agent.mode == "hold"  # not steady yet
    _over(p)
    AgentProcess._waiting_for_steady(p, _state(7.0))
    assert p.agent.mode == "fly" and p._steady_at is None


def test_an_operators_mode_meanwhile_stays():
    p = _proc(False)
    AgentProcess._hold_until_steady(p, _state(4.0), time.monotonic())
    p.agent.mode = "land"  # a ModeRequest while it waited
    _over(p)
    AgentProcess._waiting_for_steady(p, _state(7.0))
    assert p.agent.mode == "land"


def test_zero_flies_on_at_once():
    for holds in (True, False):
        p = _proc(holds, 0.0)
        AgentProcess._hold_until_steady(p, _state(4.0), time.monotonic())
        assert (
            p.agent.mode == "fly"
            and p._link_holds == 0
            and not AgentProcess._waiting_for_steady(p, _state(4.2))
        )


def test_lockstep_never_holds_for_it():
    """A lockstep sim waits for every command: no state is late there, and an agent sending nothing would stall
    the sim for its lockstep timeout every tick."""
    for holds in (True, False):
        p = _proc(holds, clock="lockstep")
        assert not AgentProcess._hold_until_steady(p, _state(4.0), time.monotonic())
        assert (
            p.agent.mode == "fly"
            and p._steady_at is None
            and not AgentProcess._waiting_for_steady(p, _state(4.2))
        )
