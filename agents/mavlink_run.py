"""A :class:`~agents.mavlink_vehicle.MavlinkVehicle` in a swarm run: the swarm's tick, and the take-off to the start.

Ticks. The agent controls once per swarm tick ``k`` (``nmpc.dt``), not once per MAVLink message: the
autopilot streams LOCAL_POSITION_NED at 50 Hz, the swarm ticks at 20 Hz. :class:`TickedVehicle` takes k and
t from the swarm clock on the bus (``SimClock``; lockstep is not possible with a real-time autopilot) and
pairs each new tick with the newest MAVLink state (the position and velocity the autopilot reported last,
in the common ENU frame). Older clock ticks still queued are skipped (counted in ``stats.skipped`` with the
skipped MAVLink states).

Start-up (:func:`for_run`). The autopilots boot on the ground, disarmed, and the scenario starts in the air,
so before the agent declares itself ready its vehicle flies to the scenario's start position ``x0``:
PX4: setpoints at ``x0`` streamed (``vehicle.prestream_s``) -> OFFBOARD -> arm -> fly there; ArduPilot: GUIDED ->
arm -> ``NAV_TAKEOFF`` to x0's height -> setpoints at ``x0``. Until the agent's first own setpoint a keep-alive
thread streams the ``x0`` setpoint at 20 Hz (otherwise PX4 leaves OFFBOARD after COM_OF_LOSS_T while the
neighbours are still taking off); from then on only the agent streams, so a dead agent trips the
autopilot's offboard-loss failsafe as it must.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from agents.mavlink_vehicle import MavlinkVehicle
from agents.vehicle import Setpoint, VehicleMode, VehicleState
from bus_schemas import SimClock, keys
from swarmrt.bus import Bus
from swarmrt.config import RunConfig

log = logging.getLogger(__name__)

START_TOL_M = 0.2  # the start position is reached within this [m] ...
START_SPEED = 0.2  # ... at most this fast [m/s]
KEEPALIVE_S = 0.05


def _hold_setpoint(pos: np.ndarray) -> Setpoint:
    z3 = np.zeros(3)
    return Setpoint(-1, 0.0, z3, z3, np.asarray(pos, float), z3, np.full((1, 6), np.nan), "startup", 0.0)


class TickedVehicle:
    """``mv`` on the swarm clock of ``swarm`` on ``bus`` (see the module docstring)."""

    def __init__(self, mv: MavlinkVehicle, bus: Bus, swarm: str) -> None:
        self.mv = mv
        self.stats = mv.stats
        self.clock = bus.subscribe(keys.clock(swarm), SimClock, capacity=8)
        self._last: VehicleState | None = None
        self._k = -1
        self._keepalive: threading.Thread | None = None
        self._agent_sent = threading.Event()

    def state(self, timeout_s: float = 0.0) -> VehicleState | None:
        got = self.clock.drain()
        if not got and timeout_s > 0:
            one = self.clock.recv(timeout=timeout_s)
            got = [] if one is None else [one, *self.clock.drain()]
        if (s := self.mv.state()) is not None:
            self._last = s
        got = [c for _, c, _ in got if c.k > self._k]
        if not got or self._last is None:
            return None
        self.stats.skipped += len(got) - 1
        c = got[-1]
        self._k = c.k
        s = self._last
        return VehicleState(c.k, c.t, s.pos, s.vel, s.acc, self.mv.health())

    def send(self, setpoint: Setpoint) -> None:
        self._agent_sent.set()
        self.mv.send(setpoint)

    def request_mode(self, mode: VehicleMode) -> bool:
        return self.mv.request_mode(mode)

    def arm(self, armed: bool) -> bool:
        return self.mv.arm(armed)

    def link_up(self) -> bool | None:
        return self.mv.link_up()

    def close(self) -> None:
        self._agent_sent.set()
        if self._keepalive is not None:
            self._keepalive.join(1.0)
        self.clock.close()
        self.mv.close()

    # ------------------------------------------------------------------ start-up
    def fly_to_start(self, x0: np.ndarray, timeout_s: float) -> None:
        """Take off and fly to ``x0`` (3,) world ENU [m]; raises TimeoutError naming the step that failed."""
        mv, sp = self.mv, _hold_setpoint(x0)
        self._keepalive = threading.Thread(target=self._stream, args=(sp,), name="mav-keepalive", daemon=True)
        end = time.monotonic() + timeout_s

        def until(pred, what: str) -> None:
            while not pred():
                if time.monotonic() > end:
                    raise TimeoutError(f"sys{mv.sysid}: {what} not done after {timeout_s:.0f} s")
                time.sleep(0.05)

        until(lambda: mv.link_up(), "autopilot heartbeat")
        until(lambda: mv.has_position, "LOCAL_POSITION_NED")
        if mv.is_px4():
            self._keepalive.start()
            until(lambda: mv.request_mode("offboard"), "OFFBOARD")
            until(lambda: mv.arm(True), "arming")
        else:
            until(lambda: mv.request_mode("offboard"), "GUIDED")
            until(lambda: mv.arm(True), "arming")
            here = mv.state(timeout_s=1.0)
            alt = float(x0[2] - (here.pos[2] if here is not None else mv.origin[2]))
            until(lambda: mv.takeoff(alt), "NAV_TAKEOFF")
            until(
                lambda: (s := mv.state(timeout_s=0.2)) is not None and s.pos[2] > x0[2] - START_TOL_M,
                "takeoff",
            )
            self._keepalive.start()

        def there() -> bool:
            s = mv.state(timeout_s=0.2)
            return (
                s is not None
                and np.linalg.norm(s.pos - x0) < START_TOL_M
                and np.linalg.norm(s.vel) < START_SPEED
            )

        until(there, f"reaching the start position {np.round(x0, 2).tolist()}")
        log.info(
            "sys%d: at the start position, %s mode, armed", mv.sysid, "OFFBOARD" if mv.is_px4() else "GUIDED"
        )

    def _stream(self, sp: Setpoint) -> None:
        while not self._agent_sent.wait(KEEPALIVE_S):
            self.mv.send(sp)


def for_run(bus: Bus, cfg: RunConfig, uav: int) -> TickedVehicle:
    """UAV ``uav``'s autopilot per ``cfg.vehicle``, flown to its start position (blocks until there)."""
    v = cfg.vehicle
    if cfg.clock != "realtime":
        raise ValueError("vehicle.backend: mavlink needs clock: realtime (autopilots run on the wall clock)")
    sc = cfg.build_scenario()
    x0 = np.asarray(sc.x0(), dtype=float)
    home = v.homes(x0)[uav]
    mv = MavlinkVehicle(
        v.url_for(uav),
        v.sysid_base + uav,
        home,
        rate_hz=v.rate_hz,
        prestream_s=v.prestream_s,
        heartbeat_timeout_s=v.heartbeat_timeout_s,
    )
    tv = TickedVehicle(mv, bus, cfg.swarm)
    try:
        tv.fly_to_start(x0[uav, :3], cfg.sim.startup_timeout_s)
    except BaseException:
        tv.close()
        raise
    return tv
