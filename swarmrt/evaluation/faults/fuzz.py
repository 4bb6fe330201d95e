"""Fault rows ``fuzz`` and ``absurd-command``: garbage and absurd commands sent at RUNNING processes.

Both rows launch a real run (:class:`swarmrt.run.launch.Launcher`: the sim, 3 agents, the supervisor) with
``clock=realtime`` (a fixed wall-clock length, so the injection can be scheduled to end well before the run
does; in lockstep the tick closes as soon as every agent answered, so an outside command would never be the
one used), the triangle on a circle (d_ref 1.5 m, 2 m/s, radius 6 m). The injector is an *outside client*: a
raw ``zenoh`` session with msgpack bytes (an implementation nobody here wrote), peer mode, listening on a free
loopback port, connected to every child's loopback port, multicast scouting off.

**Fuzz** (:func:`fuzz_row`). :func:`generate` (seeded, numpy ``default_rng(seed)``: same seed, same bytes)
makes ``n`` payloads, each for one *lane* (:func:`lanes`: a key, the message class read there and the processes
that read it). Lanes and their share of the payloads (smooth weighted round robin, so every lane's payloads
are evenly spaced): ``uav/<i>/cmd`` (i = 0..M, M being no UAV of the swarm: the sim's pattern matches it) 36 %
-> sim; ``uav/<i>/plan`` 37.5 % -> the agents that have i as neighbour; ``sim/report`` 14 % -> supervisor;
``uav/<i>/state`` 5 % -> agent i (i < M) and supervisor; ``uav/<i>/status`` 5 %, ``uav/<i>/report`` 0.5 % ->
supervisor; ``control`` 0.6 % -> agents and supervisor; ``mode`` 1 %, ``estop`` 0.4 % -> agents. The small
shares are the lanes with small receive rings (estop 4, report 6, control 8, mode 16 samples; the agents
drain theirs once per 50 ms tick): at ``RATE`` payloads/s none of these fills in under ~0.6 s of a stalled
reader; an agent's own state ring (8, with 20 real states/s) fills in ~0.2 s, a 4-tick stall.
Mix: 20 % random bytes (length 0..64 B mostly, up to 70 KB: some over the 64 KB cap), 20 % random msgpack
values of wrong shapes (scalars, nested lists/maps, int map keys, maps with a ``kind`` and ``v`` and random
fields), 60 % mutations of a VALID packed message (of the lane's class, 1 in 5 of another class): bit flips,
truncation, extension, splices, field deletion, extra fields, type swaps, NaN/inf, huge numbers (1e308,
2**64-1), oversized arrays and strings, wrong vectors, wrong ``kind``/``v``. Each payload is classified
locally with :func:`bus_schemas.unpack` against its lane's class: a DecodeError reason, ``valid``, or
``raised:<type>`` (a decoder bug: unpack raised something else; sent anyway, it is what the fuzz looks for).
Schema-valid payloads are never sent: a forged valid state, plan, command or report is a spoofing test, not a
decoding one (it would fly the aircraft or write the results on forged data; the absurd-command row is the one
that sends valid messages), and on ``control``/``estop``/``mode`` it would end or land the run. A mutation
still valid for its lane goes to a lane of another class instead (wrong ``kind`` there: invalid), so every
payload sent is invalid where it lands and each reader's expected count is the sum over its lanes.
Pacing: ``RATE`` payloads/s, congestion control BLOCK (the sender waits, never drops), sending starts once
the sim's clock ticks and the session sees every child, and stops ``END_MARGIN_S`` of sim time before the
last tick (so every ring is drained before the processes write their counters); the run lasts
``LEAD_S + n / RATE + END_MARGIN_S + TAIL_S`` s.
Counted (the run folder's metrics.json): sim ``sim.decode_errors`` / ``sim.overwritten``; agent i
``per_uav[i].decode_errors`` (less its vehicle's own, MAVLink, decode errors in ``vehicle.per_uav``) /
``bus_overwritten``; supervisor top-level ``decode_errors`` minus the agents' /
``supervisor_bus_overwritten``. Pass: 0 crashes (every child exits 0), all ``n`` sent, no local ``raised``, and
per reader ``decode_errors == invalid sent`` to its lanes, or where its ring overwrote samples (real ones
included) ``decode_errors <= invalid sent <= decode_errors + overwritten``.

**Absurd command** (:func:`absurd_row`). Every ``KICK_EVERY`` ticks from ``KICK_FROM`` until
``KICK_STOP_S`` before the end, on receiving UAV ``VICTIM``'s state of tick k the outside session publishes
at once a schema-valid ``Command`` for tick k, signed ``uav<VICTIM>`` as its agent would (plain TCP, no ACL:
a wrong ``src`` is dropped by the sim's source check before any clamp) (force [N] ENU cycling through ``ABSURD_FORCES``: +-1e308 on
every axis, the largest float on x, -1e308 on y). Realtime keeps the first command of a tick and skips later
ones of the same tick, so when it beats the agent's it is the one the sim applies. Applied: the next state's
mean acceleration [m/s^2] is within ``ACC_TOL`` of ``clamp_force(f)`` (:mod:`sim.limits`) / true mass - g
(outside what the NMPC's own box can command). Measured: commands sent and applied, the sim's
``per_uav[VICTIM].commands.clamped``, status and exit codes, the victim's largest distance from its
reference (t >= 1 s, ticks.csv) [m] (the others' for comparison), the victim's states that failed to decode at
the outside session (``nonfinite``: a NaN/inf state cannot decode), min separation vs ``nmpc.d_min`` [m].
Pass: applied >= 1, clamped >= applied, run complete with every child exiting 0, states seen and none
non-finite, a finite distance from the reference, min separation >= d_min.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from bus_schemas import (
    Command,
    DecodeError,
    DroneState,
    Header,
    SimClock,
    keys,
    pack,
    unpack,
)
from sim.limits import VehicleLimits, clamp_force
from swarmrt.config import RunConfig, load_config
from swarmrt.evaluation.faults.fuzz_payloads import BIG, Lane, Payload, generate, lanes, readers
from swarmrt.evaluation.faults.outside import metrics as _metrics
from swarmrt.evaluation.faults.outside import (
    outside_session,  # noqa: F401 (re-exported)
    state_of,
)
from swarmrt.evaluation.faults.outside import wait_until as _wait
from swarmrt.evaluation.faults.outside import with_run as _with_run
from swarmrt.evaluation.faults.rows import CIRCLE, FaultRow
from swarmrt.run.launch import Launcher
from swarmrt.run.runlog import TICKS_CSV, read_ticks_csv

log = logging.getLogger(__name__)
FUZZ_COMMAND = "swarmrt eval faults --only fuzz"
ABSURD_COMMAND = "swarmrt eval faults --only absurd-command"
ABSURD_FAULT = "absurd command (force 1e308 N) from an outside session"
N_FULL, N_QUICK, SEED = 100_000, 10_000, 20240917
RATE = 1500.0  # [payloads/s]
LEAD_S, END_MARGIN_S, TAIL_S, WALL_SLACK_S = 3.0, 3.0, 2.0, 120.0  # [s]
OVERRIDES = [
    "clock=realtime",
    *CIRCLE,
    "supervisor.print_every_s=1.0",
]
VICTIM, KICK_FROM, KICK_EVERY, KICK_STOP_S, ACC_TOL = 1, 40, 10, 2.0, 2.0  # -, ticks, ticks, s, m/s^2
ABSURD_FORCES = ((1e308, 1e308, 1e308), (-1e308, -1e308, -1e308), (BIG, 0.0, 15.0), (0.0, -1e308, 15.0))
ABSURD_DURATION_S, ABSURD_QUICK_S = 20.0, 8.0  # [s] of sim time


def fuzz_fault(n: int) -> str:
    return f"{n:,} fuzzed payloads at the running sim, agents and supervisor"


# ------------------------------------------------------------------------------------------- fuzz row
def fuzz_duration_s(n: int) -> int:
    """The run's length [s] for ``n`` payloads (module docstring)."""
    return math.ceil(LEAD_S + n / RATE + END_MARGIN_S + TAIL_S)


