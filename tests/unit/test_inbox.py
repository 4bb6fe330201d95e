"""PlanInbox: plans become arrays once, and the neighbour predictor runs only for stale plans, its whole
forecast becoming the neighbour's trajectory over the horizon."""

import numpy as np

from agents.inbox import MAX_EXTRAPOLATION_S, PlanInbox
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


def _plan(k: int) -> PlanBroadcast:
    """UAV 1's plan of tick k: flying +x at 2 m/s from x = 0.1 k."""
    t0 = DT * k
    pos = np.column_stack([2.0 * (t0 + DT * np.arange(N + 1)), np.zeros(N + 1), np.full(N + 1, 2.0)])
    vel = np.tile([2.0, 0.0, 0.0], (N + 1, 1))
    return PlanBroadcast.from_arrays(Header(src="uav1", seq=k, stamp=t0), 1, t0, DT, pos, vel)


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


def test_a_stale_plan_flies_on_the_whole_forecast_held_after_one_second():
    inbox, pred = PlanInbox(0, [1], LinkTable(), DT), CountingCV()
    for k in range(10):  # plans up to tick 9 (t0 = 0.45 s), then silence
        inbox.put(_plan(k))
        inbox.release(DT * (k + 1))
    t = 1.0  # the last plan is 0.55 s old: stale
    (nb,) = inbox.neighbour_inputs(t, D_REF, pred, stale_after=0.3)
    assert pred.calls == 1 and inbox.forecasts == 1
    assert nb.forecast.pos.shape == (FORECAST_FRAMES + 1, 3)
    assert nb.forecast_until == 0.45 + MAX_EXTRAPOLATION_S
    grid = t + DT * np.arange(N + 1)
    (a,) = align_neighbours([nb], t, grid, 0.5, 0.05, 0.3, 0.3)
    assert a.stale and not a.formation and a.d_sep == 0.5 + 0.05 + 0.3
    # constant velocity from the plans' first samples: x = 2 t until 1.45 s, then held there
    want = 2.0 * np.minimum(grid, 0.45 + MAX_EXTRAPOLATION_S)
    np.testing.assert_allclose(a.pos[:, 0], want, atol=1e-9)
    assert np.ptp(a.pos[:, 0]) > 0.5  # it moves over the horizon, not one point held constant
