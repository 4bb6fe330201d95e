"""The low-pass disturbance observer ``dob``: analytic step response, recursion, history, registry, sweep."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarmrt.residual import NO_CHECKPOINT, make_residual
from swarmrt.residual.base import HoldLastResidual
from swarmrt.residual.learned import ResidualWindows
from swarmrt.residual.observer import DOBResidual, dob_alpha, dob_history, lowpass_last
from swarmrt.residual.sweep import sweep

DT, T = 0.05, 8


def _hist(delta: np.ndarray) -> np.ndarray:
    """hist (B, H, 15) whose observed-Delta columns are ``delta`` (B, H, 3), the rest noise (must be unused)."""
    h = np.random.default_rng(0).normal(size=(*delta.shape[:2], 15))
    h[..., 12:15] = delta
    return h


@pytest.mark.parametrize("fc", [0.5, 1.0, 3.0])
def test_step_response_is_the_analytic_first_order_filter(fc):
    m = DOBResidual(T, fc)
    H = m.history
    for steps_after in (1, 2, 5, H - 3):
        d = np.zeros((1, H, 3))
        d[0, H - steps_after :] = [1.0, -2.0, 0.5]  # the step reaches the last `steps_after` rows
        mean, std = m.forecast(_hist(d), np.zeros((1, T, 6)))
        gain = 1.0 - math.exp(-2 * math.pi * fc * steps_after * DT)  # 1 - e^{-t / tau} at t = steps_after dt
        np.testing.assert_allclose(mean[0], np.tile([1.0, -2.0, 0.5], (T, 1)) * gain, rtol=0, atol=1e-12)
        assert not std.any()


def test_lowpass_equals_the_recursion_and_history_bounds_the_start_weight():
    x = np.random.default_rng(1).normal(size=(4, 30, 3))
    a = dob_alpha(2.0)
    y = x[:, 0].copy()
    for k in range(1, 30):
        y = (1 - a) * y + a * x[:, k]
    np.testing.assert_allclose(lowpass_last(x, a), y, rtol=0, atol=1e-12)
    for fc in (0.25, 1.0, 4.0):
        a, H = dob_alpha(fc), dob_history(fc)
        assert (1 - a) ** (H - 1) <= 1e-3 < (1 - a) ** (H - 2)


def test_infinite_cutoff_is_hold_and_constant_input_is_exact():
    h = _hist(np.random.default_rng(2).normal(size=(3, 1, 3)))
    np.testing.assert_array_equal(
        DOBResidual(T, math.inf).forecast(h, np.zeros((3, T, 6)))[0],
        HoldLastResidual(T).forecast(h, np.zeros((3, T, 6)))[0],
    )
    m = DOBResidual(T, 1.0)
    c = np.broadcast_to([0.3, -0.7, 2.0], (2, m.history, 3))
    np.testing.assert_allclose(
        m.forecast(_hist(c), np.zeros((2, T, 6)))[0], np.broadcast_to(c[:, :1], (2, T, 3))
    )


def test_registry_and_bad_input():
    assert "dob" in NO_CHECKPOINT
    m = make_residual("dob", horizon=12)
    assert (m.name, m.horizon, m.history) == ("dob", 8, dob_history(m.cutoff_hz))
    with pytest.raises(ValueError, match="hist must have shape"):
        m.forecast(np.zeros((1, 3, 15)), np.zeros((1, 8, 6)))
    with pytest.raises(ValueError, match="cutoff"):
        DOBResidual(T, 0.0)


def test_sweep_picks_the_lowest_val_error_and_reports_every_cutoff():
    """Slow sinusoid + white noise: a finite cutoff beats hold, the pick is the argmin over the rows."""
    rng = np.random.default_rng(3)
    n, H = 400, 100
    t = (np.arange(n)[:, None] + np.arange(H + T)[None]) * DT
    sig = np.sin(2 * np.pi * 0.2 * t)[..., None] + rng.normal(0, 0.3, (n, H + T, 3))
    w = ResidualWindows(_hist(sig[:, :H]), np.zeros((n, T, 6)), sig[:, H:], np.full(n, "syn"))
    out = sweep({"val": w, "test": w}, [0.25, 1.0, 4.0, math.inf], [1.0, 2.0])
    dob = [r for r in out["rows"] if r["method"] == "dob"]
    assert [r["cutoff_hz"] for r in dob] == [0.25, 1.0, 4.0, "inf"]
    assert out["best"]["dob"] is min(dob, key=lambda r: r["val"]["horizon"])
    assert out["best"]["dob"]["cutoff_hz"] != "inf"
    assert out["best"]["dob"]["val"]["horizon"] < dob[-1]["val"]["horizon"]
    assert len([r for r in out["rows"] if r["method"] == "l1"]) == 8


def test_eval_control_flies_the_observer_baselines(tmp_path):
    """``dob`` and ``l1`` are eval methods: they fly in closed loop and cut the nominal tracking error."""
    import json

    from swarmrt.cli import main

    out = tmp_path / "r.json"
    argv = [
        "eval",
        "control",
        "--methods",
        "dnmpc,dob,l1",
        "--scenarios",
        "L",
        "--seeds",
        "1",
        "--duration",
        "4",
    ]
    assert main([*argv, "--jobs", "1", "--json", str(out)]) == 0
    rows = {r["method"]: r for r in json.loads(out.read_text())["rows"]}
    assert set(rows) == {"dnmpc", "dob", "l1"} and all(r["scenario"] == "L" for r in rows.values())
    for m in ("dob", "l1"):
        assert rows[m]["tracking_err_m"]["mean"] < 0.5 * rows["dnmpc"]["tracking_err_m"]["mean"]
        assert rows[m]["force_err_n"]["mean"] < rows["dnmpc"]["force_err_n"]["mean"]
    with pytest.raises(SystemExit, match="not trainable here"):
        main(["eval", "noise", "--methods", "dnn+dob", "--seeds", "1"])
