"""Demonstrations of actions at given states (SPEC section 7): the optimal action, the
learner that takes the participant's actions as they are, the action error, the bound, and
what an actions submission stores. Expected values are worked out by hand from the SPEC's
formulas."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from app.teaching import (
    A1,
    S1,
    S2,
    InvalidActions,
    action_error,
    clip_actions,
    evaluate_actions,
    evaluate_demonstration,
    get_robot,
    learn_from_actions,
    optimal_action,
    optimal_actions,
    validate_actions,
)

PENDULUM = get_robot("pendulum")
ARM = get_robot("arm")
G = 9.81

# The arm's given states 0, e1, e2, e3, e4 (positions in m, velocities in m/s): their
# features (x, 1) make Phi^T = [[0, 0, 0, 0, 1], [1, 0, 0, 0, 1], ...], easy to invert.
ARM_UNIT_STATES = np.vstack((np.zeros(4), np.eye(4)))


def test_the_optimal_torque_is_k_sin_q_plus_d_qd() -> None:
    # S2: theta* = (g, 2 sqrt(g)); at q = pi/6 sin q = 1/2, so u = g/2 + 2 sqrt(g) * 1.5.
    assert optimal_action(S2, (math.pi / 6, 1.5)) == pytest.approx(G / 2 + 3 * math.sqrt(G))
    np.testing.assert_allclose(
        optimal_actions(S1, [[math.pi / 2, 0.0], [-math.pi / 2, 3.0], [0.0, 4.0]]),
        [[G], [-G], [0.0]],
        atol=1e-12,
    )


def test_the_optimal_force_is_theta_star_times_position_velocity_and_one() -> None:
    # A1 = [[-1, 0, -3, 0, 0.8], [0, -1, 0, -3, 1.2]] at p = (0.5, 1), pd = (0.2, -0.4):
    # fx = -0.5 - 0.6 + 0.8, fy = -1 + 1.2 + 1.2.
    fx, fy = optimal_action(A1, (0.5, 1.0, 0.2, -0.4))  # type: ignore[misc]
    assert (fx, fy) == (pytest.approx(-0.3), pytest.approx(1.4))
    np.testing.assert_allclose(
        optimal_actions(A1, ARM_UNIT_STATES),
        [[0.8, 1.2], [-0.2, 1.2], [0.8, 0.2], [-2.2, 1.2], [0.8, -1.8]],
        atol=1e-12,
    )


@settings(max_examples=40, deadline=None)
@given(
    n_extra=st.integers(0, 4),
    unit=arrays(np.float64, (9, 2), elements=st.floats(0.0, 1.0)),
)
def test_the_pendulum_learns_theta_star_exactly_from_its_optimal_torques(
    n_extra: int, unit: np.ndarray
) -> None:
    states = PENDULUM.from_unit_cube(unit[: 2 + n_extra], PENDULUM.domain())
    # General position: the features span the plane (smallest singular value not tiny).
    assume(np.linalg.svd(PENDULUM.features(states), compute_uv=False)[-1] > 1e-2)
    for skill in (S1, S2):
        theta = learn_from_actions(PENDULUM, states, optimal_actions(skill, states), lam=0.0)
        np.testing.assert_allclose(theta, [skill.theta_star], atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(n_extra=st.integers(0, 4), seed=st.integers(0, 2**32 - 1))
def test_the_arm_learns_theta_star_exactly_from_its_optimal_forces(n_extra: int, seed: int) -> None:
    # States drawn from the reachable workspace by a seed: most of the unit cube lies beyond
    # the reach, so arrays of it are filtered away too often (hypothesis's health check).
    states = ARM.sample_domain(np.random.default_rng(seed), 5 + n_extra, ARM.domain())
    assume(np.linalg.svd(ARM.features(states), compute_uv=False)[-1] > 1e-2)
    theta = learn_from_actions(ARM, states, optimal_actions(A1, states), lam=0.0)
    np.testing.assert_allclose(theta, A1.theta_star_matrix, atol=1e-8)


def test_the_ridge_solution_is_the_direct_solve_of_eq_lipsolve() -> None:
    rng = np.random.default_rng(4)
    lam = 0.5  # large, so that the regularisation shows
    states = ARM.sample_domain(rng, 7, ARM.domain())
    forces = rng.uniform(-2.0, 2.0, size=(7, 2))
    Phi = np.vstack((states.T, np.ones(7)))  # s x N, phi = (px, py, pxd, pyd, 1)
    expected = forces.T @ Phi.T @ np.linalg.inv(Phi @ Phi.T + lam * np.eye(5))
    np.testing.assert_allclose(learn_from_actions(ARM, states, forces, lam), expected, rtol=1e-10)

    pendulum_states = np.array([[0.3, 1.0], [-1.2, -2.0], [2.5, 0.5]])
    torques = np.array([[1.0], [-3.0], [2.0]])
    Phi = np.vstack((np.sin(pendulum_states[:, 0]), pendulum_states[:, 1]))
    expected = torques.T @ Phi.T @ np.linalg.inv(Phi @ Phi.T + lam * np.eye(2))
    np.testing.assert_allclose(
        learn_from_actions(PENDULUM, pendulum_states, torques, lam), expected, rtol=1e-10
    )


def test_the_action_error_is_the_mean_miss_over_the_largest_optimal_action() -> None:
    states = [[math.pi / 2, 0.0], [-math.pi / 6, 0.0]]  # u* = g and -g/2
    optimal = optimal_actions(S1, states)
    assert action_error(optimal, optimal) == 0.0
    missed = optimal + np.array([[1.0], [-2.0]])  # misses of 1 and 2
    assert action_error(missed, optimal) == pytest.approx(1.5 / G)

    # The arm: a miss (0.3, 0.4) of length 0.5 at the origin only; the largest optimal force
    # among the states 0, e1..e4 is (-2.2, 1.2) at e3.
    forces = optimal_actions(A1, ARM_UNIT_STATES)
    missed = forces.copy()
    missed[0] += (0.3, 0.4)
    assert action_error(missed, forces) == pytest.approx(0.1 / math.sqrt(6.28))


def test_the_action_error_is_undefined_when_every_optimal_action_is_zero() -> None:
    with pytest.raises(ValueError, match="optimal action is zero at every given state"):
        action_error([[1.0], [2.0]], [[0.0], [0.0]])


def test_the_learner_gets_the_actions_as_set_with_no_noise() -> None:
    # Phi = I at (pi/2, 0) and (0, 1), so Theta~ - Theta* is the miss itself (up to lambda):
    # E_l2 = |(0.3, -0.4)| = 0.5, and again on every call: nothing is drawn.
    states = [[math.pi / 2, 0.0], [0.0, 1.0]]
    set_torques = optimal_actions(S1, states)[:, 0] + [0.3, -0.4]
    first = evaluate_actions(S1, states, set_torques, bound=20.0)
    second = evaluate_actions(S1, states, set_torques, bound=20.0)
    assert first == second
    assert first.e_l2 == pytest.approx(0.5, abs=1e-5)
    np.testing.assert_allclose(first.theta, [G + 0.3, -0.4], atol=1e-5)

    exact = evaluate_actions(S1, states, optimal_actions(S1, states), bound=20.0)
    assert exact.e_l2 < 1e-5 and exact.action_error == 0.0
    # The same states in states mode: the teacher's noise eps is all of E_l2 there.
    noisy = evaluate_demonstration(S1, states, [0.3, -0.4])
    assert noisy.e_l2 == pytest.approx(0.5, abs=1e-5)


def test_an_arm_submission_of_actions_stores_its_measures() -> None:
    # A miss d = (0.3, 0.4) at the origin: Delta phi(0) = d and Delta phi(e_j) = 0 give
    # the columns Delta = (-d, -d, -d, -d, d), so E_l2 = sqrt(5) |d|.
    forces = optimal_actions(A1, ARM_UNIT_STATES)
    forces[0] += (0.3, 0.4)
    result = evaluate_actions(A1, ARM_UNIT_STATES, forces, bound=3.0)
    stored = result
    assert stored.e_l2 == pytest.approx(math.sqrt(5) * 0.5, abs=1e-4)  # lambda's bias
    assert result.action_error == pytest.approx(0.1 / math.sqrt(6.28))
    assert stored.theta_shape == (2, 5) and len(stored.theta) == 10
    np.testing.assert_allclose(result.actions, forces)
    np.testing.assert_allclose(result.optimal_actions, optimal_actions(A1, ARM_UNIT_STATES))
    # Phi is stored s x N. phibar = (px / 2, py / 2, pxd / 1.5, pyd / 1.5, 1) / sqrt(5): less
    # the row of the origin, Phibar is diagonal, so |det Phibar| = (1/2)^2 (2/3)^2 / 5^(5/2).
    np.testing.assert_allclose(stored.phi, np.vstack((ARM_UNIT_STATES.T, np.ones(5))))
    assert stored.abs_det_phibar == pytest.approx(5**-2.5 / 9)
    # E_RMSE is the learnt controller's rollout against the target.
    e_rmse, diverged = ARM.rollout_rmse(
        np.reshape(stored.theta, (2, 5)), ARM.simulate(A1.theta_star_matrix, A1.x0, 10.0)
    )
    assert stored.e_rmse == pytest.approx(e_rmse, rel=1e-9) and stored.diverged == diverged


def test_a_pendulum_submission_of_actions_is_stored_as_the_states_mode_stores_theta() -> None:
    states = [[1.5, 4.0], [-1.5, 4.0]]
    result = evaluate_actions(S2, states, optimal_actions(S2, states), bound=40.0)
    states_mode = evaluate_demonstration(S2, states, [0.0, 0.0])
    assert result.theta_shape == states_mode.theta_shape == (2,)
    assert result.abs_det_phibar == pytest.approx(states_mode.abs_det_phibar)
    assert result.e_rmse == pytest.approx(states_mode.e_rmse, abs=1e-9)


def test_a_torque_beyond_u_max_is_refused_saying_which_and_by_how_much() -> None:
    assert validate_actions(PENDULUM, [10.0, -10.0], 2, bound=10.0).shape == (2, 1)
    with pytest.raises(InvalidActions) as refused:
        validate_actions(PENDULUM, [3.0, -10.5], 2, bound=10.0)
    assert refused.value.index == 1
    assert str(refused.value) == "action 2: |u| = 10.5 N m exceeds u_max = 10 by 0.5"


def test_a_force_beyond_f_max_is_refused_by_its_euclidean_norm() -> None:
    edge = [[4.9 * math.cos(t), 4.9 * math.sin(t)] for t in np.linspace(0, 2 * math.pi, 50)]
    assert validate_actions(ARM, edge, 50, bound=4.9).shape == (50, 2)
    # (3, 4) has |F| = 5 although each component is below F_max = 4.9.
    with pytest.raises(InvalidActions) as refused:
        validate_actions(ARM, [[0.0, 0.0], [3.0, 4.0]], 2, bound=4.9)
    assert refused.value.index == 1
    assert str(refused.value) == "action 2: |F| = 5 N exceeds F_max = 4.9 by 0.1"


@pytest.mark.parametrize(
    ("robot", "actions", "message", "index"),
    [
        (PENDULUM, [1.0], "expected 2 actions, one per given state, got 1", None),
        (PENDULUM, [[1.0, 2.0], [3.0, 4.0]], r"is one number \(u\); got an array", None),
        (ARM, [1.0, 2.0], r"is 2 numbers \(fx, fy\); got an array of shape \(2,\)", None),
        (ARM, [[0.0, 1.0], [math.nan, 0.0]], "action 2 is not a finite number", 1),
        (PENDULUM, [math.inf, 0.0], "action 1 is not a finite number", 0),
        (PENDULUM, ["a", 1.0], "actions must be numbers", None),
    ],
)
def test_malformed_actions_are_refused_with_a_reason(
    robot: object, actions: object, message: str, index: int | None
) -> None:
    with pytest.raises(InvalidActions, match=message) as refused:
        validate_actions(robot, actions, 2, bound=5.0)  # type: ignore[arg-type]
    assert refused.value.index == index


def test_a_submission_refuses_given_states_it_cannot_teach_with() -> None:
    with pytest.raises(ValueError, match="point 2 is outside the domain: qd = 6"):
        evaluate_actions(S1, [[0.5, 1.0], [0.5, 6.0]], [1.0, 1.0], bound=20.0)
    with pytest.raises(ValueError, match="needs at least s = 5 given states, got 4"):
        evaluate_actions(A1, ARM_UNIT_STATES[:4], np.zeros((4, 2)), bound=3.0)
    with pytest.raises(InvalidActions, match="exceeds u_max"):
        evaluate_actions(S1, [[1.5, 0.0], [0.0, 1.0]], [25.0, 0.0], bound=20.0)


def test_clipping_puts_every_action_inside_its_bound_and_keeps_the_rest() -> None:
    np.testing.assert_array_equal(
        clip_actions([[12.0], [-3.0], [-40.0]], 10.0).ravel(), [10, -3, -10]
    )
    angles = np.linspace(0.0, 2 * math.pi, 997)
    far = 7.3 * np.column_stack((np.cos(angles), np.sin(angles)))
    clipped = clip_actions(far, 2.1)
    assert np.all(np.linalg.norm(clipped, axis=1) <= 2.1)
    np.testing.assert_allclose(np.linalg.norm(clipped, axis=1), 2.1)
    np.testing.assert_allclose(clipped / 2.1, far / 7.3)  # along the same ray
    inside = np.array([[0.5, -1.0], [2.0, 0.0]])
    np.testing.assert_array_equal(clip_actions(inside, 2.1), inside)
