"""The diffusion spread widens the NMPC's separation margin (swarmrt.nmpc.margin) -- and reaches the solver."""

import numpy as np
import pytest

from swarmrt.neighbours import NeighbourInput
from swarmrt.nmpc import NmpcConfig, NmpcController
from swarmrt.nmpc.margin import uncertainty_margin
from swarmrt.trajectory import Trajectory4D


def test_wider_spread_gives_larger_margin():
    kw = dict(horizon=16, dt=0.05, mass=1.0, kappa=2.0, cap=10.0)
    spreads = [0.0, 0.05, 0.1, 0.2, 0.4]
    margins = [uncertainty_margin(np.full((8, 3), s), **kw) for s in spreads]
    assert margins[0] == 0.0
    assert all(b > a for a, b in zip(margins, margins[1:], strict=False))
    # the documented rule: kappa * max ||std_k|| * (N dt)^2 / (2 m)
    assert margins[2] == pytest.approx(2.0 * np.sqrt(3) * 0.1 * 0.8**2 / 2.0)


def test_margin_cap_none_and_worst_tick():
    kw = dict(horizon=16, dt=0.05, mass=1.0, kappa=2.0, cap=0.3)
    assert uncertainty_margin(None, **kw) == 0.0
    assert uncertainty_margin(np.full((8, 3), 100.0), **kw) == 0.3
    std = np.zeros((8, 3))
    std[5] = [0.0, 0.0, 0.1]
    assert uncertainty_margin(std, **kw) == pytest.approx(2.0 * 0.1 * 0.64 / 2.0)
    assert uncertainty_margin(np.full((8, 3), np.nan), **kw) == 0.3  # unknown spread: be conservative


def test_spread_reaches_the_solver_separation():
    cfg = NmpcConfig(max_neighbours=1, uncertainty_kappa=2.0, uncertainty_cap=1.0)
    ctrl = NmpcController(cfg)
    N, dt = cfg.horizon, cfg.dt
    x0 = np.array([0.0, 0.0, 2.0, 0, 0, 0])
    ref = np.tile(x0, (N + 1, 1))
    grid = dt * np.arange(N + 1)
    nb = NeighbourInput(uav=1, plan=Trajectory4D(grid, np.tile([1.0, 0.0, 2.0], (N + 1, 1))), d_ref=None)
    narrow = ctrl.step(0.0, x0, ref, [nb], np.zeros((8, 3)), np.zeros((8, 3)))
    ctrl.reset()
    wide = ctrl.step(0.0, x0, ref, [nb], np.zeros((8, 3)), np.full((8, 3), 0.3))
    assert narrow.sep_extra == 0.0 and wide.sep_extra > 0.3
    d_narrow = narrow.neighbours[0].d_sep
    assert wide.neighbours[0].d_sep == pytest.approx(d_narrow + wide.sep_extra)
