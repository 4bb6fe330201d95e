"""Fault row ``netdrop-40``: one drone's link drops 40 % of its packets for real (Linux network namespaces).

Protocol. A :func:`swarmrt.run.netns.netns_lab` with ``DROP_PERCENT`` = 40 % drop on namespace b's veth (each
IP packet, each direction, independently; nftables ``numgen random``). The supervisor, the sim and the agents
of UAVs 0..M-2 run in namespace a and listen on its veth address; the agent of the *lossy* UAV (the last one,
``M - 1``) runs in namespace b, so every zenoh packet it sends or receives (its plans, its commands, its
states, the clock, the TCP acknowledgements) crosses the lossy veth. ``clock=realtime`` (lockstep would make
the sim wait for the lossy agent), the triangle on a circle (3 UAVs, d_ref 1.5 m, 2 m/s, radius 6 m),
``DURATION_S`` of sim time (``QUICK_DURATION_S`` with ``quick``); ``sim.startup_timeout_s`` = 60 s, as the
lossy agent's zenoh handshake alone can take 30 s (TCP retransmission back-off). The run is stopped
``WALL_SLACK_S`` of wall time after its sim duration if it has not ended by then.

Measured over the *others* (UAVs 0..M-2, the lossy one excluded):

* ``others_deadline_miss_rate``: sum of their ``deadline_misses`` / sum of their ``ticks`` (their final
  reports in ``metrics.json``; None, which fails the row, if one is missing);
* ``others_formation_rmse_m`` [m]: RMSE of ``||p_i - p_j|| - d_ref_ij`` over the constrained pairs with
  neither UAV the lossy one, over the ticks of ``ticks.csv`` at ``t >= WARMUP_S`` = 2 s (NaN positions skipped);
* ``others_min_separation_m`` [m]: smallest distance between two of the others over every tick.

Pass: ``others_deadline_miss_rate < 0.01`` and ``others_formation_rmse_m <= 0.05`` and
``others_min_separation_m >= nmpc.d_min`` and the whole swarm's ``min_separation_m >= nmpc.d_min`` (the lossy
UAV against the others too: it came within 0.07-0.42 m of one in about 1 run in 3 until its agent left it to
its failsafe while its link flaps, ``agent.rejoin_steady_s``). For information: the lossy UAV's
own deadline-miss rate, tracking RMSE and failsafe time, the plans its links lost (``lost_real`` of the
receivers), the others' commands held by the sim and failsafe entries (a stalled agent shows there: a
deadline miss counts only a tick's compute time, not a wait for a state that does not come), and the run's
verdict (in ``note``).
"""

from __future__ import annotations

import json
import logging
import threading
from pathlib import Path

import numpy as np

from swarmrt.config import RunConfig, load_config
from swarmrt.evaluation.faults.rows import CIRCLE, FaultRow, skipped_row
from swarmrt.metrics import constrained_pairs, formation_errors, pair_distances
from swarmrt.run.launch import Launcher, Placement
from swarmrt.run.netns import NetnsLab, netns_lab, netns_unavailable
from swarmrt.run.runlog import METRICS_JSON, TICKS_CSV, read_ticks_csv

log = logging.getLogger(__name__)
FAULT = "one drone's link at 40 % real drop (network namespaces)"
COMMAND = "swarmrt eval faults --only netdrop-40"
DROP_PERCENT = 40
WARMUP_S = 2.0  # [s] of sim time left out of the formation RMSE
DURATION_S, QUICK_DURATION_S = 15.0, 10.0  # [s] of sim time
MISS_RATE_MAX, FORMATION_RMSE_MAX = 0.01, 0.05  # [-], [m]
WALL_SLACK_S = 90.0  # [s] of wall time beyond the sim duration before the run is stopped
CRITERION = (
    f"UAV M-1's agent alone in a network namespace whose veth drops {DROP_PERCENT} % of packets each way "
    f"(nftables numgen random), realtime clock; over the other UAVs: deadline-miss rate "
    f"< {MISS_RATE_MAX:g}, formation RMSE of their pairs (t >= {WARMUP_S:g} s) <= {FORMATION_RMSE_MAX:g} m, "
    "their min separation >= nmpc.d_min, and the whole swarm's"
)
OVERRIDES = [
    "clock=realtime",
    *CIRCLE,
    "supervisor.print_every_s=1.0",
    "sim.startup_timeout_s=60",  # the lossy agent's zenoh handshake alone can take 30 s at 40 % drop
]


