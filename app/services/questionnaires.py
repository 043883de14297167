"""Questionnaires: whose turn it is, drafts of the answers, and the one submission.

A questionnaire is asked once its place in the study is reached (the phases before it
submitted) and before anything after it: while one is due, the next trial can be neither
scored nor submitted. Questionnaires at the same place come in the study file's order.
Those at the end stand between the last submission and completion: the participant is
completed (and gets the completion code) when the last of them is submitted.

Every answer is checked against its item (kind, options, bounds, length, required); the
422 names the item as ``answers.<item>``. Submitted answers are stored once and never
change: the same answers again get the stored outcome, other answers a 409.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.design import StudyDesign
from app.models import Participant, QuestionnaireDraft, QuestionnaireResponse, Submission
from app.questionnaire_design import (
    MAX_OPTIONS,
    MAX_TEXT_LENGTH,
    LikertItem,
    MultipleChoiceItem,
    NumberItem,
    QuestionnaireDesign,
    QuestionnaireItem,
    SingleChoiceItem,
    TextItem,
)
from app.services.errors import Conflict, InvalidInput, NotFound
from app.services.events import append_event
from app.services.protocol import (
    mark_seen,
    new_completion_code,
    require_active,
    reread_for_writing,
)
from app.services.sessions import open_next_session

Answers = dict[str, Any]

def phases_done(session: Session, participant: Participant, design: StudyDesign) -> int:
    """How many phases the participant has submitted.

    A phase counts once its last trial is submitted. After the last phase a participant
    stays on it (and its last trial) until the end questionnaires complete
    the study, so only there is the submission itself looked at.
    """
    if participant.completed_at is not None:
        return design.phases_total
    last = participant.current_phase
    if last == design.phases_total and design.has_end_questionnaires:
        submitted = session.scalar(
            select(Submission.id).where(
                Submission.participant_id == participant.id,
                Submission.phase == last,
                Submission.trial == design.trials_of(last),
            )
        )
        if submitted is not None:
            return last
    return last - 1


def _submitted_names(session: Session, participant: Participant) -> set[str]:
    return set(
        session.scalars(
            select(QuestionnaireResponse.questionnaire).where(
                QuestionnaireResponse.participant_id == participant.id
            )
        )
    )


def pending_questionnaire(
    session: Session, participant: Participant, design: StudyDesign
) -> QuestionnaireDesign | None:
    """The questionnaire the participant must answer now, or None (a trial, or done).

    A study without questionnaires asks the database nothing here.
    """
    if not design.questionnaires or participant.completed_at is not None:
        return None
    due = design.questionnaires_after(phases_done(session, participant, design))
    if not due:
        return None
    answered = _submitted_names(session, participant)
    return next((q for q in due if q.name not in answered), None)


def require_no_questionnaire_due(
    session: Session, participant: Participant, design: StudyDesign
) -> None:
    """Refuse a trial action while a questionnaire stands before it (409)."""
    due = pending_questionnaire(session, participant, design)
    if due is not None:
        raise Conflict(f"answer the questionnaire {due.name!r} first")


def _questionnaire_now(
    session: Session, participant: Participant, design: StudyDesign, name: str
) -> QuestionnaireDesign:
    """The questionnaire ``name`` if it is the participant's turn for it, else 404 or 409."""
    questionnaire = design.questionnaire(name)
    if questionnaire is None:
        known = ", ".join(q.name for q in design.questionnaires) or "none"
        raise NotFound(f"this study has no questionnaire {name!r} (its questionnaires: {known})")
    require_active(participant)
    due = pending_questionnaire(session, participant, design)
    if due is None or due.name != name:
        now = "a trial" if due is None else f"the questionnaire {due.name!r}"
        raise Conflict(f"it is not the turn of the questionnaire {name!r}; {now} comes now")
    return questionnaire


# --- checking answers ---------------------------------------------------------------------


def _is_number(value: Any) -> bool:
    # JSON true/false arrive as bool, which Python counts as int: they are not answers here.
    return isinstance(value, int | float) and not isinstance(value, bool)


def _checked_value(item: QuestionnaireItem, value: Any) -> Any:
    """The answer ``value`` to ``item`` as stored, or ValueError saying what is wrong."""
    if isinstance(item, SingleChoiceItem):
        if not isinstance(value, str) or value not in item.options:
            raise ValueError(f"must be one of {list(item.options)}, got {value!r}")
        return value
    if isinstance(item, MultipleChoiceItem):
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ValueError(f"must be a list of options from {list(item.options)}, got {value!r}")
        unknown = [v for v in value if v not in item.options]
        if unknown:
            raise ValueError(f"{unknown} are not among the options {list(item.options)}")
        if len(set(value)) != len(value):
            raise ValueError("each option may be chosen once")
        if item.required and not value:
            raise ValueError("is required: choose at least one option")
        return [option for option in item.options if option in value]  # the file's order
    if isinstance(item, LikertItem):
        if not _is_number(value) or value not in item.values:
            raise ValueError(
                f"must be one of the scale's points {item.values[0]}..{item.values[-1]} "
                f"(step {item.values[1] - item.values[0]}), got {value!r}"
            )
        return int(value)
    if isinstance(item, NumberItem):
        if not _is_number(value) or not math.isfinite(value):
            raise ValueError(f"must be a number, got {value!r}")
        if not item.min <= value <= item.max:
            unit = f" {item.unit}" if item.unit else ""
            raise ValueError(f"must be in [{item.min:g}, {item.max:g}]{unit}, got {value:g}")
        if item.integer:
            if value != int(value):
                raise ValueError(f"must be a whole number, got {value:g}")
            return int(value)
        return value
    assert isinstance(item, TextItem)
    if not isinstance(value, str):
        raise ValueError(f"must be text, got {value!r}")
    if len(value) > item.max_length:
        raise ValueError(f"may hold at most {item.max_length} characters, got {len(value)}")
    if item.required and not value.strip():
        raise ValueError("is required: it must not be empty")
    return value