def fuzz_config(n: int) -> RunConfig:
    return load_config(None, [*OVERRIDES, f"duration_s={fuzz_duration_s(n)}"])


def _send(
    session: zenoh.Session, launcher: Launcher, cfg: RunConfig, lanes_: list[Lane], payloads: list[Payload]
) -> dict:
    """Publish ``payloads`` at ``RATE``/s once the run ticks; stop ``END_MARGIN_S`` before its end."""
    alive = lambda: all(c.proc.poll() is None for c in launcher.children)  # noqa: E731
    clock = session.declare_subscriber(keys.clock(cfg.swarm), zenoh.handlers.RingChannel(64))
    pubs = [
        session.declare_publisher(
            ln.key,
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
            allowed_destination=zenoh.Locality.REMOTE,
        )
        for ln in lanes_
    ]
    sim_k = [-1]

    def ticked() -> int:
        while (s := clock.try_recv()) is not None:
            try:
                sim_k[0] = max(sim_k[0], unpack(s.payload.to_bytes(), SimClock).k)
            except DecodeError:
                pass
        return sim_k[0]

    ready = _wait(
        lambda: (
            ticked() >= 1
            and len(list(session.info.peers_zid())) >= cfg.n_uav + 2
            and all(p.matching_status.matching for p in pubs)
        ),
        60.0,
        alive,
    )
    time.sleep(0.5)  # the declarations of every reader have reached this session
    last_k = cfg.steps - 1 - int(math.ceil(END_MARGIN_S / cfg.nmpc.dt))
    sent = [0] * len(lanes_)
    t0 = time.monotonic()
    stopped = "" if ready else "not ready"
    for i, p in enumerate(payloads if ready else []):
        if i % 100 == 0 and (not alive() or ticked() >= last_k):
            stopped = "a child exited" if not alive() else f"the run reached tick {sim_k[0]}"
            break
        ahead = t0 + i / RATE - time.monotonic()
        if ahead > 0.002:
            time.sleep(ahead)
        pubs[p.lane].put(p.data)
        sent[p.lane] += 1
    wall = time.monotonic() - t0
    if stopped:
        log.warning("fuzz stopped after %d of %d payloads: %s", sum(sent), len(payloads), stopped)
    return {"sent": sent, "wall_s": wall, "stopped": stopped}