def run_config(quick: bool) -> RunConfig:
    """The run's config (module docstring)."""
    return load_config(None, [*OVERRIDES, f"duration_s={QUICK_DURATION_S if quick else DURATION_S}"])


def placements(lab: NetnsLab, n_uav: int) -> dict[str, Placement]:
    """Child name -> :class:`Placement`: the lossy UAV's agent (``n_uav - 1``) in namespace b, the rest in a."""
    lossy = f"agent{n_uav - 1}"
    names = ["supervisor", "sim", *(f"agent{i}" for i in range(n_uav))]
    return {
        n: Placement(host=lab.addr("b" if n == lossy else "a"), prefix=lab.prefix("b" if n == lossy else "a"))
        for n in names
    }


def launch(cfg: RunConfig, out: Path, lab: NetnsLab) -> tuple[int, bool]:
    """Run to the end (or stop it after the wall limit); ``(launcher rc, timed out)``."""
    launcher = Launcher(cfg, out, quiet=True, placement=placements(lab, cfg.n_uav))
    timed_out = threading.Event()

    def _stop() -> None:
        timed_out.set()
        log.warning(
            "netdrop run still going %g s after its start: stopping it", cfg.duration_s + WALL_SLACK_S
        )
        launcher.stop()

    watchdog = threading.Timer(cfg.duration_s + WALL_SLACK_S, _stop)
    try:
        launcher.start()
        watchdog.start()
        rc = launcher.wait()
    finally:
        watchdog.cancel()
        launcher.stop()
    return rc, timed_out.is_set()


def _num(x) -> float | int | None:
    if isinstance(x, (bool, np.bool_)):
        return int(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)) and np.isfinite(x):
        return float(x)
    return None


def _miss_rate(per_uav: dict, uavs: list[int]) -> float | None:
    entries = [per_uav.get(str(u)) for u in uavs]
    if any(e is None for e in entries):
        return None
    ticks = sum(e["ticks"] for e in entries)
    return sum(e["deadline_misses"] for e in entries) / ticks if ticks else None