def _refuse_unknown_items(questionnaire: QuestionnaireDesign, answers: Answers) -> None:
    for name in answers:
        if questionnaire.item(name) is None:
            raise InvalidInput(
                f"answers.{name}", f"the questionnaire {questionnaire.name!r} has no such item"
            )


def checked_answers(questionnaire: QuestionnaireDesign, answers: Answers) -> Answers:
    """Every answer checked against its item, in the items' order; 422 names the item.

    An optional item may be left out, null or (text) empty: then it has no key in the
    result.
    """
    _refuse_unknown_items(questionnaire, answers)
    checked: Answers = {}
    for item in questionnaire.items:
        value = answers.get(item.name)
        # An empty text box is no answer, as an unticked choice is none.
        if value is None or (isinstance(item, TextItem) and value == ""):
            if item.required:
                raise InvalidInput(f"answers.{item.name}", "is required")
            continue
        try:
            checked[item.name] = _checked_value(item, value)
        except ValueError as exc:
            raise InvalidInput(f"answers.{item.name}", str(exc)) from None
    return checked


def _checked_draft(questionnaire: QuestionnaireDesign, answers: Answers) -> Answers:
    """A draft holds whatever the page's controls hold, finished or not, but nothing else:
    known items only, each a string, a number, a list of strings or null, bounded in size."""
    _refuse_unknown_items(questionnaire, answers)
    for name, value in answers.items():
        if isinstance(value, list):
            if len(value) > MAX_OPTIONS or not all(
                isinstance(v, str) and len(v) <= MAX_TEXT_LENGTH for v in value
            ):
                raise InvalidInput(f"answers.{name}", "a draft's list holds option texts only")
        elif isinstance(value, str):
            if len(value) > MAX_TEXT_LENGTH:
                raise InvalidInput(
                    f"answers.{name}", f"a draft's text may hold {MAX_TEXT_LENGTH} characters"
                )
        elif value is not None and not (_is_number(value) and math.isfinite(value)):
            raise InvalidInput(f"answers.{name}", f"not an answer of any item: {value!r}")
    return {name: value for name, value in answers.items() if value is not None}


# --- drafts and submissions ----------------------------------------------------------------


def save_answers_draft(
    session: Session,
    participant: Participant,
    design: StudyDesign,
    *,
    name: str,
    answers: Answers,
    now: datetime,
) -> None:
    """Keep the answers given so far, so that a reload or a second tab restores them."""
    questionnaire = _questionnaire_now(session, participant, design, name)
    values = _checked_draft(questionnaire, answers)
    draft = session.get(QuestionnaireDraft, (participant.id, name))
    if draft is None:
        session.add(
            QuestionnaireDraft(
                participant_id=participant.id, questionnaire=name, answers=values, updated_at=now
            )
        )
    else:
        draft.answers, draft.updated_at = values, now
    mark_seen(session, participant, design, now)
    session.commit()


def answers_draft(session: Session, participant: Participant, name: str) -> Answers:
    """The saved draft of questionnaire ``name``, or no answers."""
    draft = session.get(QuestionnaireDraft, (participant.id, name))
    return {} if draft is None else dict(draft.answers)


@dataclass(frozen=True)
class QuestionnaireOutcome:
    name: str
    answers: Answers
    submitted_at: datetime
    created: bool  # False for a repeat of the same answers


def submit_questionnaire(
    session: Session,
    participant: Participant,
    design: StudyDesign,
    *,
    name: str,
    answers: Answers,
    now: datetime,
) -> QuestionnaireOutcome:
    """Store the answers once (the draft goes); the last end questionnaire completes.

    ``participant`` was read in this writing transaction (``authenticate``); its row is
    locked here (PostgreSQL; SQLite has one writer at a time) so that two tabs submitting
    at once store one response.
    """
    participant = reread_for_writing(session, participant)
    stored = session.get(QuestionnaireResponse, (participant.id, name))
    if stored is not None:
        questionnaire = design.questionnaire(name)
        if questionnaire is None or checked_answers(questionnaire, answers) != stored.answers:
            raise Conflict(
                f"the questionnaire {name!r} was submitted at {stored.submitted_at.isoformat()}; "
                "its answers cannot change"
            )
        mark_seen(session, participant, design, now)
        session.commit()
        return QuestionnaireOutcome(name, dict(stored.answers), stored.submitted_at, False)
    questionnaire = _questionnaire_now(session, participant, design, name)
    values = checked_answers(questionnaire, answers)
    session.add(
        QuestionnaireResponse(
            participant_id=participant.id, questionnaire=name, answers=values, submitted_at=now
        )
    )
    draft = session.get(QuestionnaireDraft, (participant.id, name))
    if draft is not None:
        session.delete(draft)
    session.flush()
    done = phases_done(session, participant, design)
    append_event(
        session,
        participant_id=participant.id,
        kind="questionnaire",
        phase=None,
        payload={"questionnaire": name, "after_phases": done, "answers": values},
        created_at=now,
    )
    if pending_questionnaire(session, participant, design) is None:
        open_next_session(session, participant, design, done, now)
    if done == design.phases_total and pending_questionnaire(session, participant, design) is None:
        participant.completed_at = now
        participant.completion_code = new_completion_code()
        append_event(
            session,
            participant_id=participant.id,
            kind="completed",
            phase=design.phases_total,
            payload=None,
            created_at=now,
        )
    mark_seen(session, participant, design, now)
    session.commit()
    return QuestionnaireOutcome(name, values, now, True)
