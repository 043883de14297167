"""The simulated teachers in trials of actions at given states (SPEC section 7), for the
pendulum and the arm: every action inside the bound, even where the optimal one is beyond
it; the random, optimal, novice and learner teachers as their docstrings define them; and
the driver that reveals the optimal action only where the trial shows it."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from app.bots.session import RevealOptimal, give_actions
from app.bots.teachers import (
    TEACHERS,
    ActionTrial,
    LearnerTeacher,
    NoviceTeacher,
    teacher_factory,
)
from app.teaching import A1, S1, Skill, get_robot, optimal_actions, validate_actions

# At (pi/2, 0) S1's torque is g = 9.81 > u_max = 5: the optimal teacher must stop at the edge.
PENDULUM_STATES = np.array([[math.pi / 2, 0.0], [-math.pi / 6, 0.0], [0.3, 1.0]])
# A1's force at the origin is (0.8, 1.2), |F*| = 1.44 > F_max = 1.2; at (0.8, 1.2, 0, 0) it is 0.
ARM_STATES = np.array(
    [[0.0, 0.0, 0.0, 0.0], [0.8, 1.2, 0.0, 0.0], [1.0, 0.5, 0.1, -0.2], [0.3, 1.5, 0.0, 0.4]]
)
CASES = [(S1, PENDULUM_STATES, 5.0), (A1, ARM_STATES, 1.2)]


def _trial(
    skill: Skill, states: np.ndarray, bound: float, *, shows: bool = False, trial: int = 1
) -> ActionTrial:
    return ActionTrial(1, trial, skill, states, bound, shows)


def _reveal(trial: ActionTrial, calls: list[tuple[int, np.ndarray]]) -> RevealOptimal:
    async def reveal(index: int, action: np.ndarray) -> np.ndarray:
        calls.append((index, action.copy()))
        return trial.optimal_action(index)

    return reveal


@pytest.mark.parametrize("name", list(TEACHERS))
@pytest.mark.parametrize(("skill", "states", "bound"), CASES)
def test_every_action_a_teacher_sends_is_inside_the_bound(
    name: str, skill: Skill, states: np.ndarray, bound: float
) -> None:
    teacher = teacher_factory(name, action_noise=1.0)(np.random.SeedSequence(3))
    robot = get_robot(skill.robot)
    for number in range(1, 4):
        trial = _trial(skill, states, bound, shows=True, trial=number)
        actions = asyncio.run(give_actions(teacher, trial, _reveal(trial, [])))
        assert actions.shape == (len(states), robot.n_outputs)
        assert np.all(np.linalg.norm(actions, axis=1) <= bound)  # no slack needed
        validate_actions(robot, actions, len(states), bound)


@pytest.mark.parametrize(("skill", "states", "bound"), CASES)
def test_the_optimal_teacher_gives_theta_star_phi_stopped_at_the_edge(
    skill: Skill, states: np.ndarray, bound: float
) -> None:
    teacher = TEACHERS["optimal"](np.random.SeedSequence(1))
    actions = asyncio.run(give_actions(teacher, _trial(skill, states, bound)))
    best = optimal_actions(skill, states)
    norms = np.linalg.norm(best, axis=1)
    inside = norms <= bound
    np.testing.assert_array_equal(actions[inside], best[inside])
    # Beyond the bound: on its edge, along the optimal action's ray.
    np.testing.assert_allclose(np.linalg.norm(actions[~inside], axis=1), bound)
    np.testing.assert_allclose(actions[~inside] * norms[~inside, None] / bound, best[~inside])


def test_the_random_teacher_draws_uniformly_within_the_bound() -> None:
    teacher = TEACHERS["random"](np.random.SeedSequence(5))
    torque_trial = _trial(S1, np.zeros((2000, 2)), 5.0)
    torques = np.array([teacher.choose_action(torque_trial, i)[0] for i in range(2000)])
    # Uniform on [-5, 5]: mean 0, a quarter of the draws in each of the four unit slices.
    assert abs(np.mean(torques)) < 0.2
    assert np.histogram(torques, bins=4, range=(-5, 5))[0] == pytest.approx([500] * 4, rel=0.1)
    force_trial = _trial(A1, np.zeros((2000, 4)), 1.2)
    forces = np.array([teacher.choose_action(force_trial, i) for i in range(2000)])
    # Uniform on the disc: P(|F| < F_max / sqrt 2) = 1/2, and no direction preferred.
    assert np.mean(np.linalg.norm(forces, axis=1) < 1.2 / math.sqrt(2)) == pytest.approx(
        0.5, abs=0.03
    )
    np.testing.assert_allclose(np.mean(forces, axis=0), [0.0, 0.0], atol=0.03)


def test_the_novice_misses_the_optimal_action_by_its_noise_share_of_the_bound() -> None:
    states = np.tile([[0.3, 1.0]], (1500, 1))  # u* = 9.81 sin 0.3 = 2.90, well inside 20
    best = optimal_actions(S1, states[:1])[0, 0]
    novice = NoviceTeacher(np.random.SeedSequence(8), action_noise=0.1)
    trial = _trial(S1, states, 20.0)
    misses = asyncio.run(give_actions(novice, trial))[:, 0] - best
    assert np.mean(misses) == pytest.approx(0.0, abs=0.1)
    assert np.std(misses) == pytest.approx(0.1 * 20.0, rel=0.05)
    # Seeded: the same seed sets the same actions; no noise is the optimal teacher.
    again = NoviceTeacher(np.random.SeedSequence(8), action_noise=0.1)
    np.testing.assert_array_equal(asyncio.run(give_actions(again, trial))[:, 0] - best, misses)
    exact = NoviceTeacher(np.random.SeedSequence(8), action_noise=0.0)
    assert asyncio.run(give_actions(exact, _trial(S1, states[:2], 20.0)))[:, 0] == pytest.approx(
        [best, best]
    )


def test_a_learner_moves_toward_the_optimal_action_it_is_shown() -> None:
    rate = 0.4
    learner = LearnerTeacher(np.random.SeedSequence(2), learning_rate=rate, action_retention=1.0)
    states = ARM_STATES[2:]  # optimal forces well inside F_max = 3
    best = optimal_actions(A1, states)
    first = _trial(A1, states, 3.0, shows=True)
    calls: list[tuple[int, np.ndarray]] = []
    prior = asyncio.run(give_actions(learner, first, _reveal(first, calls)))
    # Each action confirmed as it was set, in order, and then shown the optimal one.
    assert [index for index, _ in calls] == [0, 1]
    np.testing.assert_array_equal(np.array([action for _, action in calls]), prior)
    # Then a + rate (a* - a) at each state, trial after trial of the block: the miss
    # shrinks as (1 - rate)^t.
    actions = prior
    for number in range(2, 9):
        trial = _trial(A1, states, 3.0, shows=True, trial=number)
        expected = actions + rate * (best - actions)
        actions = asyncio.run(give_actions(learner, trial, _reveal(trial, [])))
        np.testing.assert_allclose(actions, expected, atol=1e-12)
    np.testing.assert_allclose(actions - best, (1 - rate) ** 7 * (prior - best), atol=1e-12)


def test_a_learners_knowledge_decays_toward_its_prior_between_trials() -> None:
    rate, kept = 0.5, 0.6
    learner = LearnerTeacher(np.random.SeedSequence(4), learning_rate=rate, action_retention=kept)
    states = PENDULUM_STATES[1:]  # |u*| <= 4.905 < 20
    best = optimal_actions(S1, states)
    shown = _trial(S1, states, 20.0, shows=True)
    prior = asyncio.run(give_actions(learner, shown, _reveal(shown, [])))
    learnt = prior + rate * (best - prior)
    # After the trial: k = p + retention (k - p); without feedback nothing more is learnt.
    unshown = _trial(S1, states, 20.0, trial=2)
    second = asyncio.run(give_actions(learner, unshown))
    np.testing.assert_allclose(second, prior + kept * (learnt - prior), atol=1e-12)
    third = asyncio.run(give_actions(learner, _trial(S1, states, 20.0, trial=3)))
    np.testing.assert_allclose(third, prior + kept**2 * (learnt - prior), atol=1e-12)
    # A state it never met (or another skill's) starts from a fresh prior.
    assert learner.action_knowledge("S2", states[0]) is None


def test_the_driver_reveals_only_where_the_trial_shows_the_optimal_action() -> None:
    teacher = TEACHERS["novice"](np.random.SeedSequence(6))
    calls: list[tuple[int, np.ndarray]] = []
    quiet = _trial(S1, PENDULUM_STATES, 5.0)
    asyncio.run(give_actions(teacher, quiet, _reveal(quiet, calls)))
    assert calls == []
    with pytest.raises(ValueError, match="shows the optimal action"):
        asyncio.run(give_actions(teacher, _trial(S1, PENDULUM_STATES, 5.0, shows=True)))


def test_bad_action_parameters_are_refused_before_a_pilot_starts() -> None:
    with pytest.raises(ValueError, match="learning_rate must be a share"):
        teacher_factory("learner", learning_rate=1.5)
    with pytest.raises(ValueError, match="action_retention must be a share"):
        teacher_factory("learner", action_retention=-0.1)
    with pytest.raises(ValueError, match="action_noise must be a finite share"):
        teacher_factory("novice", action_noise=-1.0)
    with pytest.raises(ValueError, match="bound must be a finite number > 0"):
        _trial(S1, PENDULUM_STATES, 0.0)
