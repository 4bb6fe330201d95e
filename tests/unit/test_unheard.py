"""A neighbour never heard from is avoided at its formation slot, and after ``HEAR_WITHIN_S`` holds the agent
where it is until heard; it is counted. Under 100 % plan loss the slot swap that once passed 0.011 m apart
keeps d_min; without loss (or with delay only) nobody holds."""

import numpy as np

from agents.drone import HEAR_WITHIN_S
from swarmrt.config import load_config
from swarmrt.run.inprocess import run_inprocess


def _min_sep(pos: np.ndarray) -> float:
    d = np.linalg.norm(pos[:, :, None, :] - pos[:, None, :, :], axis=-1)  # (K, M, M)
    d[:, np.arange(pos.shape[1]), np.arange(pos.shape[1])] = np.inf
    return float(d.min())


def test_total_plan_loss_holds_every_agent_and_keeps_separation():
    cfg = load_config(None, ["scenario.name=triangle-swap", "links.default.loss=1.0"])
    rec = run_inprocess(cfg, steps=100)  # 5 s: the swap's closest approach is at ~4 s
    assert _min_sep(rec.pos) >= cfg.nmpc.d_min
    for a in rec.agents:
        assert a.mode == "hold"
        assert a.inbox.never_heard == a.neighbours
        assert a.inbox.unheard_ticks == 100 * len(a.neighbours)
    k_hold = int(round(HEAR_WITHIN_S / cfg.nmpc.dt))
    assert np.ptp(rec.pos[k_hold:], axis=0).max() < 0.05  # held where they were after HEAR_WITHIN_S


def test_without_loss_nobody_holds():
    cfg = load_config(None, ["scenario.name=triangle-swap"])
    rec = run_inprocess(cfg, steps=30)
    for a in rec.agents:
        assert a.mode == "fly" and a.inbox.never_heard == []
        assert a.inbox.unheard_ticks == len(a.neighbours)  # the first tick only: nothing can be heard yet


def test_a_delay_below_hear_within_is_no_hold():
    cfg = load_config(None, ["links.default.delay_ms=500"])
    rec = run_inprocess(cfg, steps=30)
    for a in rec.agents:
        assert a.mode == "fly" and a.inbox.never_heard == []
        assert a.inbox.unheard_ticks == 10 * len(a.neighbours)  # the first 0.5 s on the neighbours' slots


def test_never_heard_reaches_the_agent_report_and_metrics_json():
    from bus_schemas import AgentReport, Header, pack, unpack
    from swarmrt.run.report import assemble, formation_metrics

    rep = AgentReport(
        header=Header(src="uav0", seq=0, stamp=0.0, epoch=12345),
        uav=0, pid=1, ticks=10, tick_ms_median=None, tick_ms_p99=None, tick_ms_max=None,
        tick_cpu_ms_median=None, tick_cpu_ms_p99=None, solve_ms_median=None, solve_ms_p99=None,
        deadline_misses=0, solver_failures=0, bad_inputs=0, rejected_plans=0, stale_neighbour_ticks=0,
        decode_errors=0, torch_loaded=False, peak_rss_mb=1.0, links=[],
        never_heard=[2], unheard_neighbour_ticks=10, plans_other_epoch=1, plans_implausible=2, neighbour_restarts=1,
    )  # fmt: skip
    assert unpack(pack(rep), AgentReport) == rep
    t = 0.05 * np.arange(40)
    pos = np.zeros((40, 2, 3))
    pos[:, 1, 0] = 1.5
    form = formation_metrics(t, pos, pos, np.array([[0.0, 1.5], [1.5, 0.0]]), 0.05)
    uav = assemble(form, 0.5, {0: rep}, [], 2.0, 1.0)["per_uav"]["0"]
    assert uav["never_heard"] == [2] and uav["unheard_neighbour_ticks"] == 10
    assert (uav["plans_other_epoch"], uav["plans_implausible"], uav["neighbour_restarts"]) == (1, 2, 1)
