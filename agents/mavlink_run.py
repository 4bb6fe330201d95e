"""A :class:`~agents.mavlink_vehicle.MavlinkVehicle` in a swarm run: the swarm's tick, and the take-off to the start.

Ticks. The agent controls once per swarm tick ``k`` (``nmpc.dt``), not once per MAVLink message: the
autopilot streams LOCAL_POSITION_NED at 50 Hz, the swarm ticks at 20 Hz. :class:`TickedVehicle` takes k and
t from the swarm clock on the bus (``SimClock``; lockstep is not possible with a real-time autopilot) and
pairs each new tick with the newest MAVLink state (the position and velocity the autopilot reported last,
in the common ENU frame). Older clock ticks still queued are skipped (counted in ``stats.skipped`` with the
skipped MAVLink states). A tick while the autopilot is silent (no LOCAL_POSITION_NED for :data:`STALE_S`,
10 periods at 50 Hz) gets no state, so the agent declares the vehicle lost after ``agent.vehicle_lost_after_s`` and stops
commanding, as with the bus sim.

Start-up (:func:`for_run`). The autopilots boot on the ground, disarmed, and the scenario starts in the air,
so before the agent declares itself ready its vehicle flies to the scenario's start position ``x0``.
An agent that starts while its vehicle is already flying (a restarted agent: the autopilot holds in its
offboard-loss failsafe, or flies GUIDED's last target) never flies to ``x0``, which may lie across the
formation: it streams its vehicle's current position, takes OFFBOARD / GUIDED back and rejoins from there.
From the ground:
PX4: setpoints at ``x0`` streamed (``vehicle.prestream_s``) -> OFFBOARD -> arm -> fly there; ArduPilot: GUIDED ->
arm -> ``NAV_TAKEOFF`` to x0's height -> setpoints at ``x0``. Until the agent's first own setpoint a keep-alive
thread streams the ``x0`` setpoint at 20 Hz (otherwise PX4 leaves OFFBOARD after COM_OF_LOSS_T while the
neighbours are still taking off); from then on only the agent streams, so a dead agent trips the
autopilot's offboard-loss failsafe as it must.

Stall guard. An agent that is alive but gets no tick (its swarm clock late or lost: a lossy plan link, a
router outage) sends no setpoint, and an autopilot flies the last one it got, velocity and acceleration
feed-forward included, for ``COM_OF_LOSS_T`` (1 s) before its failsafe: measured over a 40 % lossy zenoh link,
a last setpoint of a catching-up plan took its UAV from 1.4 to 6.3 m/s and within 0.31 m of a neighbour, and
PX4 then latched in Hold (1.67 m past its hold point) for the rest of the run. So once the agent has sent
nothing for :data:`HOLD_AFTER_S` while its autopilot still talks (a position younger than :data:`STALE_S`), the
vehicle's thread streams a braking setpoint at 20 Hz until the agent sends again: :func:`brake_setpoint`, a
stop at :data:`BRAKE_ACC` along the velocity it had (position, velocity and acceleration of the ramp), then
its stopping point with zero velocity. Logged; counted in ``stall_holds``; ``stall_hold_worst_m`` is the
vehicle's largest distance from that braking path and hold point, ``stall_hold_travel_m`` its largest
distance from where the hold began (both from its autopilot's LOCAL_POSITION_NED). The autopilot stays in
OFFBOARD / GUIDED, brakes at once and the agent takes over again where it stopped. Why a ramp and not a
position step at the hold's start: measured over the 40 % lossy zenoh link (``swarmrt eval faults --only
mavlink-net``), a step demanded at 2.3 m/s was flown by the PX4-like cascade 0.72 m past the point, then
0.35 m back the other way (its velocity integrator), 0.85-1.59 m from the point over a run; a ramp with
feed-forward the cascade follows without lag. A dead agent's thread is dead too, and a silent autopilot gets
nothing: both fail safe as before.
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
from swarmrt.mavlink_codec import read_key

log = logging.getLogger(__name__)

START_TOL_M = 0.2  # the start position is reached within this [m] ...
START_SPEED = 0.2  # ... at most this fast [m/s]
KEEPALIVE_S = 0.05
STALE_S = 0.2  # a MAVLink position older than this [s] is not paired with a new tick
HOLD_AFTER_S = (
    0.25  # the agent silent this long [s] while its autopilot talks: the vehicle is held where it is
)


BRAKE_ACC = 4.0  # [m/s^2] the stall hold's deceleration (PX4's MPC_ACC_HOR_MAX default is 5)
LEAD_S = 0.3  # a setpoint's position at most max_speed * this [s] from the vehicle's


def limit_setpoint(sp: Setpoint, pos: np.ndarray, vel: np.ndarray, v_max: float) -> Setpoint:
    """``sp`` as sent to an autopilot no faster than ``v_max`` [m/s], from the vehicle at ``pos``, ``vel`` (3,)
    world ENU: the velocity feed-forward scaled to ``v_max``; the acceleration feed-forward's component along
    the vehicle's velocity cut while the vehicle flies at 0.9 ``v_max`` or more (a setpoint's acceleration is
    flown until the next one: a stale one speeds the vehicle past its velocity setpoint by about a / Kv);
    the position at most ``v_max * LEAD_S`` from the vehicle's (the cascade adds Kp times that lead to the
    velocity). Measured without it over a 40 % lossy zenoh link (``swarmrt eval faults --only mavlink-net``):
    a UAV catching up on its reference flew 8-9 m/s and passed a neighbour 0.29 m apart."""
    v, a, p = np.asarray(sp.vel, float), np.asarray(sp.acc, float), np.asarray(sp.pos, float)
    speed = float(np.linalg.norm(v))
    if speed > v_max:
        v = v * (v_max / speed)
    now = float(np.linalg.norm(vel))
    if now >= 0.9 * v_max:
        u = np.asarray(vel, float) / now
        push = float(a @ u)
        if push > 0.0:
            a = a - push * u
    lead, reach = p - pos, v_max * LEAD_S
    dist = float(np.linalg.norm(lead))
    if dist > reach:
        p = pos + lead * (reach / dist)
    if v is sp.vel and a is sp.acc and p is sp.pos:
        return sp
    return Setpoint(sp.k, sp.t, sp.force, a, p, v, sp.plan, sp.status, sp.solve_ms)


def _hold_setpoint(pos: np.ndarray, vel=None, acc=None, status: str = "startup") -> Setpoint:
    z3 = np.zeros(3)
    v, a = (z3 if x is None else np.asarray(x, float) for x in (vel, acc))
    return Setpoint(-1, 0.0, z3, a, np.asarray(pos, float), v, np.full((1, 6), np.nan), status, 0.0)


def brake_setpoint(p0: np.ndarray, v0: np.ndarray, t: float, acc: float = BRAKE_ACC) -> Setpoint:
    """The stall hold's setpoint ``t`` [s] after it began at position ``p0`` (3,) [m] and velocity ``v0`` (3,)
    [m/s]: a constant deceleration ``acc`` [m/s^2] along ``v0`` to the stopping point ``p0 + v0 |v0| / (2
    acc)``, reached at ``|v0| / acc``, held from then on (zero velocity and acceleration)."""
    p0, v0 = np.asarray(p0, float), np.asarray(v0, float)
    speed = float(np.linalg.norm(v0))
    t_stop = speed / acc
    if speed < 1e-6 or t >= t_stop:
        return _hold_setpoint(p0 + v0 * t_stop / 2.0, status="stall-hold")
    u = v0 / speed
    pos = p0 + v0 * t - 0.5 * acc * t * t * u
    return _hold_setpoint(pos, v0 - acc * t * u, -acc * u, status="stall-hold")


class TickedVehicle:
    """``mv`` on the swarm clock of ``swarm`` on ``bus`` (see the module docstring)."""

    holds_force = False  # position/velocity setpoints, and its own stall hold (agents.vehicle.Vehicle)

    def __init__(self, mv: MavlinkVehicle, bus: Bus, swarm: str, max_speed: float = 8.0) -> None:
        self.mv = mv
        self.max_speed = float(max_speed)  # [m/s] limit_setpoint's v_max
        self.speed_limited = 0  # setpoints limit_setpoint changed
        self.stats = mv.stats
        self.clock = bus.subscribe(keys.clock(swarm), SimClock, capacity=8)
        self._last: VehicleState | None = None
        self._k = -1
        self._keepalive: threading.Thread | None = None
        self._agent_sent = threading.Event()
        self._closed = threading.Event()
        self._last_send = time.monotonic()
        self.stall_holds = 0  # stall-guard episodes (module docstring)
        self.stall_hold_worst_m = 0.0  # the vehicle's largest distance from a stall hold's path / point [m]
        self.stall_hold_travel_m = 0.0  # ... and from where a stall hold began [m]
        self._sent = 0  # the agent's own setpoints (the keep-alive's are in mv.stats.setpoints only)
        self._sent_t: tuple[float, float] | None = None  # monotonic time of the first and the newest

    def state(self, timeout_s: float = 0.0) -> VehicleState | None:
        got = self.clock.drain()
        if not got and timeout_s > 0:
            one = self.clock.recv(timeout=timeout_s)
            got = [] if one is None else [one, *self.clock.drain()]
        if (s := self.mv.state()) is not None:
            self._last = s
        got = [c for _, c, _ in got if c.k > self._k]
        if not got or self._last is None or self.mv.position_age() > STALE_S:
            return None  # no new tick, or the autopilot silent: never a stale state on a new tick
        self.stats.skipped += len(got) - 1
        c = got[-1]
        self._k = c.k
        s = self._last
        return VehicleState(c.k, c.t, s.pos, s.vel, s.acc, self.mv.health())

    def send(self, setpoint: Setpoint) -> None:
        self._last_send = time.monotonic()
        self._agent_sent.set()
        n = self.mv.stats.setpoints
        s = self._last
        if s is not None:
            limited = limit_setpoint(setpoint, s.pos, s.vel, self.max_speed)
            self.speed_limited += limited is not setpoint
            setpoint = limited
        self.mv.send(setpoint)
        if self.mv.stats.setpoints > n:
            now = time.monotonic()
            self._sent += 1
            self._sent_t = (self._sent_t[0] if self._sent_t else now, now)

    def report(self) -> dict[str, float]:
        """The vehicle's counters for the agent's final report (``AgentReport.vehicle_counts``): the agent's
        own ``setpoints`` and their ``setpoint_hz`` (first to newest), ``setpoints_total`` (with the start-up
        keep-alive's), ``acks``, ``rejections`` (COMMAND_ACK not ACCEPTED), ``mode_changes`` (heartbeat),
        ``failsafes`` (the mode asked for left unasked), ``link_losses`` (heartbeat older than its timeout),
        ``setpoints_invalid``, ``send_errors``, ``states``, ``skipped``, ``decode_errors``."""
        st, (t0, t1) = self.mv.stats, self._sent_t or (0.0, 0.0)
        out = {k: float(v) for k, v in st.extra.items() if k != "overwritten"}
        out |= {"setpoints": float(self._sent), "setpoints_total": float(st.setpoints),
                "setpoint_hz": (self._sent - 1) / (t1 - t0) if t1 > t0 else 0.0,
                "states": float(st.states), "skipped": float(st.skipped), "stall_holds": float(self.stall_holds),
                "stall_hold_worst_m": self.stall_hold_worst_m, "stall_hold_travel_m": self.stall_hold_travel_m,
                "speed_limited": float(self.speed_limited),
                "decode_errors": float(st.decode_errors)}  # fmt: skip
        sg = self.mv.conn.mav.signing
        if sg.secret_key is not None:  # MAVLink 2 signing: what the agent refused
            out |= {
                "unsigned_rejected": float(sg.reject_count - sg.badsig_count),
                "badsig_rejected": float(sg.badsig_count),
            }
        return out

    def request_mode(self, mode: VehicleMode) -> bool:
        return self.mv.request_mode(mode)

    def arm(self, armed: bool) -> bool:
        return self.mv.arm(armed)

    def link_up(self) -> bool | None:
        return self.mv.link_up()

    def finish(self) -> None:
        """The agent's run is over (done or stopped): no stall hold from now on. The agent stops commanding,
        so its autopilot's own offboard-loss failsafe holds the vehicle, and nothing is sent after the agent's
        final report (whose setpoint counts the autopilot's must equal)."""
        self._closed.set()
        self._agent_sent.set()

    def close(self) -> None:
        self.finish()
        if self._keepalive is not None and self._keepalive.ident is not None:  # started (not before take-off)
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
        until(lambda: mv.has_origin, "HOME_POSITION (vehicle.geo_origin)")
        until(lambda: mv.params_written, f"writing {', '.join(mv.set_params)}")
        if mv.in_air:
            self._take_over(until)
            return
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

    def _take_over(self, until) -> None:
        """The vehicle is already flying: hold it where it is and take the offboard mode back (a restart)."""
        mv = self.mv
        here = mv.state(timeout_s=1.0)
        if here is None:
            raise TimeoutError(f"sys{mv.sysid}: no position of the flying vehicle")
        log.warning("sys%d: the vehicle is already flying (armed, in the air at %s m): holding it there and "
                    "taking over, not flying to the start", mv.sysid, np.round(here.pos, 2).tolist())  # fmt: skip
        sp = _hold_setpoint(here.pos)
        self._keepalive = threading.Thread(target=self._stream, args=(sp,), name="mav-keepalive", daemon=True)
        self._keepalive.start()
        until(lambda: mv.request_mode("offboard"), "OFFBOARD" if mv.is_px4() else "GUIDED")
        log.info("sys%d: took over in the air, %s mode", mv.sysid, "OFFBOARD" if mv.is_px4() else "GUIDED")

    def _stream(self, sp: Setpoint) -> None:
        """The start-up keep-alive (``sp`` at 20 Hz until the agent's first setpoint), then the stall guard."""
        while not self._agent_sent.wait(KEEPALIVE_S):
            self.mv.send(sp)
        mv, hold, path = self.mv, None, None  # hold: (start time, p0, v0); path: the setpoint last sent
        while not self._closed.wait(KEEPALIVE_S):
            now = time.monotonic()
            quiet, here, vel = now - self._last_send, mv.position(), mv.velocity()
            if quiet < HOLD_AFTER_S or mv.position_age() > STALE_S or here is None or vel is None:
                if hold is not None and quiet < HOLD_AFTER_S:
                    log.info("sys%d: the agent commands again: stall hold ended (worst %.2f m from its braking "
                             "path, %.2f m from where it began)", mv.sysid, self.stall_hold_worst_m,
                             self.stall_hold_travel_m)  # fmt: skip
                    hold = None
                continue
            if hold is None:
                hold, path = (now, here, vel), None
                self.stall_holds += 1
                stop = brake_setpoint(here, vel, np.inf).pos
                log.warning("sys%d: no setpoint from the agent for %.2f s while the autopilot talks: braking from "
                            "%.1f m/s at %s m to hold at %s m", mv.sysid, quiet, float(np.linalg.norm(vel)),
                            np.round(here, 2).tolist(), np.round(stop, 2).tolist())  # fmt: skip
            if path is not None:  # the position that setpoint asked for, against the newest one
                self.stall_hold_worst_m = max(self.stall_hold_worst_m, float(np.linalg.norm(here - path.pos)))
            self.stall_hold_travel_m = max(self.stall_hold_travel_m, float(np.linalg.norm(here - hold[1])))
            path = brake_setpoint(hold[1], hold[2], now - hold[0])
            mv.send(path)


def for_run(bus: Bus, cfg: RunConfig, uav: int, url: str | None = None, home=None) -> TickedVehicle:
    """UAV ``uav``'s autopilot per ``cfg.vehicle``, flown to its start position (blocks until there).
    ``url`` and ``home`` (its LOCAL_NED origin, world ENU [m]) come from the per-drone file when given."""
    v = cfg.vehicle
    if cfg.clock != "realtime":
        raise ValueError("vehicle.backend: mavlink needs clock: realtime (autopilots run on the wall clock)")
    sc = cfg.build_scenario()
    x0 = np.asarray(sc.x0(), dtype=float)
    home = v.homes(x0)[uav] if home is None else np.asarray(home, dtype=float)
    guided_timeout = v.flavour == "ardupilot" and v.guid_timeout_s is not None
    mv = MavlinkVehicle(
        url or v.url_for(uav),
        v.sysid_base + uav,
        home,
        rate_hz=v.rate_hz,
        prestream_s=v.prestream_s,
        heartbeat_timeout_s=v.heartbeat_timeout_s,
        geo_origin=v.geo_origin,
        signing_key=read_key(v.key_file(uav)) if v.signing_key_file else None,
        set_params={**v.params, **({"GUID_TIMEOUT": v.guid_timeout_s} if guided_timeout else {})},
    )
    tv = TickedVehicle(mv, bus, cfg.swarm, max_speed=v.max_speed_mps)
    try:
        tv.fly_to_start(x0[uav, :3], cfg.sim.startup_timeout_s)
    except BaseException:
        tv.close()
        raise
    return tv
