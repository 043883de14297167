"""The two-link arm of SPEC section 6: its dynamics against the formulas and the SPEC's facts."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from app.teaching import A1, A2, Skill, get_robot, rmse_error, target_rollout
from app.teaching.robots import forward_kinematics, inverse_kinematics
from app.teaching.robots.arm import _LANES, _sincos

from .reference import arm_rk4_reference

ARM = get_robot("arm")


def test_rollout_equals_an_independent_numpy_rk4_of_the_same_equations() -> None:
    theta = A2.theta_star_matrix + np.array(
        [[0.3, -0.2, 0.1, 0.0, -0.4], [0.1, 0.2, 0.0, 0.3, 0.5]]
    )
    x0 = (0.9, 0.7, 0.4, -0.6)
    rollout = ARM.simulate(theta, x0, duration=1.0)
    joints, task = arm_rk4_reference(theta, inverse_kinematics(x0), 1e-3, 1000)
    assert rollout.robot_states is not None
    np.testing.assert_allclose(rollout.robot_states, joints, rtol=0, atol=1e-11)
    np.testing.assert_allclose(rollout.states, task, rtol=0, atol=1e-11)
    np.testing.assert_allclose(rollout.times, np.arange(1001) * 1e-3)


def test_without_force_the_joints_move_at_constant_velocity() -> None:
    # F = 0 gives qdd = 0: q(t) = q0 + t qd0 exactly, which RK4 integrates without error.
    x0 = (1.0, 0.8, 0.3, -0.2)
    rollout = ARM.simulate(np.zeros((2, 5)), x0, duration=2.0)
    assert rollout.robot_states is not None
    q1, q2, w1, w2 = inverse_kinematics(x0)
    t = rollout.times
    np.testing.assert_allclose(rollout.robot_states[:, 0], q1 + w1 * t, atol=1e-12)
    np.testing.assert_allclose(rollout.robot_states[:, 1], q2 + w2 * t, atol=1e-12)
    np.testing.assert_allclose(rollout.robot_states[:, 2:], [[w1, w2]] * t.size, atol=1e-12)
    np.testing.assert_allclose(rollout.states, forward_kinematics(rollout.robot_states), atol=1e-12)


def test_the_target_point_at_rest_is_an_equilibrium() -> None:
    # Theta* (p*, 0, 1) = 0 for A1's p* = (0.8, 1.2): no force, so no motion.
    rollout = ARM.simulate(A1.theta_star_matrix, (0.8, 1.2, 0.0, 0.0), duration=1.0)
    np.testing.assert_allclose(rollout.states, [[0.8, 1.2, 0.0, 0.0]] * 1001, atol=1e-12)


def test_the_integrator_is_fourth_order() -> None:
    # Classic RK4's global error scales as dt^4: halving dt divides it by about 16.
    fine = ARM.simulate(A2.theta_star_matrix, duration=1.0, dt=1e-4).states[-1]
    errors = [
        np.linalg.norm(ARM.simulate(A2.theta_star_matrix, duration=1.0, dt=dt).states[-1] - fine)
        for dt in (0.04, 0.02)
    ]
    assert 12 < errors[0] / errors[1] < 20


@pytest.mark.parametrize("skill", [A1, A2])
def test_the_skills_stay_in_the_domain_and_off_the_singular_elbow(skill: Skill) -> None:
    rollout = target_rollout(skill)
    assert rollout.robot_states is not None
    assert not rollout.diverged
    assert rollout.times[-1] == pytest.approx(10.0) and rollout.times.size == 10_001
    assert np.all(ARM.contains(rollout.states, ARM.domain()))
    elbow = rollout.robot_states[:, 1]
    assert np.all((elbow > 0.05) & (elbow < math.pi - 0.05))
    np.testing.assert_allclose(rollout.states[0], (0.2, 0.3, 0.0, 0.0), atol=1e-12)


def test_a1_is_a_slow_reach_to_its_target() -> None:
    states = target_rollout(A1).states
    speed = np.hypot(states[:, 2], states[:, 3])
    np.testing.assert_allclose(states[-1, :2], (0.78, 1.18), atol=0.01)
    assert speed.max() < 0.3


def test_a2_overshoots_and_settles_near_its_target() -> None:
    states = target_rollout(A2).states
    speed = np.hypot(states[:, 2], states[:, 3])
    assert states[:, 0].max() == pytest.approx(1.5, abs=0.02)
    np.testing.assert_allclose(states[-1, :2], (1.21, 0.62), atol=0.01)
    assert speed.max() == pytest.approx(1.27, abs=0.01)


def test_an_unstable_controller_is_held_inside_the_bound() -> None:
    # Positive velocity feedback grows like e^(50 t): it leaves 1e6 long before 10 s.
    theta = np.array([[0.0, 0.0, 50.0, 0.0, 1.0], [0.0, 0.0, 0.0, 50.0, 1.0]])
    rollout = ARM.simulate(theta)
    assert rollout.diverged
    assert np.all(np.isfinite(rollout.states)) and np.all(np.abs(rollout.states) <= 1e6)
    np.testing.assert_array_equal(rollout.states[-1], rollout.states[-100])
    e_rmse, diverged = ARM.rollout_rmse(theta, target_rollout(A1))
    assert diverged and math.isfinite(e_rmse)


def test_batch_and_serial_e_rmse_agree_with_the_stored_rollouts() -> None:
    target = target_rollout(A1)
    rng = np.random.default_rng(5)
    thetas = A1.theta_star_matrix + rng.normal(0.0, 0.2, size=(3, 2, 5))
    batch, batch_diverged = ARM.batch_rmse(thetas, target)
    for theta, e_rmse in zip(thetas, batch, strict=True):
        assert ARM.rollout_rmse(theta, target) == (e_rmse, False)
        expected = rmse_error(target.states, ARM.simulate(theta, A1.x0, A1.duration).states)
        assert e_rmse == pytest.approx(expected, rel=1e-12)
    assert not batch_diverged.any()


def test_the_batch_kernels_blocks_give_the_serial_numbers_diverged_or_not() -> None:
    # More controllers than one SIMD block and not a whole number of blocks (the last one
    # padded), some of them so far off that they diverge: every lane is its serial rollout.
    target = target_rollout(A2)
    rng = np.random.default_rng(11)
    spread = np.repeat([0.1, 30.0], [_LANES, 9])[:, None, None]
    thetas = A2.theta_star_matrix + spread * rng.normal(size=(_LANES + 9, 2, 5))
    batch, batch_diverged = ARM.batch_rmse(thetas, target)
    serial = [ARM.rollout_rmse(theta, target) for theta in thetas]
    assert [(float(e), bool(d)) for e, d in zip(batch, batch_diverged, strict=True)] == serial
    assert 0 < batch_diverged.sum() < len(thetas)


def test_inverse_kinematics_takes_the_elbow_branch_and_inverts_forward_kinematics() -> None:
    x = (0.2, 0.3, 0.5, -0.4)
    joints = inverse_kinematics(x)
    assert 0 <= joints[1] <= math.pi
    np.testing.assert_allclose(forward_kinematics(joints[None])[0], x, atol=1e-12)
    with pytest.raises(ValueError, match="out of the arm's reach"):
        inverse_kinematics((1.5, 1.5, 0.0, 0.0))


def test_the_domain_says_why_a_point_is_outside() -> None:
    domain = ARM.domain()
    assert domain.bounds() == {
        "px": (0.0, 2.0),
        "py": (0.0, 2.0),
        "pxd": (-1.5, 1.5),
        "pyd": (-1.5, 1.5),
    }
    assert ARM.violation((1.0, 1.0, 0.0, 0.0), domain) is None
    assert "beyond the reachable 2 m" in str(ARM.violation((1.5, 1.5, 0.0, 0.0), domain))
    assert "pxd = 2 is outside [-1.5, 1.5]" in str(ARM.violation((1.0, 1.0, 2.0, 0.0), domain))
    with pytest.raises(ValueError, match=r"point 2 is outside the domain: px = -0\.1"):
        ARM.validate_points([(1.0, 1.0, 0.0, 0.0), (-0.1, 1.0, 0.0, 0.0)], domain)


def test_contains_and_validation_agree_with_violation_at_the_edges() -> None:
    # contains tests all rows at once; it must draw the line where violation does, on the
    # box's edges and on the reach, within and just beyond the rounding allowance.
    domain = ARM.domain()
    rng = np.random.default_rng(4)
    angle = rng.uniform(0.0, math.pi / 2, 400)
    offsets = rng.choice([-1e-6, -5e-10, 0.0, 5e-10, 2e-9, 1e-6], size=400)
    on_reach = np.column_stack(
        ((2.0 + offsets) * np.cos(angle), (2.0 + offsets) * np.sin(angle), np.zeros((400, 2)))
    )
    on_box = rng.uniform(0.2, 1.2, size=(400, 4)) * [1.0, 1.0, 0.0, 0.0]
    on_box[np.arange(400), rng.integers(0, 4, 400)] = rng.choice(
        [-2e-9, -5e-10, 0.0, 1.5 + 5e-10, 1.5 + 2e-9, -1.5 - 2e-9], size=400
    )
    points = np.vstack((on_reach, on_box))
    expected = [ARM.violation(row, domain) is None for row in points]
    assert ARM.contains(points, domain).tolist() == expected
    assert 0 < sum(expected) < len(expected)
    outside = int(np.argmin(expected))
    with pytest.raises(ValueError, match=rf"point {outside + 1} is outside the domain"):
        ARM.validate_points(points[: outside + 1], domain)
    inside = points[np.array(expected)]
    np.testing.assert_array_equal(ARM.validate_points(inside, domain), inside)


def test_normalised_features_have_norm_at_most_one_on_the_domain() -> None:
    domain = ARM.domain()
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=4)))
    u = np.vstack((corners, np.random.default_rng(2).uniform(size=(2000, 4))))
    points = ARM.from_unit_cube(u, domain)
    assert np.all(ARM.contains(points, domain))
    phibar = ARM.normalised_features(points, domain)
    assert np.all(np.linalg.norm(phibar, axis=1) <= 1.0 + 1e-12)
    np.testing.assert_allclose(ARM.features(points)[:, :4], points)
    np.testing.assert_allclose(ARM.features(points)[:, 4], 1.0)


def test_the_kernels_sincos_is_libms_to_rounding() -> None:
    x = np.concatenate((np.linspace(-50.0, 50.0, 20_001), np.arange(-40, 41) * math.pi / 4))
    sines, cosines = zip(*(_sincos(float(v)) for v in x), strict=True)
    np.testing.assert_allclose(sines, np.sin(x), rtol=0, atol=4e-16)
    np.testing.assert_allclose(cosines, np.cos(x), rtol=0, atol=4e-16)