def measure(cfg: RunConfig, out: Path) -> tuple[dict[str, float | int | None], str]:
    """The numbers of the module docstring from the run folder ``out`` (None where a file lacks them), and
    the run's verdict with its reason (from ``metrics.json``)."""
    M, lossy = cfg.n_uav, cfg.n_uav - 1
    others = list(range(M - 1))
    try:
        m = json.loads((out / METRICS_JSON).read_text())
    except (OSError, ValueError):
        m = {}
    per_uav, links = m.get("per_uav", {}), m.get("links", {})
    got: dict[str, float | int | None] = {"others_deadline_miss_rate": _miss_rate(per_uav, others)}
    got["others_formation_rmse_m"] = got["others_min_separation_m"] = None
    try:
        ticks = read_ticks_csv(out / TICKS_CSV, partial=True)
    except (OSError, ValueError) as exc:
        log.warning("netdrop: no readable %s: %s", out / TICKS_CSV, exc)
        ticks = None
    if ticks is not None and ticks.t.size:
        d_ref = cfg.build_scenario().reference.d_ref()
        pairs = [p for p in constrained_pairs(d_ref) if lossy not in p]
        err = formation_errors(ticks.pos[ticks.t >= WARMUP_S], pairs, d_ref)
        err = err[np.isfinite(err)]
        got["others_formation_rmse_m"] = _num(np.sqrt(np.mean(err**2))) if err.size else None
        dist, _ = pair_distances(ticks.pos, [(i, j) for i in others for j in others if i < j])
        dist = dist[np.isfinite(dist)]
        got["others_min_separation_m"] = _num(dist.min()) if dist.size else None
        got["ticks_recorded"] = int(np.isfinite(ticks.t).sum())
    lossy_entry = per_uav.get(str(lossy), {})
    sim_uav = (m.get("sim") or {}).get("per_uav") or {}
    fs = sim_uav.get(str(lossy), {}).get("failsafe", {})
    if all(str(u) in sim_uav for u in others):  # a stall of the others shows here, not in their tick times
        got["others_held_commands"] = sum(sim_uav[str(u)]["commands"]["held"] for u in others)
        got["others_failsafe_entries"] = sum(sim_uav[str(u)]["failsafe"]["entries"] for u in others)
    from_lossy = [v for k, v in links.items() if k.startswith(f"{lossy}->")]
    to_lossy = [v for k, v in links.items() if k.endswith(f"->{lossy}")]
    got.update(
        {
            "min_separation_m": _num(m.get("min_separation_m")),
            "d_min_m": cfg.nmpc.d_min,
            "lossy_deadline_miss_rate": _miss_rate(per_uav, [lossy]),
            "lossy_tracking_rmse_m": _num(lossy_entry.get("tracking_rmse_m")),
            "lossy_failsafe_entries": _num(fs.get("entries")),
            "lossy_failsafe_time_s": _num(fs.get("time_s")),
            "plans_from_lossy_sent": sum(v["sent"] for v in from_lossy),
            "plans_from_lossy_lost": sum(v["lost_real"] for v in from_lossy),
            "plans_to_lossy_sent": sum(v["sent"] for v in to_lossy) if lossy_entry else None,
            "plans_to_lossy_lost": sum(v["lost_real"] for v in to_lossy) if lossy_entry else None,
            "wall_time_s": _num(m.get("wall_time_s")),
        }
    )
    return got, f"verdict {m.get('verdict', 'none')} ({m.get('verdict_reason', 'no metrics.json')})"


def apart(got: dict, d_min: float) -> bool:
    """The safety half of the criterion: no two UAVs closer than ``d_min``, the others' pairs and the whole
    swarm's (``safety_ok`` of the row: a test reruns a failed row once only when it was safe)."""
    return all(
        got.get(k) is not None and got[k] >= d_min for k in ("others_min_separation_m", "min_separation_m")
    )


def passes(got: dict, d_min: float) -> bool:
    """The row's criterion (module docstring) on :func:`measure`'s numbers; a None fails it."""
    miss, rmse, sep, whole = (got.get(k) for k in ("others_deadline_miss_rate", "others_formation_rmse_m",
                                                   "others_min_separation_m", "min_separation_m"))  # fmt: skip
    if miss is None or rmse is None or sep is None or whole is None:
        return False
    return miss < MISS_RATE_MAX and rmse <= FORMATION_RMSE_MAX and sep >= d_min and whole >= d_min


def netdrop_row(quick: bool, work: Path) -> FaultRow:
    """Run the fault (module docstring) with its run folder under ``work``; skipped without root/nft."""
    why = netns_unavailable()
    if why is not None:
        return skipped_row(FAULT, COMMAND, CRITERION, why)
    cfg = run_config(quick)
    out = Path(work) / "netdrop-40"
    with netns_lab(DROP_PERCENT) as lab:
        rc, timed_out = launch(cfg, out, lab)
    got, verdict = measure(cfg, out)
    got["launcher_rc"], got["timed_out"] = rc, int(timed_out)
    got["safety_ok"] = int(apart(got, cfg.nmpc.d_min))
    note = f"run {out}: {verdict}; launcher rc {rc}" + (", stopped at the wall limit" if timed_out else "")
    return FaultRow(fault=FAULT, command=COMMAND, criterion=CRITERION, measured=got,
                    passed=passes(got, cfg.nmpc.d_min), note=note)  # fmt: skip
