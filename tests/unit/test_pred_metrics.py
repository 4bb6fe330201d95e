"""ADE / FDE on hand-computed cases: deterministic, best-of-S, masking, summaries."""

from __future__ import annotations

import numpy as np
import pytest

from swarmrt.predictor.metrics import ade_fde, format_summary, per_agent, protocol, summarize


def _truth(B: int = 2, A: int = 3, T: int = 12) -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.normal(size=(B, A, T, 3)).cumsum(axis=2)


def test_constant_offset_of_one_metre():
    fut = _truth()
    mask = np.ones(fut.shape[:2], bool)
    ade, fde = ade_fde(fut + np.array([0.6, 0.0, 0.8]), fut, mask)
    assert ade == pytest.approx(1.0) and fde == pytest.approx(1.0)


def test_growing_error_hand_computed():
    fut = np.zeros((1, 1, 4, 3))
    pred = fut.copy()
    pred[0, 0, :, 0] = [0.0, 1.0, 2.0, 5.0]  # errors 0, 1, 2, 5
    ade, fde = ade_fde(pred, fut, np.ones((1, 1), bool))
    assert ade == pytest.approx(2.0) and fde == pytest.approx(5.0)


def test_mean_over_present_agents_not_windows():
    fut = np.zeros((2, 2, 12, 3))
    pred = fut.copy()
    pred[0, 0, :, 1] = 3.0  # error 3 (window 0, agent 0)
    pred[0, 1, :, 1] = 1.0  # error 1
    pred[1, 0, :, 1] = 5.0  # error 5; window 1 agent 1 absent
    pred[1, 1] = np.nan
    fut[1, 1] = np.nan
    mask = np.array([[True, True], [True, False]])
    # (3 + 1 + 5) / 3 = 3, not the mean of window means (2 + 5) / 2 = 3.5
    assert ade_fde(pred, fut, mask) == pytest.approx((3.0, 3.0))
    mask2 = np.array([[True, False], [True, False]])
    assert ade_fde(pred, fut, mask2) == pytest.approx((4.0, 4.0))
    ade, fde = per_agent(pred, fut, mask)
    np.testing.assert_allclose(ade, [3, 1, 5])


def test_best_of_two_picks_the_closer_sample():
    fut = _truth(1, 2)
    mask = np.ones((1, 2), bool)
    far = fut + np.array([0, 2.0, 0])
    near = fut + np.array([0, 0, 0.5])
    s = np.stack([far, near], axis=2)  # (B, A, S=2, T, 3)
    s[0, 1] = s[0, 1, ::-1]  # agent 1: near first; still min per agent
    assert ade_fde(s, fut, mask) == pytest.approx((0.5, 0.5))
    # ADE and FDE minimised separately: sample 0 best on average, sample 1 best at the end
    f = np.zeros((1, 1, 2, 3))
    a = f.copy()
    a[0, 0, :, 0] = [0.0, 2.0]  # ADE 1, FDE 2
    b = f.copy()
    b[0, 0, :, 0] = [3.0, 1.5]  # ADE 2.25, FDE 1.5
    assert ade_fde(np.stack([a, b], 2), f, np.ones((1, 1), bool)) == pytest.approx((1.0, 1.5))


def test_shape_and_content_errors():
    fut = _truth()
    mask = np.ones(fut.shape[:2], bool)
    with pytest.raises(ValueError, match="pred must be"):
        ade_fde(fut[:, :, :11], fut, mask)
    with pytest.raises(ValueError, match="mask must be"):
        ade_fde(fut, fut, mask[:, :2])
    with pytest.raises(ValueError, match="no present agents"):
        ade_fde(fut, fut, np.zeros_like(mask))
    bad = fut.copy()
    bad[0, 0, 3, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        ade_fde(bad, fut, mask)


def test_summarize_and_protocol():
    s = summarize({"eth": (1.0, 2.0), "hotel": (0.5, 1.0)}, samples=20)
    assert s["protocol"] == "best-of-20" and protocol(1) == "deterministic"
    assert s["average"] == pytest.approx({"ade": 0.75, "fde": 1.5})
    assert s["datasets"]["hotel"] == {"ade": 0.5, "fde": 1.0}
    txt = format_summary(s)
    assert "best-of-20" in txt and "average" in txt and "0.750 / 1.500" in txt
    with pytest.raises(ValueError):
        summarize({})