def fuzz_row(
    quick: bool,
    work: Path,
    n: int | None = None,
    seed: int = SEED,
    cfg: RunConfig | None = None,
    name: str = "fuzz",
) -> FaultRow:
    """The fuzz row (module docstring): ``n`` payloads (default 100,000; quick 10,000) at a running run of
    ``cfg`` (default :func:`fuzz_config`; its length must be :func:`fuzz_duration_s`) in ``work/<name>``."""
    n = n if n is not None else N_QUICK if quick else N_FULL
    cfg, out = cfg or fuzz_config(n), Path(work) / name
    lanes_ = lanes(cfg)
    payloads = generate(seed, n, lanes_)
    got, ex = _with_run(cfg, out, lambda s, lch: _send(s, lch, cfg, lanes_, payloads))
    sent = got.get("sent", [0] * len(lanes_))
    m = _metrics(out)
    per, sim = m.get("per_uav", {}), m.get("sim") or {}
    dec: dict[str, Any] = {"sim": sim.get("decode_errors"), "supervisor": None}
    ovw: dict[str, Any] = {"sim": sim.get("overwritten"), "supervisor": m.get("supervisor_bus_overwritten")}
    veh = (m.get("vehicle") or {}).get("per_uav") or {}
    for i in range(cfg.n_uav):
        dec[f"agent{i}"] = per.get(str(i), {}).get("decode_errors")
        ovw[f"agent{i}"] = per.get(str(i), {}).get("bus_overwritten")
    agents = [dec[f"agent{i}"] for i in range(cfg.n_uav)]
    if m.get("decode_errors") is not None and None not in agents:
        dec["supervisor"] = m["decode_errors"] - sum(agents)
    for i in range(
        cfg.n_uav
    ):  # an agent's count includes its vehicle's (MAVLink) decode errors: the bus's only
        mav = veh.get(f"uav{i}", {}).get("agent", {}).get("decode_errors", 0)
        dec[f"agent{i}"] = None if dec[f"agent{i}"] is None else dec[f"agent{i}"] - int(mav)
    reasons: dict[str, int] = {}
    for p in payloads:
        reasons[p.reason] = reasons.get(p.reason, 0) + 1
    measured: dict[str, float | int | None] = {
        "payloads": n,
        "seed": seed,
        "sent": sum(sent),
        "valid_sent": 0,
        "rate_per_s": RATE,
        "send_wall_s": round(got.get("wall_s", 0.0), 2),
        "retargeted_valid": sum(p.retargeted for p in payloads),
        "local_raised": sum(v for r, v in reasons.items() if r.startswith("raised")),
        **{f"reason_{r}": v for r, v in sorted(reasons.items())},
    }
    ok = []
    for r in (r for r in readers(cfg.n_uav) if any(r in ln.readers for ln in lanes_)):
        exp = sum(s for s, ln in zip(sent, lanes_, strict=True) if r in ln.readers)
        d, o = dec[r], ovw[r]
        measured.update({f"{r}_invalid_sent": exp, f"{r}_decode_errors": d, f"{r}_overwritten": o})
        ok.append(d is not None and o is not None and (d == exp if o == 0 else d <= exp <= d + o))
    measured.update(ex)
    measured["status_complete"] = int(m.get("status") == "complete")
    measured["verdict_ok"] = int(m.get("verdict") in ("ok", "degraded"))
    p99 = [u.get("tick_ms", {}).get("p99") for u in per.values()]
    measured.update(  # how the run flew meanwhile (information, not in the criterion)
        deadline_miss_rate=m.get("deadline_miss_rate"),
        formation_rmse_m=m.get("formation_rmse_m"),
        min_separation_m=m.get("min_separation_m"),
        sim_held=sim.get("held"),
        agent_tick_ms_p99_max=max((x for x in p99 if x is not None), default=None),
    )
    passed = ex["crashes"] == 0 and sum(sent) == n and measured["local_raised"] == 0 and all(ok)
    note = (
        f"run {out}: status {m.get('status')}, verdict {m.get('verdict')} ({m.get('verdict_reason')}); "
        f"{len(lanes_)} lanes" + (f"; sending stopped: {got['stopped']}" if got.get("stopped") else "")
    )
    crit = (
        f"every child exits 0; all {n:,} payloads sent (each invalid on its key); per reader (sim, each agent, "
        "supervisor) decode_errors == invalid payloads sent to the keys it reads, or, where its rings "
        "overwrote samples, decode_errors <= invalid sent <= decode_errors + overwritten"
    )
    return FaultRow(
        fault=fuzz_fault(n), command=FUZZ_COMMAND, criterion=crit, measured=measured, passed=passed, note=note
    )


