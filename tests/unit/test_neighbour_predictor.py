"""The learned predictor behind the agent's neighbour-predictor interface (shipped checkpoint)."""

from importlib import resources

import numpy as np
import pytest

pytest.importorskip("torch")

from swarmrt.config import load_config  # noqa: E402
from swarmrt.predictor import ConstantVelocityPredictor, make_predictor  # noqa: E402
from swarmrt.run.inprocess import run_inprocess  # noqa: E402

CKPT = str(resources.files("swarmrt.predictor").joinpath("checkpoints", "ours.pt"))


def _line(n=21, dt=0.05, v=(2.0, -1.0, 0.2)):
    t = 10.0 + dt * np.arange(n)
    return t, np.array([1.0, 2.0, 3.0]) + np.outer(t - t[0], v)


def test_matches_the_window_model_on_its_frames_and_tracks_a_line():
    pred = make_predictor("learned", CKPT)
    t, p = _line()
    tq = t[-1] + np.arange(1, 13) / 10.0
    got = pred.predict(t, p, tq)
    grid = t[-1] - 0.7 + np.arange(8) / 10.0
    past = np.stack([np.interp(grid, t, p[:, a]) for a in range(3)], axis=1)
    direct = pred.model.predict(past[None, None], np.ones((1, 1), bool), 10.0)[0, 0]
    np.testing.assert_allclose(got, direct, atol=1e-9)
    truth = ConstantVelocityPredictor().predict(t, p, tq)
    assert np.max(np.linalg.norm(got - truth, axis=1)) < 0.3  # a straight line stays (nearly) straight
    assert pred.fallbacks == 0


def test_short_history_or_far_query_falls_back_to_cv():
    pred = make_predictor("learned", CKPT)
    t, p = _line(n=6)  # 0.25 s: less than the 8 frames at 10 Hz
    np.testing.assert_allclose(
        pred.predict(t, p, t[-1:] + 0.3), ConstantVelocityPredictor().predict(t, p, t[-1:] + 0.3)
    )
    t, p = _line()
    pred.predict(t, p, t[-1:] + 2.0)  # beyond the 1.2 s forecast
    assert pred.fallbacks == 2


def test_bad_config_is_named_and_agents_fly_with_it():
    with pytest.raises(ValueError, match="agent.predictor_ckpt"):
        make_predictor("learned")
    cfg = load_config(None, ["duration_s=2.0", "agent.predictor=learned", "links.default.loss=0.3"])
    rec = run_inprocess(cfg)
    assert np.all(rec.status == "ok")
    used = [a.predictor for a in rec.agents]
    assert all(u.name == "learned" for u in used)


def test_forecast_is_the_model_frames_as_a_trajectory_from_the_last_observation():
    from swarmrt.predictor import FORECAST_FRAMES, NeighbourPredictor

    pred = make_predictor("learned", CKPT)
    assert isinstance(pred, NeighbourPredictor)
    t, p = _line()
    f = pred.forecast(t, p)
    assert f.pos.shape == (FORECAST_FRAMES + 1, 3) and f.t[0] == t[-1]
    np.testing.assert_allclose(f.pos[0], p[-1], atol=1e-12)
    np.testing.assert_allclose(f.pos[1:], pred.predict(t, p, t[-1] + np.arange(1, 13) / 10.0), atol=1e-12)
