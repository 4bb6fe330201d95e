"""Every message on the swarm bus.

Frames and units everywhere: world ENU (x east, y north, z up), metres, seconds, m/s, m/s^2, newtons.
Times ``t``/``t0`` are on the swarm clock (sim time in lockstep, wall time in realtime); ``header.stamp`` is
the sender's clock at send time. Keys for each message are built in :mod:`bus_schemas.keys`.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from bus_schemas.base import (
    MAX_ARRAY_SAMPLES,
    MAX_STR_BYTES,
    FiniteFloat,
    Header,
    Message,
    NonNegFloat,
    Tick,
    UavId,
    Vec3,
    Vec3Array,
    WireModel,
)

Mode = Literal["idle", "fly", "land", "hold"]
"""Modes a supervisor can request."""
AgentMode = Literal["idle", "fly", "land", "hold", "estop"]
"""Modes an agent can report (the requestable ones plus the latched ``estop``)."""
Count = Annotated[int, Field(strict=True, ge=0)]
Counters = Annotated[dict[Annotated[str, Field(max_length=32)], NonNegFloat], Field(max_length=32)]
"""Named counters and rates of one vehicle (at most 32 names), e.g. ``{"setpoints": 600.0, "setpoint_hz": 20.0}``."""


class DroneState(Message):
    """True state of UAV ``uav`` at tick ``k`` (time ``t``), published by the sim each control tick.

    ``pos`` [m], ``vel`` [m/s], ``acc`` [m/s^2]: world ENU.
    """

    uav: UavId
    k: Tick
    t: FiniteFloat
    pos: Vec3
    vel: Vec3
    acc: Vec3


class Command(Message):
    """Control input of UAV ``uav`` for tick ``k`` (time ``t`` of the state it answers).

    ``force`` [N], world ENU, gravity NOT included (hover is ``(0, 0, m*g)``). ``status`` is the solver /
    safety status (e.g. ``"ok"``, ``"fallback"``, ``"failed"``); ``solve_ms`` the solve wall time [ms].
    """

    uav: UavId
    k: Tick
    t: FiniteFloat
    force: Vec3
    status: Annotated[str, Field(min_length=1, max_length=32)]
    solve_ms: NonNegFloat


class PlanBroadcast(Message):
    """Time-stamped predicted trajectory of UAV ``uav``: sample ``i`` is at absolute time ``t0 + i*dt``.

    ``t0`` [s] swarm clock, ``dt`` [s] > 0; ``pos`` (T, 3) [m], ``vel`` (T, 3) [m/s], world ENU,
    ``1 <= T <= MAX_ARRAY_SAMPLES``.
    """

    uav: UavId
    t0: FiniteFloat
    dt: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0.0)]
    pos: Vec3Array
    vel: Vec3Array

    @model_validator(mode="after")
    def _same_length(self) -> PlanBroadcast:
        if len(self.pos) != len(self.vel):
            raise ValueError(f"pos has {len(self.pos)} samples but vel has {len(self.vel)}")
        return self

    @property
    def n_samples(self) -> int:
        """Number of samples ``T``."""
        return len(self.pos)

    def to_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(t, pos, vel)``: absolute times (T,) [s], positions (T, 3) [m], velocities (T, 3) [m/s]."""
        t = self.t0 + self.dt * np.arange(len(self.pos), dtype=np.float64)
        return t, np.asarray(self.pos, dtype=np.float64), np.asarray(self.vel, dtype=np.float64)

    @classmethod
    def from_arrays(
        cls, header: Header, uav: int, t0: float, dt: float, pos: np.ndarray, vel: np.ndarray
    ) -> PlanBroadcast:
        """Build from ``pos``/``vel`` arrays of shape (T, 3) (any float dtype)."""
        p = np.asarray(pos, dtype=np.float64)
        v = np.asarray(vel, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or v.shape != p.shape or not 1 <= p.shape[0] <= MAX_ARRAY_SAMPLES:
            raise ValueError(
                f"pos/vel must both be (T, 3) with 1 <= T <= {MAX_ARRAY_SAMPLES}, got {p.shape} and {v.shape}"
            )
        return cls(
            header=header,
            uav=uav,
            t0=float(t0),
            dt=float(dt),
            pos=[tuple(r) for r in p.tolist()],
            vel=[tuple(r) for r in v.tolist()],
        )


class AgentStatus(Message):
    """Heartbeat of agent ``uav`` at tick ``k`` (time ``t``).

    ``tick_ms`` last tick's wall time [ms]; counters are cumulative since the agent started;
    ``neighbours_stale`` is the number of neighbours whose latest plan is stale right now;
    ``plans_received`` / ``plans_dropped_injected``: neighbour plans off the bus / dropped by link emulation;
    ``vehicle_lost``: no vehicle state for ``agent.vehicle_lost_after_s`` (the agent is not commanding; sent at
    once when it happens, ``k``/``t`` then the last state's).
    """

    uav: UavId
    k: Tick
    t: FiniteFloat
    mode: AgentMode
    tick_ms: NonNegFloat
    deadline_misses: Count
    solver_failures: Count
    decode_errors: Count
    neighbours_stale: Count
    plans_received: Count = 0
    plans_dropped_injected: Count = 0
    vehicle_lost: bool = False
    clock_offset_ms: FiniteFloat | None = None
    """The agent host's wall-clock offset to the supervisor's (theirs minus ours) [ms], NTP-style over the bus
    (:mod:`swarmrt.timesync`); None before the first exchange."""
    clock_rtt_ms: NonNegFloat | None = None
    """Round trip of the exchange that gave ``clock_offset_ms`` (the lowest of the recent ones) [ms]."""


class FormationMetrics(Message):
    """Live metrics from the supervisor at swarm time ``t`` [s].

    ``formation_err_m`` RMS of the formation constraint ``||p_i - p_j|| - d_ref_ij`` over pairs [m];
    ``tracking_err_m`` RMS reference-tracking error over UAVs [m]; ``min_separation_m`` smallest pairwise
    distance [m] (finite: with a single UAV publish a large sentinel, e.g. 1e6).
    """

    t: FiniteFloat
    formation_err_m: NonNegFloat
    tracking_err_m: NonNegFloat
    min_separation_m: NonNegFloat


class ModeRequest(Message):
    """Ask UAV ``target`` (or every UAV when ``None``) to switch to ``mode``."""

    target: UavId | None
    mode: Mode


class EStop(Message):
    """Emergency stop for every UAV; latched by agents. ``reason`` is free text for the logs."""

    reason: Annotated[str, Field(max_length=256)]


class SimClock(Message):
    """Lockstep clock tick from the sim: tick ``k`` starts at swarm time ``t`` [s]."""

    k: Tick
    t: FiniteFloat


class RunControl(Message):
    """Run life cycle from the sim: ``start`` (tick ``k`` = 0 about to be published) or ``done`` (last tick
    ``k`` at time ``t`` [s]); ``pid`` is the sim's OS process id (for the launcher's logs)."""

    event: Literal["start", "done"]
    k: Tick
    t: FiniteFloat
    pid: Count


class TimePing(Message):
    """One NTP-style exchange with the supervisor's clock (:mod:`swarmrt.timesync`); wall times
    (``time.time()``, s). A ping (``header.src`` the asker, ``to`` empty) carries ``t0``, its send time; the
    pong to ``to`` carries it back with ``t1`` (received) and ``t2`` (answered) on the supervisor's clock."""

    to: Annotated[str, Field(max_length=64)] = ""
    t0: FiniteFloat
    t1: FiniteFloat = 0.0
    t2: FiniteFloat = 0.0


class ConfigDigest(Message):
    """A process's run-config fingerprint (:mod:`swarmrt.fingerprint`) and, to name differing keys, its
    flattened config: ``flat`` is the JSON text of ``{dotted key: canonical JSON value}``. ``name`` is the
    process (``supervisor``, ``sim``, ``uav3``). The supervisor repeats its own about once a second (the
    reference); a refused process publishes its own before it exits."""

    name: Annotated[str, Field(min_length=1, max_length=64)]
    fingerprint: Annotated[str, Field(min_length=1, max_length=64)]
    flat: Annotated[str, Field(max_length=MAX_STR_BYTES)] = "{}"


OptMs = NonNegFloat | None


class LinkReport(WireModel):
    """Statistics of one incoming plan link ``src -> dst`` (UAV indices) over a run; not a message itself.

    ``sent`` by the sender's sequence numbers, ``received`` off the bus, ``delivered`` through the link
    emulator, ``dropped_injected`` by it, ``lost_real`` = sent - received; latencies [ms], None if empty:
    ``latency_ms_*`` the emulated delay (stamp to release), ``real_latency_ms_*`` the transport's (the
    receiver's wall clock at arrival minus the sender's ``header.wall``, on two hosts' clocks, uncorrected).
    """

    src: UavId
    dst: UavId
    sent: Count
    received: Count
    delivered: Count
    dropped_injected: Count
    lost_real: Count
    latency_ms_median: OptMs
    latency_ms_p99: OptMs
    real_latency_ms_median: FiniteFloat | None = None  # may be < 0 across hosts before the clock correction
    real_latency_ms_p99: FiniteFloat | None = None


class AgentReport(Message):
    """Final report of agent ``uav`` (OS process ``pid``) at the end of a run.

    Timings [ms] are None when nothing was measured (``tick_ms_*`` wall time, ``tick_cpu_ms_*`` CPU time of
    the agent's thread per tick, ``step_cpu_ms_*`` the same for the ``NmpcController.step`` call within it); counters are totals over the run; ``peak_rss_mb`` is
    the process's peak resident memory [MiB]; ``links`` has one entry per incoming neighbour link.
    Neighbour plans: ``never_heard`` the neighbours not one plan of which reached the controller by the end,
    ``unheard_neighbour_ticks`` neighbour-ticks flown without any plan of that neighbour, ``plans_other_epoch``
    plans of a sender epoch other than the accepted one (old, forged or not yet confirmed), ``plans_implausible``
    plans from the future of the receiver's clock or whose seq ran ahead of their t0, ``neighbour_restarts``
    epoch changes of neighbours (see ``agents.inbox``).
    Reading newest-first: ``states_skipped`` vehicle states superseded by a newer one before the agent read
    them, ``bus_overwritten`` samples lost to a full receive ring. Loss of the vehicle (no state for
    ``agent.vehicle_lost_after_s``): ``vehicle_lost_events`` how often, ``vehicle_lost_s`` wall time in total,
    ``setpoints_while_lost`` setpoints sent meanwhile (0: the agent stops commanding), ``rejoin_holds`` how
    often it held, back from a loss in flight, until its vehicle had answered ``agent.rejoin_steady_s``.
    ``src_mismatch_dropped``: plans and run-control messages whose sender did not match their key (dropped).
    ``vehicle_counts``: the vehicle's own counters where it has them (MAVLink: setpoints, ACKs, mode changes,
    rejections, failsafes, link losses; see ``agents.mavlink_run.TickedVehicle.report``), else empty.
    """

    uav: UavId
    pid: Count
    ticks: Count
    tick_ms_median: OptMs
    tick_ms_p99: OptMs
    tick_ms_max: OptMs
    tick_cpu_ms_median: OptMs
    tick_cpu_ms_p99: OptMs
    solve_ms_median: OptMs
    solve_ms_p99: OptMs
    deadline_misses: Count
    solver_failures: Count
    bad_inputs: Count
    rejected_plans: Count
    stale_neighbour_ticks: Count
    decode_errors: Count
    torch_loaded: bool
    peak_rss_mb: NonNegFloat
    links: Annotated[list[LinkReport], Field(max_length=64)]
    residual_model: Annotated[str, Field(max_length=32)] = "zero"
    residual_ms_median: OptMs = None
    residual_ms_p99: OptMs = None
    residual_failures: Count = 0
    residual_rejected: Count = 0
    step_cpu_ms_median: OptMs = None
    step_cpu_ms_p99: OptMs = None
    never_heard: Annotated[list[UavId], Field(max_length=64)] = []
    unheard_neighbour_ticks: Count = 0
    plans_other_epoch: Count = 0
    plans_implausible: Count = 0
    neighbour_restarts: Count = 0
    states_skipped: Count = 0
    bus_overwritten: Count = 0
    vehicle_lost_events: Count = 0
    vehicle_lost_s: NonNegFloat = 0.0
    setpoints_while_lost: Count = 0
    rejoin_holds: Count = 0
    src_mismatch_dropped: Count = 0
    vehicle_counts: Counters = {}


SIM_REPORT_PART_UAVS = MAX_ARRAY_SAMPLES
"""UAVs per :class:`SimReport` part (256): 256 parts of 256 cover the whole :data:`UavId` range (65536 UAVs),
and one full part packs to ~40 KB, inside the default decode caps (``MAX_PAYLOAD_BYTES``, ``MAX_ARRAY_SAMPLES``)."""


class SimUavReport(WireModel):
    """One UAV's counters in a :class:`SimReport`; not a message itself.

    ``failsafe_entries`` / ``failsafe_releases``: times the position-hold failsafe engaged / was released by
    a fresh command; ``failsafe_time_s`` sim time flown in failsafe [s]; ``failsafe_worst_drift_m`` largest
    distance from the hold point while in failsafe [m] (0 if never); ``held`` ticks flown on a held command;
    ``clamped`` commands changed by the vehicle limits; ``rejected`` commands refused (future tick, non-finite
    force, wrong UAV). ``autopilot``: a simulated MAVLink autopilot's counters (``sim.mavlink``), else empty.
    """

    uav: UavId
    failsafe_entries: Count
    failsafe_releases: Count
    failsafe_time_s: NonNegFloat
    failsafe_worst_drift_m: NonNegFloat
    held: Count
    clamped: Count
    rejected: Count
    autopilot: Counters = {}


class SimReport(Message):
    """The sim's final report (OS process ``pid``) after ``ticks`` ticks, published before ``RunControl(done)``.

    Split into ``parts`` messages (``part`` = 0 .. parts-1) of at most :data:`SIM_REPORT_PART_UAVS` UAVs each,
    ``uavs`` sorted by UAV and distinct within a part; the totals (UAV-ticks ``held`` and ``failsafe_ticks``,
    commands ``clamped`` and ``rejected``, ``decode_errors`` of commands that failed to decode at the sim) are
    over the whole swarm and the same in every part. ``commands_skipped``: realtime commands superseded by a newer
    one of the same UAV before a tick used them; ``overwritten``: commands lost to a full receive ring;
    ``src_mismatch_dropped``: commands whose ``header.src``/``uav`` did not match their key (dropped).
    """

    pid: Count
    ticks: Count
    part: Annotated[int, Field(strict=True, ge=0, lt=256)]
    parts: Annotated[int, Field(strict=True, ge=1, le=256)]
    uavs: Annotated[list[SimUavReport], Field(max_length=SIM_REPORT_PART_UAVS)]
    held: Count
    failsafe_ticks: Count
    clamped: Count
    rejected: Count
    decode_errors: Count
    commands_skipped: Count = 0
    overwritten: Count = 0
    src_mismatch_dropped: Count = 0

    @model_validator(mode="after")
    def _consistent(self) -> SimReport:
        if self.part >= self.parts:
            raise ValueError(f"part {self.part} is not below parts {self.parts}")
        ids = [u.uav for u in self.uavs]
        if any(a >= b for a, b in zip(ids, ids[1:], strict=False)):
            raise ValueError("uavs must be sorted by uav and distinct")
        return self


ALL_MESSAGES: tuple[type[Message], ...] = (
    ConfigDigest,
    TimePing,
    DroneState,
    Command,
    PlanBroadcast,
    AgentStatus,
    FormationMetrics,
    ModeRequest,
    EStop,
    SimClock,
    RunControl,
    AgentReport,
    SimReport,
)