# ----------------------------------------------------------------------------------------- absurd row
def expected_acc(cfg: RunConfig, force: tuple[float, float, float]) -> np.ndarray:
    """Mean acceleration (3,) [m/s^2] of a vehicle applying ``force`` [N] after the sim's clamp (nominal
    mass and thrust gain of ``cfg``'s disturbances; drag, wind and noise left out: within ``ACC_TOL``)."""
    lim = VehicleLimits(cfg.sim.max_thrust_n, cfg.sim.max_tilt_deg)
    ms = cfg.sim.disturbances.mass
    gain, mass = (
        (ms.thrust_gain, cfg.nmpc.mass * (1.0 + ms.mass_error)) if ms.enabled else (1.0, cfg.nmpc.mass)
    )
    return gain * clamp_force(np.asarray(force), lim) / mass - np.array([0.0, 0.0, cfg.nmpc.g0])


def _kick(session: zenoh.Session, launcher: Launcher, cfg: RunConfig) -> dict:
    """Answer the victim's states of the kick ticks with an absurd Command at once; record every state."""
    sw = cfg.swarm
    alive = lambda: all(c.proc.poll() is None for c in launcher.children)  # noqa: E731
    sub = session.declare_subscriber(keys.state(sw, VICTIM), zenoh.handlers.RingChannel(8192))
    pub = session.declare_publisher(
        keys.cmd(sw, VICTIM),
        congestion_control=zenoh.CongestionControl.BLOCK,
        priority=zenoh.Priority.REAL_TIME,
        express=True,
    )
    _wait(lambda: pub.matching_status.matching, 60.0, alive)
    last = cfg.steps - 1 - int(math.ceil(KICK_STOP_S / cfg.nmpc.dt))
    states: dict[int, DroneState] = {}
    kicks: list[tuple[int, tuple[float, float, float]]] = []
    bad, idle_since = 0, time.monotonic()
    while time.monotonic() - idle_since < 5.0 and alive():
        s = sub.try_recv()
        if s is None:
            time.sleep(0.0002)
            continue
        idle_since = time.monotonic()
        if (st := state_of(s)) is None:
            bad += 1
            continue
        states[st.k] = st
        if KICK_FROM <= st.k <= last and (st.k - KICK_FROM) % KICK_EVERY == 0:
            f = ABSURD_FORCES[len(kicks) % len(ABSURD_FORCES)]
            pub.put(
                pack(
                    Command(
                        # src as the victim's agent: the sim drops a command whose src does not match its
                        # key (swarmrt.security.src); this row tests the clamp, the secure run the ACL
                        header=Header(src=f"uav{VICTIM}", seq=len(kicks), stamp=st.t),
                        uav=VICTIM,
                        k=st.k,
                        t=st.t,
                        force=f,
                        status="absurd",
                        solve_ms=0.0,
                    )
                )
            )
            kicks.append((st.k, f))
        if st.k >= cfg.steps - 1:
            break
    applied = sum(
        1
        for k, f in kicks
        if k + 1 in states and np.linalg.norm(np.array(states[k + 1].acc) - expected_acc(cfg, f)) < ACC_TOL
    )
    return {"sent": len(kicks), "applied": applied, "undecodable_states": bad, "states_seen": len(states)}


