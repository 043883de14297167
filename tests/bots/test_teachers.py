"""The simulated teachers: what they pick, on which grid, and how the learner uses the score."""

import math

import numpy as np
import pytest

from app.bots.local import playback
from app.bots.teachers import (
    TEACHERS,
    HillClimb,
    LearnerTeacher,
    NoviceTeacher,
    OptimalTeacher,
    RandomTeacher,
    SliderBox,
    Teacher,
    Trial,
    teacher_factory,
)
from app.teaching import abs_det_phibar, teaching_score

BOX = SliderBox()


def trial(phase: int, skill: str, guided: bool = False, box: SliderBox = BOX) -> Trial:
    times, states = playback(skill)
    return Trial(phase, skill, guided, 2, box, times, states)


def on_grid(points: np.ndarray, box: SliderBox) -> bool:
    steps = points / np.array([box.q_step, box.qd_step])
    inside = np.all((points >= box.low) & (points <= box.high))
    return bool(inside and np.allclose(steps, np.round(steps), rtol=0, atol=1e-9))


def guided_climb(teacher: Teacher, skill: str = "S1") -> tuple[np.ndarray, int]:
    shown = trial(3, skill, guided=True)
    search = teacher.refine(shown, teacher.choose_points(shown))
    checks = 0
    while (candidate := search.ask()) is not None:
        search.tell(teaching_score(candidate))
        checks += 1
    return search.best_points, checks


@pytest.mark.parametrize("name", sorted(TEACHERS))
@pytest.mark.parametrize("skill", ["S1", "S2"])
def test_points_are_slider_positions_inside_the_box(name: str, skill: str) -> None:
    box = SliderBox(qd_range=(-3.0, 3.0), q_step=math.radians(2), qd_step=0.05)
    for seed in range(20):
        teacher = TEACHERS[name](seed)
        points = teacher.choose_points(trial(1, skill, box=box))
        assert points.shape == (2, 2)
        assert on_grid(points, box), points


def test_snap_keeps_points_inside_the_box() -> None:
    snapped = BOX.snap([[4.0, -9.0], [math.pi, 5.0], [0.01, 1.26]])
    assert np.all(snapped >= BOX.low) and np.all(snapped <= BOX.high)
    assert snapped.tolist() == [
        pytest.approx([math.pi, -5.0]),
        pytest.approx([math.pi, 5.0]),
        pytest.approx([math.radians(1), 1.3]),
    ]


def test_snap_rounds_inwards_when_the_box_is_off_the_grid() -> None:
    box = SliderBox(qd_range=(-4.95, 4.95))
    assert box.snap([[0.0, 4.95]])[0, 1] == pytest.approx(4.9)


def test_slider_steps_are_the_participant_pages() -> None:
    from app.routes.pages import VELOCITY_STEP

    assert BOX.qd_step == VELOCITY_STEP
    assert BOX.q_step == pytest.approx(math.radians(1))


@pytest.mark.parametrize("name", sorted(TEACHERS))
def test_same_seed_same_choices(name: str) -> None:
    def choices(seed: int) -> list[np.ndarray]:
        teacher = TEACHERS[name](seed)
        return [teacher.choose_points(trial(p, "S1" if p % 2 else "S2")) for p in (1, 2, 3)]

    assert all(np.array_equal(a, b) for a, b in zip(choices(7), choices(7), strict=True))


def test_different_seeds_differ() -> None:
    first = NoviceTeacher(1).choose_points(trial(1, "S1"))
    second = NoviceTeacher(2).choose_points(trial(1, "S1"))
    assert not np.array_equal(first, second)


def test_novice_demonstrations_are_poor_as_in_the_paper() -> None:
    dets = {
        skill: np.mean(
            [abs_det_phibar(NoviceTeacher(s).choose_points(trial(1, skill))) for s in range(300)]
        )
        for skill in ("S1", "S2")
    }
    assert 0.1 <= dets["S1"] <= 0.3
    assert dets["S2"] < 0.1


def test_novice_points_follow_the_target_behaviour() -> None:
    _, states = playback("S1")
    points = NoviceTeacher(0, angle_error=0.0, velocity_error=0.0).choose_points(trial(1, "S1"))
    for point in points:
        distance = np.min(np.linalg.norm(states - point, axis=1))
        # Only the slider rounding separates a point from a frame of the playback.
        assert distance <= math.hypot(BOX.q_step, BOX.qd_step) / 2 + 1e-12


def test_random_teacher_covers_the_box() -> None:
    teacher = RandomTeacher(0)
    points = np.vstack([teacher.choose_points(trial(1, "S1")) for _ in range(500)])
    assert points.min(axis=0) == pytest.approx(BOX.low, abs=0.1)
    assert points.max(axis=0) == pytest.approx(BOX.high, abs=0.1)
    assert points.mean(axis=0) == pytest.approx([0.0, 0.0], abs=0.3)


