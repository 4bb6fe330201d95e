"""What the HTML report takes from ``run.mcap``: link loss and latency over time, and the log lines.

* Loss: each agent's heartbeat (:class:`bus_schemas.AgentStatus`, about 2 Hz) carries cumulative
  ``plans_received`` and ``plans_dropped_injected`` (its incoming neighbour plans); the loss over each
  heartbeat interval is the ratio of their increments [%], dated at the heartbeat's sim time ``t`` [s].
* Latency: the wall time [ms] from the sim's state of UAV i at tick k reaching the supervisor to UAV i's
  plan for tick k (its ``header.seq``) reaching it, from the two messages' ``publish_time`` (the
  supervisor's wall clock when it recorded them): the agent's tick (its solve) plus the bus, as seen at
  the ground station; dated at the state's sim time. The emulated link delay of each neighbour link is
  in ``metrics.json`` (``links[*].latency_ms``).
* Logs: every ``/log`` line (``foxglove.Log``) as ``(t [s], level, name, message)``.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bus_schemas import AgentStatus, DecodeError, DroneState, PlanBroadcast, unpack
from swarmrt.run.mcaplog import read_messages

_KEY = re.compile(r".*/uav/(\d+)/(state|plan|status)$")
LEVEL_NAMES = {1: "debug", 2: "info", 3: "warning", 4: "error", 5: "fatal"}


@dataclass
class LinkSeries:
    """Per UAV: ``loss[i]`` = (t (H,) [s], loss over each heartbeat interval (H,) [%]) and ``latency[i]`` =
    (t (K,) [s], state-to-plan latency at the supervisor (K,) [ms]); ``logs`` (t, level, name, message)."""

    loss: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    latency: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    logs: list[tuple[float, str, str, str]] = field(default_factory=list)


def read_link_series(paths: list[Path]) -> LinkSeries:
    """:class:`LinkSeries` of the recordings ``paths`` of one run (``run.mcap``, then ``run.1.mcap``, ... of
    a resumed supervisor; a killed run's file up to its last chunk)."""
    hb: dict[int, list[tuple[float, int, int]]] = {}
    states: dict[tuple[int, int], tuple[float, int]] = {}  # (uav, k) -> (t, publish_time ns)
    plans: dict[tuple[int, int], int] = {}  # (uav, k) -> publish_time ns of its first arrival
    out = LinkSeries()
    for topic, log_ns, pub_ns, data in (m for p in paths for m in read_messages(p)):
        if topic == "/log":
            m = json.loads(data)
            out.logs.append((log_ns / 1e9, LEVEL_NAMES.get(m["level"], "?"), m["name"], m["message"]))
            continue
        km = _KEY.fullmatch(topic)
        if km is None:
            continue
        uav, what = int(km.group(1)), km.group(2)
        try:
            if what == "status":
                st = unpack(data, AgentStatus)
                hb.setdefault(uav, []).append((st.t, st.plans_received, st.plans_dropped_injected))
            elif what == "state":
                s = unpack(data, DroneState)
                states.setdefault((uav, s.k), (s.t, pub_ns))
            else:
                plans.setdefault((uav, unpack(data, PlanBroadcast).header.seq), pub_ns)
        except DecodeError:
            continue
    for uav, rows in sorted(hb.items()):
        a = np.array(sorted(rows), dtype=float).reshape(-1, 3)
        d_recv, d_drop = np.diff(a[:, 1]), np.diff(a[:, 2])
        keep = d_recv > 0  # a restarted agent's counters start again: its negative steps are left out
        out.loss[uav] = (a[1:, 0][keep], 100.0 * d_drop[keep] / d_recv[keep])
    lat: dict[int, list[tuple[float, float]]] = {}
    for (uav, k), pub in plans.items():
        if (uav, k) in states:
            t, s_pub = states[(uav, k)]
            lat.setdefault(uav, []).append((t, (pub - s_pub) / 1e6))
    for uav, rows in sorted(lat.items()):
        a = np.array(sorted(rows), dtype=float)
        out.latency[uav] = (a[:, 0], a[:, 1])
    return out


def plot_links(series: LinkSeries, path: Path) -> Path:
    """Two panels over sim time: each UAV's incoming plan loss [%] and its state-to-plan latency [ms]."""
    from swarmrt import plots  # matplotlib only when a figure is wanted

    fig = plots._new_figure((7.5, 5.0))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    uavs = sorted(set(series.loss) | set(series.latency))
    for uav, c in zip(uavs, plots._colors(max(len(uavs), 1)), strict=False):
        if uav in series.loss:
            ax1.step(*series.loss[uav], where="pre", color=c, lw=1.3, label=f"UAV {uav}")
        if uav in series.latency:
            ax2.plot(*series.latency[uav], color=c, lw=0.9, label=f"UAV {uav}")
    ax1.set_ylabel("incoming plans lost [%]")
    ax1.set_ylim(bottom=0.0)
    ax2.set_ylabel("state -> plan at supervisor [ms]")
    ax2.set_xlabel("t [s] (sim)")
    ax2.set_ylim(bottom=0.0)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        if uavs:
            ax.legend(fontsize=8, ncols=min(len(uavs), 5))
    return plots.save_figure(fig, path)
