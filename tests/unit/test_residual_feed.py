"""The agent's residual feed: condition built from its own measurements, guarded model calls."""

from types import SimpleNamespace

import numpy as np
import pytest

from agents.residual_feed import ResidualFeed
from swarmrt.residual.base import ZeroResidual

G = np.array([0.0, 0.0, -9.81])


class Recorder:
    name = "fake"

    def __init__(self, history=3, horizon=4, fail=False, value=0.5):
        self.history, self.horizon, self.fail, self.value = history, horizon, fail, value
        self.calls = []

    def forecast(self, hist, plan):
        self.calls.append((hist.copy(), plan.copy()))
        if self.fail:
            raise RuntimeError("boom")
        return np.full((hist.shape[0], self.horizon, 3), self.value), np.full(
            (hist.shape[0], self.horizon, 3), 0.1
        )


def fly(feed, ticks, dt=0.05, a=(0.2, 0.0, -0.1), u=(0.5, 0.0, 9.0), start=0):
    """Constant acceleration a and constant commanded u; returns the last forecast."""
    out = None
    for k in range(start, start + ticks):
        t = k * dt
        v = np.asarray(a) * t
        p = 0.5 * np.asarray(a) * t**2
        out = feed.forecast(k, t, p, v, None)
        feed.applied(k, np.asarray(u))
    return out


def test_history_features_and_observed_residual():
    m = Recorder()
    feed = ResidualFeed(m, dt=0.05, mass=1.2, gravity=G, nmpc_horizon=16)
    assert fly(feed, 3) == (None, None)  # warm-up: fewer than H + 1 states
    mean, std = fly(feed, 1, start=3)
    assert mean.shape == (4, 3) and std.shape == (4, 3) and np.allclose(mean, 0.5)
    hist, plan = m.calls[-1]
    assert hist.shape == (1, 3, 15) and plan.shape == (1, 4, 6)
    a, u = np.array([0.2, 0.0, -0.1]), np.array([0.5, 0.0, 9.0])
    assert np.allclose(hist[0, :, 6:9], a)  # (v_{m+1} - v_m) / dt
    assert np.allclose(hist[0, :, 9:12], u)
    assert np.allclose(hist[0, :, 12:15], u + 1.2 * G - 1.2 * a)  # Delta = u + m g - m a
    t = 3 * 0.05
    assert np.allclose(plan[0, 0], [*(0.5 * a * t**2), *(a * t)])  # row 0: measured now
    assert np.allclose(plan[0, 1:], plan[0, 0])  # no previous plan: held


def test_gap_in_ticks_restarts_the_history():
    m = Recorder()
    feed = ResidualFeed(m, dt=0.05, mass=1.0, gravity=G, nmpc_horizon=16)
    fly(feed, 5)
    n = len(m.calls)
    assert fly(feed, 3, start=7) == (None, None)  # ticks 5, 6 missing
    assert len(m.calls) == n
    assert fly(feed, 1, start=10)[0] is not None


def test_previous_plan_fills_the_planned_rows():
    m = Recorder(history=2, horizon=4)
    feed = ResidualFeed(m, dt=0.1, mass=1.0, gravity=G, nmpc_horizon=16)
    fly(feed, 3, dt=0.1)
    x_plan = np.arange(17 * 6, dtype=float).reshape(17, 6)
    prev = SimpleNamespace(t0=0.2, x_plan=x_plan)  # made one tick ago (k = 2)
    feed.forecast(3, 0.3, np.zeros(3), np.zeros(3), prev)
    plan = m.calls[-1][1][0]
    assert np.allclose(plan[0], 0.0)
    assert np.allclose(plan[1:], x_plan[2:5])  # rows j >= 1: x_plan[j + 1] (time t + j dt)
    feed.applied(3, np.zeros(3))
    feed.forecast(4, 0.4, np.zeros(3), np.zeros(3), SimpleNamespace(t0=0.0, x_plan=x_plan))  # stale plan
    assert np.allclose(m.calls[-1][1][0], 0.0)


@pytest.mark.parametrize("bad", ["raise", "nan"])
def test_model_failure_is_counted_and_gives_zero(bad):
    m = Recorder(fail=bad == "raise", value=np.nan if bad == "nan" else 0.5)
    feed = ResidualFeed(m, dt=0.05, mass=1.0, gravity=G, nmpc_horizon=16)
    assert fly(feed, 6) == (None, None)
    assert feed.failures == 6 - 3 and feed.last_error


def test_zero_model_is_inactive_and_horizon_capped_by_n():
    feed = ResidualFeed(ZeroResidual(8), dt=0.05, mass=1.0, gravity=G, nmpc_horizon=4)
    assert not feed.active and fly(feed, 5) == (None, None)
    m = Recorder(history=1, horizon=8)
    feed = ResidualFeed(m, dt=0.05, mass=1.0, gravity=G, nmpc_horizon=4)
    mean, _ = fly(feed, 3)
    assert mean.shape == (4, 3)


def test_history_free_model_gets_an_empty_history():
    """A per-state model (H = 0, like the GP) is conditioned from the first tick on."""
    m = Recorder(history=0, horizon=4)
    feed = ResidualFeed(m, dt=0.05, mass=1.0, gravity=G, nmpc_horizon=16)
    mean, _ = fly(feed, 1)
    assert mean is not None and feed.failures == 0
    hist, plan = m.calls[-1]
    assert hist.shape == (1, 0, 15) and plan.shape == (1, 4, 6)
    assert len(feed.ms) == 1


def test_implausible_forecast_is_rejected_and_counted():
    m = Recorder(value=5.0)  # |(5, 5, 5)| = 8.7 N per tick
    feed = ResidualFeed(m, dt=0.05, mass=1.0, gravity=G, nmpc_horizon=16, max_n=6.0)
    assert fly(feed, 6) == (None, None)
    assert feed.rejected == 3 and feed.failures == 0
    feed = ResidualFeed(Recorder(value=3.0), dt=0.05, mass=1.0, gravity=G, nmpc_horizon=16, max_n=6.0)
    assert fly(feed, 6)[0] is not None and feed.rejected == 0  # 5.2 N passes
