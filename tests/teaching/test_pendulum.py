"""The pendulum rollouts against the physics and a plain-Python RK4 (SPEC section 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.teaching import (
    DIVERGENCE_BOUND,
    S1,
    S2,
    batch_rmse,
    downsample_rollout,
    rmse_error,
    rollout_rmse,
    simulate_rollout,
    target_rollout,
)
from app.teaching.pendulum import _sin

from .reference import rk4_reference

G = 9.81


def test_s1_conserves_energy_over_three_seconds() -> None:
    rollout = simulate_rollout(S1.theta_star, S1.x0, 3.0)
    q, qd = rollout.states[:, 0], rollout.states[:, 1]
    energy = qd**2 / 2 - G * np.cos(q)
    assert rollout.states.shape == (30001, 2)
    assert np.max(np.abs(energy - energy[0])) < 1e-9


def test_s1_swings_to_minus_pi_over_two_and_back() -> None:
    # The free pendulum from rest at pi/2 reaches -pi/2 half a period later.
    rollout = simulate_rollout(S1.theta_star, S1.x0, 3.0)
    assert rollout.states[:, 0].min() == pytest.approx(-math.pi / 2, abs=1e-6)
    assert np.abs(rollout.states[:, 1]).max() == pytest.approx(math.sqrt(2 * G), rel=1e-6)


def test_s2_falls_to_zero_without_crossing_it() -> None:
    rollout = simulate_rollout(S2.theta_star, S2.x0, 3.0)
    q = rollout.states[:, 0]
    assert np.all(q > 0)
    assert np.all(np.diff(q) <= 0)
    assert q[-1] < 1e-2


@pytest.mark.parametrize("theta", [(9.81, 0.0), (9.81, 6.264), (3.0, -0.7), (-2.0, 0.4)])
def test_rollout_agrees_with_plain_python_rk4(theta: tuple[float, float]) -> None:
    n_steps = 2000
    expected = np.array(rk4_reference(*theta, (math.pi / 2, 0.0), 1e-4, n_steps))
    rollout = simulate_rollout(theta, (math.pi / 2, 0.0), n_steps * 1e-4)
    np.testing.assert_allclose(rollout.states, expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(rollout.times, np.arange(n_steps + 1) * 1e-4)


def test_batch_errors_equal_single_rollout_errors() -> None:
    rng = np.random.default_rng(7)
    thetas = np.column_stack((G + rng.normal(0, 2, 150), rng.normal(0, 1, 150)))
    target = simulate_rollout(S1.theta_star, S1.x0, 0.3)
    e_rmse, diverged = batch_rmse(thetas, target)
    expected = [rmse_error(target.states, simulate_rollout(t, S1.x0, 0.3).states) for t in thetas]
    np.testing.assert_allclose(e_rmse, expected, rtol=1e-9)
    assert not diverged.any()


@pytest.mark.parametrize("theta", [(9.81, 0.0), (7.5, 1.25), (14.0, -0.3), (9.81, -20.0)])
def test_one_rollout_error_is_the_batch_lane_and_the_stored_rollout_error(
    theta: tuple[float, float],
) -> None:
    target = target_rollout(S1)
    e_rmse, diverged = rollout_rmse(theta, target)
    batch_e_rmse, batch_diverged = batch_rmse([theta], target)
    # The same arithmetic as a lane of the batch kernel: the same number, bit for bit.
    assert (e_rmse, diverged) == (float(batch_e_rmse[0]), bool(batch_diverged[0]))
    learnt = simulate_rollout(theta, S1.x0, S1.duration)
    assert diverged == learnt.diverged
    assert e_rmse == pytest.approx(rmse_error(target.states, learnt.states), rel=1e-12)


def test_batch_agrees_with_plain_python_rk4() -> None:
    target = simulate_rollout(S2.theta_star, S2.x0, 0.2)
    theta = (7.5, 1.25)
    learnt = np.array(rk4_reference(*theta, S2.x0, 1e-4, 2000))
    expected = np.mean(np.linalg.norm(learnt[1:] - target.states[1:], axis=1))
    e_rmse, _ = batch_rmse([theta], target)
    assert e_rmse[0] == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("theta", [(9.81, -20.0), (-50.0, -8.0), (1e200, 1e200), (9.81, -1e9)])
def test_divergent_controller_is_flagged_and_stays_finite(theta: tuple[float, float]) -> None:
    rollout = simulate_rollout(theta, S1.x0, 3.0)
    assert rollout.diverged
    assert np.all(np.isfinite(rollout.states))
    assert np.abs(rollout.states).max() <= DIVERGENCE_BOUND
    # Held: the state does not move after it reached the bound.
    assert np.array_equal(rollout.states[-1], rollout.states[-2])
    target = target_rollout(S1)
    e_rmse, diverged = batch_rmse([theta, S1.theta_star], target)
    assert diverged.tolist() == [True, False]
    assert np.all(np.isfinite(e_rmse))
    assert e_rmse[0] == pytest.approx(rmse_error(target.states, rollout.states), rel=1e-9)
    assert e_rmse[1] == 0.0


def test_stable_controller_is_not_flagged() -> None:
    assert not simulate_rollout((9.81, 0.5), S1.x0, 3.0).diverged


def test_target_rollout_is_shared_and_read_only() -> None:
    first = target_rollout(S1)
    assert target_rollout(S1) is first
    with pytest.raises(ValueError):
        first.states[0, 0] = 0.0


def test_downsample_gives_one_frame_per_period() -> None:
    rollout = simulate_rollout(S1.theta_star, S1.x0, 3.0)
    times, q, qd = downsample_rollout(rollout, fps=60)
    assert times.size == 181
    np.testing.assert_allclose(times, np.arange(181) / 60, atol=1e-4 / 2)
    assert q[0] == S1.x0[0] and qd[0] == S1.x0[1]
    np.testing.assert_array_equal(q[-1], rollout.states[-1, 0])


@pytest.mark.parametrize(
    "kwargs",
    [
        {"theta": (1.0,)},
        {"theta": (math.nan, 0.0)},
        {"theta": (1.0, 0.0), "dt": 0.0},
        {"theta": (1.0, 0.0), "duration": -1.0},
        {"theta": (1.0, 0.0), "x0": (math.inf, 0.0)},
    ],
)
def test_rollout_rejects_bad_input(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        simulate_rollout(**kwargs)


def test_kernel_sine_is_within_an_ulp_of_libm_up_to_the_divergence_bound() -> None:
    rng = np.random.default_rng(8)
    xs = np.concatenate((rng.uniform(-4.0, 4.0, 5000), rng.uniform(-1e6, 1e6, 5000)))
    xs = np.concatenate((xs, [0.0, math.pi / 2, -math.pi, math.pi, 1e6, -1e6]))
    ours = np.array([_sin(x) for x in xs])
    np.testing.assert_allclose(ours, np.sin(xs), rtol=0, atol=4.5e-16)


@settings(max_examples=60, deadline=None)
@given(st.floats(-1e12, 1e12), st.floats(-1e12, 1e12))
def test_no_controller_yields_nan_or_inf(k: float, d: float) -> None:
    rollout = simulate_rollout((k, d), S1.x0, 0.05)
    assert np.all(np.abs(rollout.states) <= DIVERGENCE_BOUND)
    target = simulate_rollout(S1.theta_star, S1.x0, 0.05)
    e_rmse, diverged = batch_rmse([(k, d)], target)
    assert math.isfinite(e_rmse[0]) and diverged[0] == rollout.diverged
