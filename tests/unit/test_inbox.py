"""PlanInbox: plans become arrays once; the neighbour predictor runs only for a silent neighbour, its whole
forecast becoming the neighbour's trajectory over the horizon, until the neighbour has been silent so long
that it is held at its last known position; a late plan is used for the part it covers;
sender epochs and plausible times keep forged plans from blinding the receiver; never-heard neighbours are
counted and given their assumed trajectory; a silent neighbour in formation flies its slot, a straggler gives
no formation term."""

import logging

import numpy as np
import pytest

from agents.inbox import MAX_EXTRAPOLATION_S, SILENT_STOP_S, PlanInbox
from bus_schemas import Header, PlanBroadcast
from swarmrt.linkemu import LinkTable
from swarmrt.neighbours import align_neighbours
from swarmrt.predictor import FORECAST_FRAMES, ConstantVelocityPredictor

DT, N = 0.05, 16
D_REF = np.array([[0.0, 1.5], [1.5, 0.0]])


class CountingCV(ConstantVelocityPredictor):
    def __init__(self):
        self.calls = 0

    def forecast(self, t_hist, p_hist):
        self.calls += 1
        return super().forecast(t_hist, p_hist)


EPOCH = 0x5EED


def _plan(k: int, epoch: int = EPOCH, seq: int | None = None, t0: float | None = None, y: float = 0.0):
    """UAV 1's plan of tick k: flying +x at 2 m/s from x = 0.1 k (at height y = ``y``)."""
    t0 = DT * k if t0 is None else t0
    pos = np.column_stack([2.0 * (t0 + DT * np.arange(N + 1)), np.full(N + 1, y), np.full(N + 1, 2.0)])
    vel = np.tile([2.0, 0.0, 0.0], (N + 1, 1))
    hdr = Header(src="uav1", seq=k if seq is None else seq, stamp=t0, epoch=epoch)
    return PlanBroadcast.from_arrays(hdr, 1, t0, DT, pos, vel)


def test_fresh_plans_never_call_the_predictor():
    inbox, pred = PlanInbox(0, [1], LinkTable(), DT), CountingCV()
    for k in range(10):
        inbox.put(_plan(k))
        t = DT * (k + 1)
        inbox.release(t)
        (nb,) = inbox.neighbour_inputs(t, D_REF, pred, stale_after=0.3)
        assert nb.forecast is None and nb.d_ref == 1.5
        np.testing.assert_array_equal(nb.plan.pos, np.array(_plan(k).pos))
    assert pred.calls == 0 and inbox.forecasts == 0


def _silent_inbox() -> PlanInbox:
    inbox = PlanInbox(0, [1], LinkTable(), DT)
    for k in range(10):  # plans up to tick 9 (t0 = 0.45 s, last sample at 1.25 s), then silence
        inbox.put(_plan(k))
        inbox.release(DT * (k + 1))
    return inbox


def test_a_silent_neighbour_flies_the_whole_forecast_held_after_one_second():
    inbox, pred = _silent_inbox(), CountingCV()
    t = 1.3  # the last plan (t0 = 0.45 s) ended at 1.25 s: silent
    (nb,) = inbox.neighbour_inputs(t, D_REF, pred, stale_after=0.3)
    assert pred.calls == 1 and inbox.forecasts == 1 and inbox.silent_ticks == 1
    assert nb.forecast.pos.shape == (FORECAST_FRAMES + 1, 3)
    assert nb.forecast_until == 0.45 + MAX_EXTRAPOLATION_S
    grid = t + DT * np.arange(N + 1)
    (a,) = align_neighbours([nb], t, grid, 0.5, 0.05, 0.3, 0.3)
    assert a.source == "forecast" and a.stale and not a.formation and a.d_sep == 0.5 + 0.05 + 0.3
    # constant velocity from the plans' first samples: x = 2 t until 1.45 s, then held there
    np.testing.assert_allclose(a.pos[:, 0], 2.0 * np.minimum(grid, 0.45 + MAX_EXTRAPOLATION_S), atol=1e-9)
    assert np.ptp(a.pos[:, 0]) == pytest.approx(0.3)  # it moves over the horizon, not one point held


def test_a_neighbour_silent_for_long_is_held_at_its_last_known_position():
    inbox, pred = _silent_inbox(), CountingCV()
    t = 0.45 + SILENT_STOP_S
    (nb,) = inbox.neighbour_inputs(t, D_REF, pred, stale_after=0.3)
    assert pred.calls == 0 and nb.forecast is None and nb.last_t == pytest.approx(0.45)
    (a,) = align_neighbours([nb], t, t + DT * np.arange(N + 1), 0.5, 0.05, 0.3, 0.3)
    assert a.source == "last" and a.stale and not a.formation and a.d_sep == 0.5 + 0.05 + 0.3
    where = [0.9, 0.0, 2.0]  # at t0 = 0.45 s
    np.testing.assert_allclose(a.pos, np.tile(where, (N + 1, 1)), atol=1e-12)


