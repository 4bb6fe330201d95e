"""The downwash scenarios ``downwash-cross`` and ``stack-tight`` (swarmrt.scenarios.layers)."""

from __future__ import annotations

import numpy as np
import pytest

from swarmrt.config import ConfigError, load_config
from swarmrt.run.inprocess import run_inprocess
from swarmrt.scenarios import SCENARIOS, make_scenario


def _fd(ref, t: np.ndarray) -> None:
    h = 1e-5
    for i in range(ref.n_uav):
        r, rp, rm = ref.ref(i, t), ref.ref(i, t + h), ref.ref(i, t - h)
        np.testing.assert_allclose(r[:, 3:], (rp[:, :3] - rm[:, :3]) / (2 * h), atol=1e-5)
        np.testing.assert_allclose(ref.acc(i, t), (rp[:, 3:] - rm[:, 3:]) / (2 * h), atol=1e-4)
        p, v, a = ref.ref_all(t)
        np.testing.assert_allclose(p[:, i], r[:, :3], atol=1e-12)
        np.testing.assert_allclose(a[:, i], ref.acc(i, t), atol=1e-12)


@pytest.mark.parametrize("dz,speed", [(0.3, 2.0), (0.6, 4.0)])
def test_downwash_cross_passes(dz: float, speed: float) -> None:
    sc = make_scenario("downwash-cross", dz=dz, speed=speed)
    assert "downwash-cross" in SCENARIOS and sc.n_uav == 4
    t = np.arange(0.0, sc.duration, 0.001)
    p, v, _ = sc.reference.ref_all(t)
    _fd(sc.reference, t[::500])
    for up, low in ((0, 2), (1, 3)):
        rel = p[:, up] - p[:, low]
        np.testing.assert_allclose(rel[:, 2], dz, atol=1e-12)
        passes = np.flatnonzero(np.diff(np.sign(rel[:, 0])) != 0)  # the lower one crosses under
        omega = speed / 1.5  # a pass every pi / omega, the first at pi / (2 omega)
        assert len(passes) == int(np.floor(sc.duration * omega / np.pi + 0.5)) >= 8
        np.testing.assert_allclose(t[passes[0]], 0.5 * np.pi / omega, atol=2e-3)
        vrel = np.linalg.norm(v[passes, up] - v[passes, low], axis=1)
        np.testing.assert_allclose(vrel, speed, rtol=1e-3)
    d = sc.reference.d_ref()
    assert (
        d[0, 1] == d[2, 3] == pytest.approx(1.2) and d[0, 2] == d[1, 3] == d[0, 3] == 0.0
    )  # no formation term


def test_stack_tight_column() -> None:
    sc = make_scenario("stack-tight")
    ref = sc.reference
    t = np.arange(0.0, 20.0, 0.01)
    p, _, _ = ref.ref_all(t)
    _fd(ref, t[::100])
    np.testing.assert_allclose(np.diff(p[..., 2], axis=1), -0.6, atol=1e-12)  # UAV 0 on top, 0.6 m apart
    dxy = np.linalg.norm(p[:, 1, :2] - p[:, 0, :2], axis=1)
    assert dxy.min() < 0.011 and dxy.max() == pytest.approx(0.8, abs=1e-3)  # leaves, re-enters (0.01 s grid)
    np.testing.assert_allclose(p[:, 0, :2], p[:, 2, :2], atol=1e-12)
    cfg = load_config(None, ["scenario.name=stack-tight"])  # the default d_min (0.5 + 0.05) fits 0.6 m
    assert cfg.n_uav == 3
    with pytest.raises(ConfigError, match="d_min"):
        load_config(None, ["scenario.name=stack-tight", "nmpc.d_min=1.2"])


def test_downwash_cross_closed_loop_feels_the_wake() -> None:
    cfg = load_config("deploy/configs/residual-regime2.yaml", ["duration_s=4", "scenario.params.duration=4"])
    assert cfg.scenario.name == "downwash-cross" and cfg.sim.disturbances.actuator.enabled
    rec = run_inprocess(cfg)
    wake = rec.residual[:, 2:, 2]  # the lower layer's z residual: + when pushed down
    assert wake.max() > 1.5  # a pass at 0.79 s, 2.36 s, 3.93 s
    assert np.all(np.isfinite(rec.pos)) and np.max(np.abs(rec.pos[-1] - rec.ref[-1])) < 0.5