def test_optimal_teacher_reaches_the_top_of_the_index() -> None:
    points = OptimalTeacher(0).choose_points(trial(1, "S2"))
    assert teaching_score(points) >= 99.0


@pytest.mark.parametrize("cls", [RandomTeacher, NoviceTeacher, OptimalTeacher])
def test_teachers_that_do_not_learn_never_ask_for_the_score(cls: type[Teacher]) -> None:
    teacher = cls(0)
    shown = trial(3, "S1", guided=True)
    points = teacher.choose_points(shown)
    search = teacher.refine(shown, points)
    assert search.ask() is None
    assert np.array_equal(search.best_points, points)


def test_hill_climb_respects_its_budget_and_keeps_the_best() -> None:
    rng = np.random.default_rng(0)
    start = np.array([[0.3, 1.0], [0.4, 1.2]])
    climb = HillClimb(start, BOX, budget=12, step=0.2, satisfied=101.0, rng=rng)
    told: list[float] = []
    while (candidate := climb.ask()) is not None:
        assert on_grid(candidate, BOX)
        told.append(teaching_score(candidate))
        climb.tell(told[-1])
    assert len(told) == 12
    assert climb.best_score == max(told)
    assert teaching_score(climb.best_points) == pytest.approx(max(told))


def test_hill_climb_stops_when_satisfied() -> None:
    optimum = OptimalTeacher(0).choose_points(trial(3, "S1"))
    climb = HillClimb(
        optimum, BOX, budget=30, step=0.1, satisfied=95.0, rng=np.random.default_rng(0)
    )
    assert climb.ask() is not None
    climb.tell(teaching_score(optimum))
    assert climb.ask() is None


def test_hill_climb_enforces_ask_then_tell() -> None:
    climb = HillClimb(
        np.zeros((2, 2)), BOX, budget=3, step=0.1, satisfied=95.0, rng=np.random.default_rng(0)
    )
    with pytest.raises(RuntimeError):
        climb.tell(1.0)
    climb.ask()
    with pytest.raises(RuntimeError):
        climb.ask()


def test_learner_climbs_the_score_within_its_budget() -> None:
    before, after = [], []
    for seed in range(40):
        learner = LearnerTeacher(seed, max_checks=30)
        shown = trial(3, "S1", guided=True)
        before.append(teaching_score(NoviceTeacher(seed).choose_points(shown)))
        best, checks = guided_climb(learner)
        assert 1 <= checks <= 30
        after.append(teaching_score(best))
    assert np.mean(after) > np.mean(before) + 30


def test_full_retention_repeats_the_lesson_with_slider_error() -> None:
    learner = LearnerTeacher(0, retention=1.0, transfer=1.0)
    best, _ = guided_climb(learner)
    for later in (trial(4, "S2"), trial(5, "S1")):
        repeat = learner.choose_points(later)
        error = np.abs(repeat - best)
        # Four standard deviations of a novice's slider error (plus the slider step).
        assert np.all(error[:, 0] <= 4 * learner.angle_error + BOX.q_step)
        assert np.all(error[:, 1] <= 4 * learner.velocity_error + BOX.qd_step)


def mean_later_det(retention: float, transfer: float, phase: int, skill: str) -> float:
    dets = []
    for seed in range(150):
        learner = LearnerTeacher(seed, retention=retention, transfer=transfer)
        guided_climb(learner)
        dets.append(abs_det_phibar(learner.choose_points(trial(phase, skill))))
    return float(np.mean(dets))


@pytest.mark.slow
def test_retention_keeps_its_share_of_the_improvement() -> None:
    novice = np.mean(
        [abs_det_phibar(NoviceTeacher(s).choose_points(trial(5, "S1"))) for s in range(150)]
    )
    forgot, half, kept = (mean_later_det(r, 0.0, 5, "S1") for r in (0.0, 0.5, 1.0))
    assert forgot == pytest.approx(novice, abs=0.05)
    assert kept > novice + 0.3
    # E[det] = (1 - r) det_novice + r det_lesson: half the share, half the gain.
    assert half == pytest.approx((forgot + kept) / 2, abs=0.08)


@pytest.mark.slow
def test_transfer_share_applies_to_the_other_skill() -> None:
    assert mean_later_det(1.0, 0.0, 6, "S2") < 0.1
    assert mean_later_det(0.0, 0.8, 6, "S2") > 0.4


def test_factory_checks_names_and_shares() -> None:
    with pytest.raises(KeyError, match="known teachers: random, novice, learner, optimal"):
        teacher_factory("expert")
    with pytest.raises(ValueError, match="retention"):
        teacher_factory("learner", retention=1.5)
    with pytest.raises(ValueError, match="max_checks"):
        teacher_factory("learner", max_checks=0)
    made = teacher_factory("learner", retention=0.2, transfer=0.7)(np.random.SeedSequence(1))
    assert isinstance(made, LearnerTeacher)
    assert (made.retention, made.transfer) == (0.2, 0.7)
    assert isinstance(teacher_factory("novice")(np.random.SeedSequence(1)), NoviceTeacher)
