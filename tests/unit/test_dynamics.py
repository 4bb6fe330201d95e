import casadi as ca
import numpy as np
import pytest

from swarmrt.dynamics import PointMassParams, f_cont_np, step_function, step_np


@pytest.mark.parametrize("dt", [0.05, 0.02])
def test_casadi_and_numpy_twins_agree(dt):
    p = PointMassParams(mass=1.3)
    f = step_function(p, dt)
    rng = np.random.default_rng(0)
    for _ in range(50):
        x, u, d = rng.normal(size=6), rng.normal(size=3) * 5, rng.normal(size=3)
        np.testing.assert_allclose(np.asarray(f(x, u, d)).ravel(), step_np(p, x, u, d, dt), atol=1e-12)


def test_zoh_is_exact_against_fine_rk4():
    p, dt = PointMassParams(), 0.05
    x, u, d = np.array([1, 2, 3, 0.5, -0.2, 0.1]), np.array([0.3, -0.1, 10.0]), np.array([0.1, 0.0, -0.2])
    xs, h = x.copy(), dt / 1000
    for _ in range(1000):
        k1 = f_cont_np(p, xs, u, d)
        k2 = f_cont_np(p, xs + h / 2 * k1, u, d)
        k3 = f_cont_np(p, xs + h / 2 * k2, u, d)
        k4 = f_cont_np(p, xs + h * k3, u, d)
        xs = xs + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(step_np(p, x, u, d, dt), xs, atol=1e-10)


def test_hover_force_gives_zero_acceleration_and_gravity_is_outside_u():
    p = PointMassParams(mass=2.0)
    d = np.array([0.2, -0.1, 0.5])
    x = np.array([0, 0, 1, 0, 0, 0.0])
    np.testing.assert_allclose(step_np(p, x, p.hover_force(d), d, 0.05), x, atol=1e-12)
    # zero force: free fall at g
    x1 = step_np(p, x, np.zeros(3), np.zeros(3), 0.1)
    assert x1[5] == pytest.approx(-0.981)


def test_bad_params_are_rejected():
    with pytest.raises(ValueError, match="mass"):
        PointMassParams(mass=-1)
    with pytest.raises(ValueError, match="g0"):
        PointMassParams(g0=float("nan"))


def test_symbolic_step_is_casadi_function():
    f = step_function(PointMassParams(), 0.05)
    assert isinstance(f, ca.Function) and f.name_in() == ["x", "u", "delta"]


def test_lifted_rollout_equals_stepping():
    from swarmrt.dynamics import lifted_zoh

    p, dt, n = PointMassParams(mass=1.4), 0.05, 7
    rng = np.random.default_rng(2)
    x0, u, d = rng.normal(size=6), rng.normal(size=(n, 3)) * 4, rng.normal(size=(n, 3))
    phi, gamma = lifted_zoh(dt, n)
    a = (u - d) / p.mass + p.gravity
    xs = (phi @ x0 + gamma @ a.ravel()).reshape(n + 1, 6)
    x = x0
    for k in range(n):
        np.testing.assert_allclose(xs[k], x, atol=1e-12)
        x = step_np(p, x, u[k], d[k], dt)
    np.testing.assert_allclose(xs[n], x, atol=1e-12)