def _x(inbox: PlanInbox, t: float) -> float:
    """x of neighbour 1 at t from the plan the controller would use."""
    (nb,) = inbox.neighbour_inputs(t, D_REF, CountingCV(), stale_after=0.3)
    return float(nb.plan.sample(np.array([t]))[0, 0])


def test_a_late_plan_is_used_for_the_part_it_covers_without_the_predictor():
    inbox, pred = PlanInbox(0, [1], LinkTable(), DT), CountingCV()
    for k in range(10):
        inbox.put(_plan(k))
        inbox.release(DT * (k + 1))
    t = 1.0  # the last plan (t0 = 0.45 s) is 0.55 s old, past stale_after, but covers [1.0, 1.25]
    (nb,) = inbox.neighbour_inputs(t, D_REF, pred, stale_after=0.3)
    assert nb.forecast is None and pred.calls == 0 and inbox.forecasts == 0
    grid = t + DT * np.arange(N + 1)
    (a,) = align_neighbours([nb], t, grid, 0.5, 0.05, 0.3, 0.3)
    assert a.source == "late" and a.stale and not a.formation and a.d_sep == 0.5 + 0.05 + 0.3
    np.testing.assert_allclose(a.pos[:, 0], 2.0 * grid, atol=1e-9)  # the plan, then CV from its end


def test_a_forged_huge_seq_from_another_epoch_does_not_blind_the_receiver(caplog):
    inbox = PlanInbox(0, [1], LinkTable(), DT)
    for k in range(5):
        inbox.put(_plan(k))
        inbox.release(DT * (k + 1))
    inbox.put(_plan(5, epoch=EPOCH + 1, seq=2**40, y=9.0))  # forged: another epoch, a huge seq
    inbox.release(DT * 6)
    assert inbox.epoch_ignored == 1 and inbox.plans[1].pos[0, 1] == 0.0  # never used
    for k in range(5, 10):  # the real neighbour goes on
        inbox.put(_plan(k))
        assert inbox.has_plans_upto(k)
        inbox.release(DT * (k + 1))
        assert inbox.latest[1].header.seq == k and inbox.latest[1].header.epoch == EPOCH
    assert _x(inbox, 0.5) == pytest.approx(1.0)
    assert inbox.restarts[1] == 0 and inbox.received[1] == 10


def test_a_forged_huge_seq_in_the_real_epoch_is_implausible():
    inbox = PlanInbox(0, [1], LinkTable(), DT)
    for k in range(5):
        inbox.put(_plan(k))
        inbox.release(DT * (k + 1))
    inbox.put(_plan(5, seq=2**40, y=9.0))  # the real epoch copied off the wire, seq far ahead of t0
    inbox.put(_plan(5, seq=2**40, t0=2.0**40 * DT, y=9.0))  # seq consistent with t0, t0 in the future
    for k in range(5, 10):
        inbox.put(_plan(k))
        inbox.release(DT * (k + 1))
        assert inbox.latest[1].header.seq == k
    assert inbox.implausible == 2 and inbox.plans[1].pos[0, 1] == 0.0


def test_plans_from_the_future_are_rejected_and_never_hold_back_the_queue():
    inbox = PlanInbox(0, [1], LinkTable(), DT)
    inbox.put(_plan(0))
    inbox.release(DT)
    inbox.put(_plan(1, seq=1, t0=1e6, y=9.0))  # t0 far ahead of our clock (seq within bounds)
    inbox.put(_plan(2))
    inbox.release(DT * 3)
    assert inbox.implausible == 1 and inbox.latest[1].header.seq == 2
    inbox.put(_plan(5, t0=DT * 3 + 2.5 * DT))  # 2.5 ticks ahead of our clock: plausible, used once due
    inbox.release(DT * 3)
    assert inbox.implausible == 1 and inbox.latest[1].header.seq == 2
    inbox.release(DT * 6)
    assert inbox.latest[1].header.seq == 5


def test_a_restarted_sender_is_recognised_and_its_old_epoch_ignored(caplog):
    inbox = PlanInbox(0, [1], LinkTable(), DT)
    for k in range(10):
        inbox.put(_plan(k))
        inbox.release(DT * (k + 1))
    new = EPOCH + 7
    with caplog.at_level(logging.WARNING, logger="agents.inbox"):
        for n, k in enumerate(range(10, 14)):  # restarted: new epoch, seq from 0
            inbox.put(_plan(k, epoch=new, seq=n))
            assert inbox.has_plans_upto(0)
            inbox.release(DT * (k + 1))
    assert "neighbour 1 restarted" in caplog.text
    assert inbox.restarts[1] == 1 and inbox.epoch_ignored == 0
    assert inbox.latest[1].header.epoch == new and inbox.latest[1].header.seq == 3
    assert inbox.link_stats()["1->0"]["sent"] == 10 + 4
    inbox.put(_plan(9))  # a straggler of the old epoch
    inbox.release(DT * 15)
    assert inbox.epoch_ignored == 1 and inbox.latest[1].header.epoch == new
    inbox.put(_plan(14, epoch=new, seq=4))
    inbox.release(DT * 15)
    assert inbox.latest[1].header.seq == 4


