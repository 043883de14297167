"""``[[sessions]]`` in the study file: return visits refused with their key and line."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest

from app.design import DesignError, load_design, parse_design
from app.session_design import SessionPlan, with_day_seconds

STUDIES = Path(__file__).resolve().parents[1] / "studies"
PHASES = "".join(f'[[phases]]\nskill = "{skill}"\n\n' for skill in ("S1", "S2", "S1", "S2"))


def _sessions(*tables: str) -> str:
    return PHASES + "".join(f"[[sessions]]\n{table}\n" for table in tables)


def test_retention_splits_the_paper_over_two_visits_a_week_apart() -> None:
    design = load_design(STUDIES / "retention.toml")
    plan = SessionPlan.of(design)
    assert plan.sessions_total == 2
    assert [plan.session_of(phase) for phase in range(1, 7)] == [1, 1, 1, 1, 2, 2]
    assert plan.last_phase_of(1) == 4 and plan.last_phase_of(2) == 6
    (visit,) = design.sessions
    assert (visit.after_days, visit.window_days, visit.late) == (7, 7, "closed")
    assert [(q.name, q.place(6)) for q in design.questionnaires] == [
        ("background", 0),
        ("nasa_tlx", 3),
    ]
    ended = datetime(2027, 1, 4, 18, 30, tzinfo=UTC)
    assert visit.opens_after(ended) == (ended + timedelta(days=7), ended + timedelta(days=14))


def test_the_paper_has_one_session() -> None:
    design = load_design(STUDIES / "paper.toml")
    assert design.sessions == () and SessionPlan.of(design).sessions_total == 1


def test_delays_may_be_fractions_and_a_pilot_shortens_them() -> None:
    design = parse_design(_sessions("phases = [3, 4]\nafter_days = 0.5\nwindow_days = 0.25"))
    (visit,) = design.sessions
    assert (visit.after_days, visit.window_days, visit.late) == (0.5, 0.25, "allowed")
    (short,) = with_day_seconds(design, 60.0).sessions
    assert short.after_days * 86400 == pytest.approx(30.0)
    assert short.window_days * 86400 == pytest.approx(15.0)
    with pytest.raises(ValueError, match="more than 0"):
        with_day_seconds(design, 0.0)


@pytest.mark.parametrize(
    ("tables", "line", "message"),
    [
        (
            ("phases = [3]\nafter_days = 7\nwindow_days = 3",),
            14,
            "sessions[0].phases: the last session must end with the last phase (4), got 3",
        ),
        (
            ("phases = [3, 3]\nafter_days = 7\nwindow_days = 3",),
            14,
            "sessions[0].phases: a session's phases must be consecutive numbers, got [3, 3]",
        ),
        (
            (
                "phases = [2]\nafter_days = 1\nwindow_days = 1",
                "phases = [4]\nafter_days = 1\nwindow_days = 1",
            ),
            18,
            "sessions[1].phases: must start at phase 3, right after the previous session's, got 4",
        ),
        (
            ("phases = [1, 2, 3, 4]\nafter_days = 7\nwindow_days = 3",),
            14,
            "sessions[0].phases[0]: Input should be greater than or equal to 2",
        ),
        (
            ("phases = [3, 4]\nafter_days = 0\nwindow_days = 3",),
            15,
            "sessions[0].after_days: Input should be greater than 0",
        ),
        (
            ("phases = [3, 4]\nafter_days = 7\nwindow_days = inf",),
            16,
            "sessions[0].window_days: Input should be a finite number",
        ),
        (
            ('phases = [3, 4]\nafter_days = 7\nwindow_days = 3\nlate = "sometimes"',),
            17,
            "sessions[0].late: Input should be 'allowed' or 'closed'",
        ),
        (
            ('phases = [3, 4]\nafter_days = 7\nwindow_days = 3\nlate_rule = "closed"',),
            17,
            "sessions[0].late_rule: Extra inputs are not permitted",
        ),
    ],
)
def test_a_bad_session_is_refused_with_its_key_and_line(
    tables: tuple[str, ...], line: int, message: str
) -> None:
    with pytest.raises(DesignError) as refused:
        parse_design(_sessions(*tables), source="lab.toml")
    assert str(refused.value) == f"lab.toml, line {line}: {message}"


def test_a_session_may_remind_the_participant_of_the_task() -> None:
    design = parse_design(
        _sessions(
            'phases = [3, 4]\nafter_days = 7\nwindow_days = 7\nrefresher = """\n'
            "Watch the movement first.\n  Then choose the via points.\n\nSubmit them once.\n"
            '"""'
        )
    )
    (visit,) = design.sessions
    assert visit.refresher_paragraphs == (
        "Watch the movement first. Then choose the via points.",
        "Submit them once.",
    )
    assert SessionPlan.of(design).first_phase_of(2) == 3
    with pytest.raises(DesignError, match=r"line 17: sessions\[0\].refresher: must remind"):
        parse_design(_sessions('phases = [3, 4]\nafter_days = 7\nwindow_days = 7\nrefresher = " "'))
