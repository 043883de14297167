"""The in-process fast path: the server's protocol and results without HTTP."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from app.bots.local import LocalSession, LocalSubmission, evaluate_submissions, run_local_pilot
from app.bots.session import ProtocolError
from app.bots.teachers import teacher_factory
from app.design import default_design
from app.teaching import evaluate_demonstration, get_skill


def test_batched_results_equal_evaluate_demonstration() -> None:
    rng = np.random.default_rng(4)
    submissions = [
        LocalSubmission(
            participant_id=f"p{i}",
            group="target",
            phase=1 + i % 6,
            skill="S1" if i % 2 else "S2",
            points=np.column_stack((rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5, 5, 2))),
            eps=rng.normal(0.0, 0.1, 2),
        )
        for i in range(12)
    ]
    # Nearly parallel feature vectors and large noise: an unstable learnt controller.
    submissions.append(
        LocalSubmission(
            "p-bad", "control", 3, "S1", np.array([[0.3, 1.0], [0.3, 1.01]]), np.array([0.5, -0.5])
        )
    )
    records = evaluate_submissions(submissions, v_max=5.0)
    assert any(r.diverged for r in records)
    for submission, record in zip(submissions, records, strict=True):
        expected = evaluate_demonstration(
            get_skill(submission.skill), submission.points, submission.eps, v_max=5.0
        )
        assert (record.participant_id, record.group, record.phase) == (
            submission.participant_id,
            submission.group,
            submission.phase,
        )
        assert record.abs_det_phibar == pytest.approx(expected.abs_det_phibar, rel=1e-12)
        assert record.e_rmse == pytest.approx(expected.e_rmse, rel=1e-9)
        assert record.diverged == expected.diverged


def test_local_session_refuses_a_score_outside_a_guided_trial() -> None:
    session = LocalSession("p", "target", default_design(), np.random.default_rng(0), [])

    async def ask() -> None:
        trial = await session.next_trial()
        assert trial is not None and trial.phase == 1 and not trial.guided
        await session.score(np.zeros((2, 2)))

    with pytest.raises(ProtocolError, match="not guided"):
        asyncio.run(ask())


def test_local_pilot_balances_groups_in_blocks_and_repeats() -> None:
    design = default_design()
    records = run_local_pilot(teacher_factory("random"), 8, 2, design)
    assert len(records) == 8 * design.phases_total
    groups = {r.participant_id: r.group for r in records}
    for block in ([f"bot-{k}" for k in range(1, 5)], [f"bot-{k}" for k in range(5, 9)]):
        assert sorted(groups[pid] for pid in block) == ["control", "control", "target", "target"]
    assert run_local_pilot(teacher_factory("random"), 8, 2, design) == records
    assert run_local_pilot(teacher_factory("random"), 8, 3, design) != records