def test_a_never_heard_neighbour_gets_its_assumed_trajectory_and_is_counted():
    inbox, pred = PlanInbox(0, [1], LinkTable(), DT), CountingCV()
    grid = DT * np.arange(N + 1)
    slot = np.zeros((N + 1, 6))
    slot[:, :3] = [1.5, 0.0, 2.0]
    assert inbox.neighbour_inputs(0.0, D_REF, pred, 0.3) == []  # nothing assumed: left out (counted)
    (nb,) = inbox.neighbour_inputs(0.0, D_REF, pred, 0.3, lambda j, times: slot, grid)
    assert nb.plan is None and inbox.unheard_ticks == 2 and inbox.never_heard == [1]
    (a,) = align_neighbours([nb], 0.0, grid, 0.5, 0.05, 0.3, 0.3)
    assert a.source == "assumed" and a.stale and not a.formation and a.d_sep == 0.5 + 0.05 + 0.3
    np.testing.assert_allclose(a.pos, slot[:, :3])
    inbox.put(_plan(0))
    inbox.release(DT)
    (nb,) = inbox.neighbour_inputs(DT, D_REF, pred, 0.3, lambda j, times: slot, grid + DT)
    assert nb.plan is not None and nb.assumed is None and inbox.never_heard == [] and inbox.unheard_ticks == 2


def _slot_of_1(offset_y: float):
    """assumed(j, times): neighbour 1's formation slot, flying +x at 2 m/s at height 2 (``offset_y`` from the
    path the plans of :func:`_plan` fly)."""

    def assumed(j, times):
        assert j == 1
        x = np.zeros((times.size, 6))
        x[:, 0], x[:, 1], x[:, 2], x[:, 3] = 2.0 * times, offset_y, 2.0, 2.0
        return x

    return assumed


def test_a_silent_neighbour_in_formation_flies_its_slot_offset_by_its_last_deviation():
    inbox, pred = _silent_inbox(), CountingCV()
    t = 2.0  # silent (last plan ended at 1.25 s), and 1 s past the forecast's hold time
    grid = t + DT * np.arange(N + 1)
    (nb,) = inbox.neighbour_inputs(t, D_REF, pred, 0.3, _slot_of_1(0.2), grid)
    assert pred.calls == 0 and nb.forecast is None and nb.in_formation and inbox.slot_ticks == 1
    (a,) = align_neighbours([nb], t, grid, 0.5, 0.05, 0.3, 0.3)
    assert a.source == "slot" and a.stale and not a.formation and a.d_sep == 0.5 + 0.05 + 0.3
    # it keeps flying (x = 2 t), not a ghost held at 1.45 s; y: slot 0.2 + its deviation -0.2 at the last plan
    np.testing.assert_allclose(a.pos[:, 0], 2.0 * grid, atol=1e-9)
    np.testing.assert_allclose(a.pos[:, 1], 0.0, atol=1e-12)
    # silent for SILENT_STOP_S: held at its last known position all the same
    t = 0.45 + SILENT_STOP_S
    (nb,) = inbox.neighbour_inputs(t, D_REF, pred, 0.3, _slot_of_1(0.2), t + DT * np.arange(N + 1))
    assert nb.slot is None and nb.last_t == pytest.approx(0.45)


def test_a_straggler_gives_no_formation_term_and_flies_the_forecast_when_silent():
    inbox, pred = PlanInbox(0, [1], LinkTable(), DT), CountingCV()
    far = _slot_of_1(1.5)  # its plans start 1.5 m from its slot: beyond FORMATION_GATE_M
    for k in range(10):
        inbox.put(_plan(k))
        t = DT * (k + 1)
        inbox.release(t)
        grid = t + DT * np.arange(N + 1)
        (nb,) = inbox.neighbour_inputs(t, D_REF, pred, 0.3, far, grid)
        (a,) = align_neighbours([nb], t, grid, 0.5, 0.05, 0.3, 0.3)
        assert a.source == "plan" and not a.stale and not a.formation  # fresh, avoided, never chased
        (near,) = inbox.neighbour_inputs(t, D_REF, pred, 0.3, _slot_of_1(0.5), grid)
        assert align_neighbours([near], t, grid, 0.5, 0.05, 0.3, 0.3)[0].formation  # within the gate: on
    assert inbox.stray_ticks == 10
    t = 1.3
    (nb,) = inbox.neighbour_inputs(t, D_REF, pred, 0.3, far, t + DT * np.arange(N + 1))
    assert nb.slot is None and nb.forecast is not None and pred.calls == 1
