import numpy as np
import pytest

from swarmrt.trajectory import Trajectory4D


def test_sampling_is_by_absolute_time_so_a_late_plan_is_shifted_by_its_age():
    # plan made at t0 = 10.0 with dt 0.05: moving +x at 2 m/s
    t0, dt = 10.0, 0.05
    pos = np.column_stack([2.0 * dt * np.arange(17), np.zeros(17), np.ones(17)])
    plan = Trajectory4D.from_grid(t0, dt, pos)
    age = 0.15  # received three ticks late
    grid = t0 + age + dt * np.arange(5)
    np.testing.assert_allclose(plan.sample(grid), pos[3:8], atol=1e-12)


def test_constant_velocity_extrapolation_past_the_end():
    plan = Trajectory4D.from_grid(
        0.0,
        0.1,
        np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]]),
        vel=np.array([[10, 0, 0], [10, 0, 0], [10, 1, 0.0]]),
    )
    out = plan.sample(np.array([0.2, 0.3, 0.5]))
    np.testing.assert_allclose(out, [[2, 0, 0], [3, 0.1, 0], [5, 0.3, 0]], atol=1e-12)
    no_vel = Trajectory4D.from_grid(0.0, 0.1, np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]]))
    np.testing.assert_allclose(no_vel.sample(np.array([0.4])), [[4, 0, 0]], atol=1e-12)


def test_before_start_holds_first_sample_and_interpolates_inside():
    plan = Trajectory4D(np.array([1.0, 2.0]), np.array([[0, 0, 0], [2, 4, 6.0]]))
    np.testing.assert_allclose(plan.sample(np.array([0.0, 1.5])), [[0, 0, 0], [1, 2, 3]])


@pytest.mark.parametrize("t,pos", [([0.0, 0.0], [[0, 0, 0], [1, 1, 1]]), ([0.0], [[0, 0]]), ([], [])])
def test_invalid_trajectories_raise(t, pos):
    with pytest.raises(ValueError):
        Trajectory4D(np.array(t), np.array(pos))


def test_is_finite_detects_nan():
    assert not Trajectory4D(np.array([0.0]), np.array([[np.nan, 0, 0]])).is_finite()