def absurd_row(quick: bool, work: Path) -> FaultRow:
    """The absurd-command row (module docstring), its run folder ``work/absurd-command``."""
    cfg = load_config(None, [*OVERRIDES, f"duration_s={ABSURD_QUICK_S if quick else ABSURD_DURATION_S}"])
    out = Path(work) / "absurd-command"
    got, ex = _with_run(cfg, out, lambda s, lch: _kick(s, lch, cfg))
    m = _metrics(out)
    per_sim = ((m.get("sim") or {}).get("per_uav") or {}).get(str(VICTIM), {})
    clamped = per_sim.get("commands", {}).get("clamped")
    dist = others = missing = None
    nonfinite = got.get("undecodable_states")  # a NaN/inf state fails to decode (the sim refuses to send one)
    try:
        ticks = read_ticks_csv(out / TICKS_CSV, partial=True)
        late = ticks.t >= 1.0
        err = np.linalg.norm(ticks.pos[late] - ticks.ref[late], axis=2)  # (K, M) [m]
        dist = float(np.nanmax(err[:, VICTIM]))
        others = float(np.nanmax(np.delete(err, VICTIM, axis=1)))
        missing = int(np.isnan(ticks.pos[:, VICTIM, 0]).sum())  # rows without its state (lost, not NaN)
    except (OSError, ValueError) as exc:
        log.warning("absurd-command: no readable %s: %s", out / TICKS_CSV, exc)
    sep, d_min = m.get("min_separation_m"), cfg.nmpc.d_min
    measured: dict[str, float | int | None] = {
        "victim_uav": VICTIM,
        "absurd_sent": got.get("sent"),
        "absurd_applied": got.get("applied"),
        "victim_clamped": clamped,
        "sim_clamped_total": (m.get("sim") or {}).get("clamped"),
        "sim_commands_skipped": (m.get("sim") or {}).get("commands_skipped"),
        "status_complete": int(m.get("status") == "complete"),
        **ex,
        "victim_max_ref_dist_m": dist,
        "others_max_ref_dist_m": others,
        "victim_states_seen": got.get("states_seen"),
        "nonfinite": nonfinite,
        "victim_rows_missing": missing,
        "min_separation_m": sep,
        "d_min_m": d_min,
    }
    applied = got.get("applied") or 0
    passed = (
        applied >= 1
        and clamped is not None
        and clamped >= applied
        and measured["status_complete"] == 1
        and ex["crashes"] == 0
        and ex["launcher_rc"] == 0
        and nonfinite == 0
        and (got.get("states_seen") or 0) > 0
        and dist is not None
        and math.isfinite(dist)
        and sep is not None
        and sep >= d_min
    )
    crit = (
        f"schema-valid Commands for UAV {VICTIM} with forces of +-1e308 N answer its state every "
        f"{KICK_EVERY} ticks before its agent does (realtime); at least one applied (next state's acceleration "
        f"within {ACC_TOL:g} m/s^2 of the clamped force's), the sim's clamped count for the UAV >= applied, "
        "run complete with every child exiting 0, no non-finite sample, min separation >= nmpc.d_min"
    )
    note = f"run {out}: status {m.get('status')}, verdict {m.get('verdict')} ({m.get('verdict_reason')})"
    return FaultRow(
        fault=ABSURD_FAULT,
        command=ABSURD_COMMAND,
        criterion=crit,
        measured=measured,
        passed=passed,
        note=note,
    )
