"""The simulated teachers teach the two-link arm (studies/arm.toml): every point they send
lies in its domain and within its reach, the machine teacher's set scores the index's 100,
and a pilot's records are what app.teaching computes for each submission."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from app.bots.local import (
    LocalSubmission,
    evaluate_submissions,
    playback,
    run_local_pilot,
    slider_box,
)
from app.bots.teachers import HillClimb, Trial, WorkspaceBox, teacher_factory
from app.design import load_design
from app.teaching import evaluate_demonstration, get_robot, teaching_index

ARM = load_design(Path(__file__).resolve().parents[2] / "studies" / "arm.toml")
ROBOT = get_robot("arm")


def _trial(skill: str = "A1", guided: bool = False) -> Trial:
    times, states = playback(ARM.skill(skill))
    return Trial(1, skill, guided, 5, slider_box(ARM), times, states)


def _inside(points: np.ndarray) -> bool:
    return all(ROBOT.violation(point, ARM.via_domain) is None for point in points)


def test_the_workspace_snaps_onto_its_grid_inside_the_reach() -> None:
    box = slider_box(ARM)
    assert isinstance(box, WorkspaceBox) and box.max_reach == 2.0
    snapped = box.snap([[1.9, 1.9, 2.0, -0.0149], [2.0, 0.0, 1.5, -1.5]])
    assert math.hypot(*snapped[0, :2]) <= 2.0
    np.testing.assert_allclose(snapped[0, 2:], [1.5, -0.01])  # clipped to V, on the grid
    np.testing.assert_allclose(snapped[1], [2.0, 0.0, 1.5, -1.5])  # the edge stays
    drawn = box.uniform(np.random.default_rng(3), 200)
    assert _inside(drawn) and np.allclose(drawn, np.round(drawn, 2))


@pytest.mark.parametrize("name", ["random", "novice", "learner", "optimal"])
def test_every_teacher_picks_points_of_the_arms_domain(name: str) -> None:
    teacher = teacher_factory(name)(np.random.SeedSequence(7))
    for skill in ("A1", "A2"):
        points = teacher.choose_points(_trial(skill))
        assert points.shape == (5, 4) and _inside(points)


def test_the_machine_teachers_set_scores_the_top_of_the_index() -> None:
    points = teacher_factory("optimal")(np.random.SeedSequence(1)).choose_points(_trial())
    assert teaching_index(ROBOT, points, ARM.via_domain) > 99.0


def test_a_learner_climbs_the_index_in_a_guided_trial() -> None:
    trial = _trial(guided=True)
    start = teacher_factory("novice")(np.random.SeedSequence(2)).choose_points(trial)
    search = HillClimb(
        start, trial.box, budget=40, step=0.15, satisfied=95.0, rng=np.random.default_rng(2)
    )
    first = None
    while (candidate := search.ask()) is not None:
        assert _inside(candidate)
        score = teaching_index(ROBOT, candidate, ARM.via_domain)
        first = score if first is None else first
        search.tell(score)
    assert first is not None and search.best_score > first


def test_a_local_pilot_records_what_the_science_core_computes() -> None:
    records = run_local_pilot(teacher_factory("random"), 2, seed=5, design=ARM)
    assert len(records) == 2 * ARM.phases_total
    rng = np.random.default_rng(11)
    points = slider_box(ARM).uniform(rng, 5)
    eps = rng.normal(0.0, 0.1, (5, 2))
    submission = LocalSubmission("bot-1", "target", 2, "A2", points, eps)
    [record] = evaluate_submissions([submission], ARM.v_max, design=ARM)
    expected = evaluate_demonstration(ARM.skill("A2"), points, eps, domain=ARM.via_domain)
    assert record.abs_det_phibar == pytest.approx(expected.abs_det_phibar, rel=1e-12)
    assert record.e_rmse == pytest.approx(expected.e_rmse, rel=1e-9)
