"""Classical predictors (cv, kf, kf-ca, ukf): interface, exactness on their own models, the ETH reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarmrt.predictor.classical import CLASSICAL, make_classical
from swarmrt.predictor.metrics import ade_fde

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real"
RATE = 2.5
DT = 1.0 / RATE


def _line(n_agents: int = 3) -> np.ndarray:
    """(1, A, 20, 3) straight lines at different constant 3-D velocities."""
    k = np.arange(20) * DT
    v = np.array([[0.7, -0.3, 0.1], [-1.2, 0.4, 0.0], [0.0, 0.0, 0.0]])[:n_agents]
    p0 = np.array([[1.0, 2.0, 3.0], [-4.0, 0.5, 1.0], [2.0, 2.0, 0.0]])[:n_agents]
    return (p0[:, None] + v[:, None] * k[None, :, None])[None]


def _circle(radius: float = 5.0, omega: float = 0.3, vz: float = 0.2) -> np.ndarray:
    th = omega * np.arange(20) * DT
    z = vz * np.arange(20) * DT
    return np.stack([radius * np.cos(th), radius * np.sin(th), z], -1)[None, None]


@pytest.mark.parametrize("name", list(CLASSICAL))
def test_interface_shapes_and_absent_agents(name):
    p = make_classical(name)
    assert p.name == name and p.params_m == 0
    past = np.concatenate([_line(3)[:, :, :8], _line(3)[:, :, :8] + 1.0])  # (2, 3, 8, 3)
    mask = np.array([[True, True, False], [True, True, True]])
    past[0, 2] = np.nan
    out = p.predict(past, mask, RATE)
    assert out.shape == (2, 3, 12, 3)
    assert np.all(np.isfinite(out[mask])) and np.all(np.isnan(out[~mask]))
    with pytest.raises(ValueError, match="non-finite"):
        p.predict(past, np.ones((2, 3), bool), RATE)
    with pytest.raises(ValueError, match="mask must be"):
        p.predict(past, mask[:, :2], RATE)


@pytest.mark.parametrize("name, tol", [("cv", 1e-9), ("kf", 1e-9), ("kf-ca", 1e-9), ("ukf", 0.1)])
def test_straight_line(name, tol):
    tr = _line()
    mask = np.ones((1, 3), bool)
    ade, fde = ade_fde(make_classical(name).predict(tr[:, :, :8], mask, RATE), tr[:, :, 8:], mask)
    assert ade < tol and fde < 2 * tol


def test_circle_ukf_beats_cv_and_kf():
    tr = _circle()
    mask = np.ones((1, 1), bool)
    res = {
        n: ade_fde(make_classical(n).predict(tr[:, :, :8], mask, RATE), tr[:, :, 8:], mask) for n in CLASSICAL
    }
    assert res["ukf"][0] < 0.2 and res["ukf"][1] < 0.3
    for other in ("cv", "kf", "kf-ca"):
        assert res["ukf"][0] < 0.25 * res[other][0] and res["ukf"][1] < 0.25 * res[other][1]


def test_cv_is_last_position_plus_k_last_steps():
    past = np.zeros((1, 1, 8, 3))
    past[0, 0, :, 0] = [0, 0, 0, 0, 0, 0, 1.0, 3.0]  # last step 2 m
    out = make_classical("cv").predict(past, np.ones((1, 1), bool), RATE)
    np.testing.assert_allclose(out[0, 0, :, 0], 3.0 + 2.0 * np.arange(1, 13))


def test_kalman_smooths_noise_better_than_cv():
    rng = np.random.default_rng(1)
    tr = np.repeat(_line(2), 200, axis=0)
    tr = tr + rng.normal(scale=0.05, size=tr.shape)
    mask = np.ones(tr.shape[:2], bool)
    cv = ade_fde(make_classical("cv").predict(tr[:, :, :8], mask, RATE), tr[:, :, 8:], mask)
    kf = ade_fde(make_classical("kf").predict(tr[:, :, :8], mask, RATE), tr[:, :, 8:], mask)
    assert kf[0] < cv[0] and kf[1] < cv[1]


def test_unknown_name():
    with pytest.raises(ValueError, match="available: cv, kf, kf-ca, ukf"):
        make_classical("lstm")


def test_cv_on_eth_test_matches_the_reference():
    root = REAL / "eth_ucy"
    if not (root / "eth" / "test").is_dir():
        pytest.skip(f"real data not available: {root}")
    from swarmrt.predictor.windows import windows_from_eth_ucy

    w = windows_from_eth_ucy(root, "eth", "test").check(8, 12)
    assert w.rate_hz == 2.5
    ade, fde = ade_fde(make_classical("cv").predict(w.past, w.mask, w.rate_hz), w.future, w.mask)
    # README reference, deterministic: eth 1.08 / 2.28
    assert ade == pytest.approx(1.08, abs=0.01) and fde == pytest.approx(2.28, abs=0.01)
