"""The study's data as files: CSV and JSON per table, and a zip bundle with a codebook.

Four tables: ``participants``, ``submissions`` (one row per participant and phase, or trial),
``events`` (the append-only log) and ``summary`` (one wide row per participant with every
phase's |det Phibar|, E_RMSE and diverged flag). Every export streams: rows are selected
as plain column tuples with ``yield_per`` (a server-side cursor on PostgreSQL; SQLite reads
its cursor lazily) and written out in batches, so memory does not grow with the study.

The experimenter's previews (:mod:`app.services.previews`) are left out of every table
unless ``include_previews`` asks for them; the participants table marks them (``preview``).

An export reads one consistent snapshot (:func:`read_snapshot`) without taking the write
lock, so participants keep submitting while a large study is exported. The routes wrap
:func:`iter_table` and :func:`iter_zip` in a ``StreamingResponse``;
``teachlab export`` writes the same bytes to files with :func:`write_export`.
"""

from __future__ import annotations

import csv
import io
import json
import math
import zipfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime
from itertools import groupby
from pathlib import Path
from typing import Any

from sqlalchemy import ColumnElement, Engine, or_, select
from sqlalchemy.orm import Session

from app.db import reading, utcnow
from app.design import PhaseDesign, StudyDesign
from app.models import Event, Participant, QuestionnaireResponse, Submission
from app.questionnaire_design import (
    LikertItem,
    MultipleChoiceItem,
    NumberItem,
    QuestionnaireDesign,
    QuestionnaireItem,
    SingleChoiceItem,
)
from app.services.dashboard import participant_status
from app.services.previews import real_participants
from app.services.replay import study_has_replay
from app.teaching import PendulumFeatures, machine_teacher_optimum

#: The key of a snapshot's moment in its ``Session.info`` (see :func:`read_snapshot`).
AS_OF = "teachlab_as_of"

#: Rows fetched from the database per round trip.
FETCH_ROWS = 1000
#: Rows encoded per chunk handed to the client.
CHUNK_ROWS = 500

MEDIA_TYPES = {
    "csv": "text/csv; charset=utf-8",
    "json": "application/json",
    "zip": "application/zip",
}


class UnknownTable(ValueError):
    """A table name that is not one of :data:`TABLES`."""


@dataclass(frozen=True)
class Column:
    """One exported column, as the codebook explains it."""

    name: str
    type: str
    unit: str
    meaning: str


Row = dict[str, Any]


# --- columns ------------------------------------------------------------------------------

_TIMESTAMP = "timestamp"
_UTC = "UTC, ISO 8601"


def _status_coding(design: StudyDesign) -> str:
    timeout = f"{design.inactivity_timeout_minutes:g} minutes"
    if not design.sessions:
        return (
            f"completed, active, or dropped_out (unfinished and not seen for {timeout}) "
            "at the time of the export."
        )
    return (
        "At the time of the export: completed; waiting (finished a session, the next one "
        "not open yet or open now); overdue (the next session's window has passed and the "
        "study lets a late return go on); closed (past that window in a study that closes "
        "then, or closed on a late return); active (inside a session, seen within "
        f"{timeout}); or dropped_out (stopped inside a session, not seen for {timeout})."
    )


def _participant_columns(design: StudyDesign) -> tuple[Column, ...]:
    return (
        Column("participant_id", "integer", "", "The participant's number in this database."),
        Column(
            "external_id", "text", "", "The recruiter's participant id (e.g. PROLIFIC_PID), if any."
        ),
        Column(
            "recruiter_params",
            "JSON object",
            "",
            "The recruiter's other query parameters on the study link (e.g. STUDY_ID).",
        ),
        Column("group", "text", "", f"Assigned group, one of {', '.join(design.groups)}."),
        Column(
            "noise_seed",
            "integer",
            "",
            "Seed of the participant's own noise generator; phase k draws from "
            "numpy.random.default_rng([noise_seed, k]).",
        ),
        Column("current_phase", "integer", "", "The phase the participant is on (or last did)."),
        *(
            (Column("current_trial", "integer", "", "The trial of that phase they are on."),)
            if design.has_multi_trial_phase
            else ()
        ),
        Column("status", "text", "", _status_coding(design)),
        Column("assigned_at", _TIMESTAMP, _UTC, "When the group was assigned."),
        Column("created_at", _TIMESTAMP, _UTC, "When the participant record was created."),
        Column("consented_at", _TIMESTAMP, _UTC, "When the participant gave consent."),
        Column("last_seen_at", _TIMESTAMP, _UTC, "The participant's last request."),
        Column(
            "completed_at", _TIMESTAMP, _UTC, "When the last phase was submitted; empty if not."
        ),
        Column("completion_code", "text", "", "The code shown at the end (e.g. for Prolific)."),
        Column(
            "preview",
            "boolean",
            "",
            "A preview the experimenter walked from the dashboard, not a participant; "
            "exported only when asked for (include_previews).",
        ),
    )


def _session_column(design: StudyDesign) -> tuple[Column, ...]:
    """A study over several visits says which visit each trial was made in."""
    if not design.sessions:
        return ()
    firsts = ", ".join(
        f"session {n + 2} from P{visit.phases[0]}" for n, visit in enumerate(design.sessions)
    )
    return (
        Column(
            "session",
            "integer",
            "",
            f"The visit the trial was made in: session 1 from P1, {firsts}. Session s > 1 "
            "draws its noise from numpy.random.default_rng([noise_seed, phase, s]).",
        ),
    )


def _trial_column(design: StudyDesign) -> tuple[Column, ...]:
    """A study with a phase of several trials says which trial of its phase each row is (a
    study of one trial per phase, the paper's, keeps its columns as they were)."""
    if not design.has_multi_trial_phase:
        return ()
    trials = ", ".join(f"P{n}: {p.trials}" for n, p in enumerate(design.phases, start=1))
    return (
        Column(
            "trial",
            "integer",
            "",
            f"The trial of the phase, 1-based (trials per phase: {trials}). Trial k > 1 draws "
            "its noise from numpy.random.default_rng([noise_seed, phase, session, k]).",
        ),
    )


def _trial_value(design: StudyDesign, trial: int) -> Row:
    return {"trial": trial} if design.has_multi_trial_phase else {}


def _feedback_columns(design: StudyDesign) -> tuple[Column, ...]:
    """A study with the replay feedback has the time spent on it (the paper's has none)."""
    if not study_has_replay(design):
        return ()
    return (
        Column(
            "feedback_seconds",
            "number",
            "s",
            "From the submission to going on from the replay of the learnt movement; empty in "
            "a trial without the replay, or when the next trial was submitted without it.",
        ),
        Column("feedback_continued_at", _TIMESTAMP, _UTC, "When the participant left the replay."),
    )


def _feedback_values(design: StudyDesign, row: Any) -> Row:
    if not study_has_replay(design):
        return {}
    return {
        "feedback_seconds": row.feedback_seconds,
        "feedback_continued_at": row.feedback_continued_at,
    }


def _records_feedback(design: StudyDesign) -> bool:
    """Whether some trial gives feedback other than the score, so that ``guided`` (the
    score) no longer says all a trial showed (the paper's study: it does)."""
    return any(
        set(kinds) - {"score"} for phase in design.phases for kinds in phase.feedback.values()
    )


def _guided_column(design: StudyDesign) -> Column:
    meaning = "Whether the participant could ask for the score."
    if _records_feedback(design):
        meaning += " The score feedback only: feedback gives every kind the trial showed."
    return Column("guided", "boolean", "", meaning)


def _feedback_kind_column(design: StudyDesign) -> tuple[Column, ...]:
    """A study with feedback beyond the score says which feedback each trial showed."""
    if not _records_feedback(design):
        return ()
    return (
        Column(
            "feedback",
            "JSON array",
            "",
            "Every kind of feedback the trial showed the participant, of score (the index on "
            "request), optimal_action (the optimal action beside each confirmed one) and "
            "replay (the learnt movement after the submission); [] for none. As the server "
            "gave it; for a submission stored before teachlab recorded it, the study file's "
            "feedback for the group and phase.",
        ),
    )


def _feedback_kind_value(design: StudyDesign, row: Any) -> Row:
    if not _records_feedback(design):
        return {}
    if row.feedback is not None:
        return {"feedback": row.feedback}
    # Stored before 0013: the study file's feedback is what the server enforced then.
    known = 1 <= row.phase <= design.phases_total
    return {"feedback": list(design.feedback(row.phase, row.group)) if known else None}


def _exported_points(design: StudyDesign) -> int:
    """How many via points a row has room for: N, or the most given states of an actions
    phase where that is more (the paper's study: N)."""
    counts = [len(phase.given_states or ()) for phase in design.phases]
    return max(design.points_per_trial, *counts)


def _action_columns(design: StudyDesign) -> tuple[Column, ...]:
    """A study with an actions phase says what each row demonstrated, and for an actions
    trial the actions set, the optimal ones and the action error (SPEC section 7); a study
    of chosen states only, the paper's, keeps its columns as they were."""
    if not design.has_actions_phase:
        return ()
    robot, n = design.robot_model, _exported_points(design)
    unit = robot.action_unit
    return (
        Column(
            "demonstration",
            "text",
            "",
            "states (via points chosen by the participant) or actions (set at the study's "
            "given states, which are then the via point columns; noise and score are empty).",
        ),
        *(
            Column(
                f"{prefix}{name}_{i}",
                "number",
                unit,
                f"{label} {name} at given state {i} (actions trials).",
            )
            for prefix, label in (("", "The participant's action"), ("optimal_", "The optimal"))
            for i in range(1, n + 1)
            for name in robot.action_names
        ),
        Column(
            "action_bound",
            "number",
            unit,
            f"The bound of an action, {robot.action_bound_key} (|{robot.action_symbol}| <= it).",
        ),
        Column(
            "action_error",
            "number",
            "dimensionless",
            "(1/N) sum_i |a_i - a*_i| / max_i |a*_i| (SPEC section 7; actions trials).",
        ),
    )


def _action_values(design: StudyDesign, row: Any, what: str) -> Row:
    if not design.has_actions_phase:
        return {}
    n, names = _exported_points(design), design.robot_model.action_names
    cells: Row = {"demonstration": row.demonstration}
    for prefix, rows in (("", row.actions), ("optimal_", row.optimal_actions)):
        rows = rows or []
        if len(rows) > n:
            raise ValueError(f"{what} has {len(rows)} actions, but the study exports {n}")
        for i in range(1, n + 1):
            action = rows[i - 1] if i <= len(rows) else [None] * len(names)
            cells |= {f"{prefix}{name}_{i}": v for name, v in zip(names, action, strict=True)}
    return cells | {"action_bound": row.action_bound, "action_error": row.action_error}


def _submission_columns(design: StudyDesign) -> tuple[Column, ...]:
    if design.robot != "pendulum":
        return _robot_submission_columns(design)
    n = _exported_points(design)
    s = PendulumFeatures().n_features
    points = [
        column
        for i in range(1, n + 1)
        for column in (
            Column(f"q_{i}", "number", "rad", f"Angle of via point {i}, from the hanging rest."),
            Column(f"qd_{i}", "number", "rad/s", f"Angular velocity of via point {i}."),
        )
    ]
    noise = [
        Column(
            f"noise_{i}",
            "number",
            "N m",
            f"The noise eps_{i} ~ N(0, sigma) added to the teacher's action at point {i}.",
        )
        for i in range(1, n + 1)
    ]
    features = ("sin q", "qd")
    phi = [
        Column(
            f"{name}_{r}_{i}",
            "number",
            unit,
            f"{label} row {r} ({features[r - 1]}{scale}) of point {i}.",
        )
        for name, unit, label, scale in (
            ("phi", "1 | rad/s", "Phi, raw feature", ""),
            ("phibar", "", "Phibar, normalised feature", f" / {design.v_max:g}, over sqrt 2"),
        )
        for r in range(1, s + 1)
        for i in range(1, n + 1)
    ]
    return (
        Column("participant_id", "integer", "", "The participant (see participants)."),
        Column("group", "text", "", "The participant's group."),
        Column("phase", "integer", "", "Phase number, 1-based (see the study configuration)."),
        *_trial_column(design),
        *_session_column(design),
        Column("skill", "text", "", "The skill taught in the phase."),
        _guided_column(design),
        *_feedback_kind_column(design),
        *points,
        Column(
            "abs_det_phibar",
            "number",
            "dimensionless, [0, 1]",
            "|det Phibar| of the via points (sqrt(det((s/N) Phibar Phibar^T)) when N != s).",
        ),
        Column("score", "number", "dimensionless, [0, 100]", "The index 100 |det Phibar|."),
        *noise,
        Column("theta_k", "number", "1/s^2", "Learnt stiffness k of theta~ = (k, d)."),
        Column("theta_d", "number", "1/s", "Learnt damping d of theta~ = (k, d)."),
        Column(
            "e_rmse",
            "number",
            "state units (rad, rad/s)",
            "E_RMSE: mean over the 3 s rollout's steps of the Euclidean distance between the "
            "target and the learnt state (eq. rmse).",
        ),
        Column("e_l2", "number", "as theta", "E_l2 = ||theta~ - theta*|| (eq. l2norm)."),
        *_action_columns(design),
        Column(
            "diverged",
            "boolean",
            "",
            "The learnt rollout left |q|, |qd| <= 1e6 and was held there; E_RMSE counts that.",
        ),
        Column(
            "seconds_from_display",
            "number",
            "s",
            "From the trial being shown to the submission; empty if the page never said.",
        ),
        Column(
            "seconds_from_first_move",
            "number",
            "s",
            "From the first slider move to the submission; empty if no slider moved.",
        ),
        *_feedback_columns(design),
        Column("shown_at", _TIMESTAMP, _UTC, "When the trial was first shown."),
        Column("submitted_at", _TIMESTAMP, _UTC, "When the submission was stored."),
        Column("first_move_at", _TIMESTAMP, _UTC, "The first slider move of the phase."),
        Column("sigma", "number", "N m", "The noise standard deviation of the submission."),
        Column("v_max", "number", "rad/s", "The velocity bound V of the box and of Phibar."),
        Column("lam", "number", "", "The ridge parameter lambda of the learner."),
        *phi,
    )


def _robot_submission_columns(design: StudyDesign) -> tuple[Column, ...]:
    """The submissions of another robot than the pendulum (the arm): the same table with
    the robot's columns in place of the pendulum's q_i, qd_i, noise_i, theta_k, theta_d,
    phi and phibar, and its robot, domain and Theta~'s shape, so that each row can be
    recomputed from the export alone."""
    robot, n = design.robot_model, _exported_points(design)
    outputs, s = robot.theta_shape
    of = f"({robot.name})"
    points = [
        Column(f"{c.name}_{i}", "number", c.unit, f"{c.label.capitalize()} of via point {i} {of}.")
        for i in range(1, n + 1)
        for c in robot.coordinates
    ]
    noise = [
        Column(
            f"noise_{r}_{i}",
            "number",
            "N",
            f"The noise eps ~ N(0, sigma) added to output {r} of the teacher's action at "
            f"point {i} {of}.",
        )
        for i in range(1, n + 1)
        for r in range(1, outputs + 1)
    ]
    theta = [
        Column(f"theta_{r}_{c}", "number", "", f"Learnt Theta~ row {r}, column {c} {of}.")
        for r in range(1, outputs + 1)
        for c in range(1, s + 1)
    ]
    domain = [
        Column(f"{c.name}_{end}", "number", c.unit, f"The domain's {end} of {c.name} {of}.")
        for c in robot.coordinates
        for end in ("min", "max")
    ]
    features = ", ".join(f"phi row {r}" for r in range(1, s + 1))
    phi = [
        Column(f"{name}_{r}_{i}", "number", "", f"{label} row {r} of point {i} {of}.")
        for name, label in (("phi", "Phi, raw feature"), ("phibar", "Phibar, normalised feature"))
        for r in range(1, s + 1)
        for i in range(1, n + 1)
    ]
    return (
        Column("participant_id", "integer", "", "The participant (see participants)."),
        Column("group", "text", "", "The participant's group."),
        Column("phase", "integer", "", "Phase number, 1-based (see the study configuration)."),
        *_trial_column(design),
        Column("skill", "text", "", "The skill taught in the phase."),
        _guided_column(design),
        *_feedback_kind_column(design),
        Column("robot", "text", "", "The learner robot taught (pendulum or arm)."),
        *points,
        Column(
            "abs_det_phibar",
            "number",
            "dimensionless, [0, 1]",
            "The raw |det Phibar| of the via points: sqrt(det G), G = (s/N) Phibar Phibar^T "
            "(s x s; for N = s exactly |det Phibar|).",
        ),
        Column(
            "score",
            "number",
            "dimensionless, [0, 100]",
            _robot_score_meaning(design),
        ),
        *noise,
        Column("theta_shape", "text", "", f"The shape of Theta~, rows x columns ({features})."),
        *theta,
        Column(
            "e_rmse",
            "number",
            "task-space state units (m, m/s)",
            "E_RMSE: mean over the rollout's steps of the Euclidean distance between the "
            "target and the learnt via-point state.",
        ),
        Column("e_l2", "number", "as Theta", "E_l2 = ||Theta~ - Theta*||, Frobenius norm."),
        *_action_columns(design),
        Column(
            "diverged",
            "boolean",
            "",
            "The learnt rollout left the divergence bound 1e6 and was held there.",
        ),
        Column(
            "seconds_from_display",
            "number",
            "s",
            "From the trial being shown to the submission; empty if the page never said.",
        ),
        Column(
            "seconds_from_first_move",
            "number",
            "s",
            "From the first move of a via point to the submission; empty if none moved.",
        ),
        *_feedback_columns(design),
        Column("shown_at", _TIMESTAMP, _UTC, "When the trial was first shown."),
        Column("submitted_at", _TIMESTAMP, _UTC, "When the submission was stored."),
        Column("first_move_at", _TIMESTAMP, _UTC, "The first move of a via point."),
        Column("sigma", "number", "N", "The noise standard deviation of the submission."),
        Column("v_max", "number", "m/s", "The velocity bound V of the domain and of Phibar."),
        *domain,
        Column("lam", "number", "", "The ridge parameter lambda of the learner."),
        *phi,
    )


def _robot_score_meaning(design: StudyDesign) -> str:
    """The codebook's words for the index of another robot, with the optimum's volume, so
    that the score can be recomputed from abs_det_phibar alone."""
    s, n = design.robot_model.n_features, design.points_per_trial
    optimum = machine_teacher_optimum(design.robot, design.via_domain, n).volume
    return (
        "The index, the D-efficiency 100 (det G / det G*)^(1/s) = 100 (abs_det_phibar / "
        f"{optimum:.6g})^(2/{s}), at most 100, where {optimum:.6g} is sqrt(det G*) of the "
        f"machine teacher's optimal {n} points in the domain (SPEC section 6): 100 is as "
        "informative as the optimum. Empty in an actions trial."
    )


def _return_visit_events(design: StudyDesign) -> str:
    if not design.sessions:
        return ""
    return (
        ", session_finished (payload: the session ended, when the next opens and closes), "
        "return_link (signed in again from a return link or recruiter id), session_returned "
        "(payload: session, late, the study's late rule), session_closed (a late return the "
        "study's rule closed)"
    )


def _replay_events(design: StudyDesign) -> str:
    if not study_has_replay(design):
        return ""
    return ", replay_continued (payload: the trial and the seconds spent on its replay)"


def _action_events(design: StudyDesign) -> str:
    if not design.has_actions_phase:
        return ""
    return (
        ", optimal_action_shown (payload: trial, index of the given state, the action "
        "confirmed there and the optimal action shown); a submission of actions has actions "
        "in its payload in place of points"
    )


def _event_columns(design: StudyDesign) -> tuple[Column, ...]:
    return (
        Column("event_id", "integer", "", "Position in the append-only log."),
        Column("participant_id", "integer", "", "The participant, if the event has one."),
        Column(
            "kind",
            "text",
            "",
            "consent, consent_repeated (a consent request sent again after its answer was "
            "lost: the same participant, a new token), page_view (payload: page, language "
            "shown, client_time), focus, blur, trial_shown, "
            "slider_move, score_check (payload: points and score), submission, questionnaire "
            "(payload: questionnaire, after_phases and the answers), completed, "
            "slot_released, slot_reclaimed, preview_started (a preview of payload.group "
            "begins at this phase)"
            + _return_visit_events(design)
            + _replay_events(design)
            + _action_events(design),
        ),
        Column("phase", "integer", "", "The phase the event belongs to, if any."),
        Column("payload", "JSON object", "", "The event's details."),
        Column("created_at", _TIMESTAMP, _UTC, "When the event was logged."),
        Column("prev_hash", "text", "SHA-256 hex", "The hash of the previous event."),
        Column(
            "hash",
            "text",
            "SHA-256 hex",
            "sha256(prev_hash + canonical JSON of participant_id, kind, phase, payload, "
            "created_at): an edited or deleted row breaks the chain.",
        ),
    )


def _summary_trials(design: StudyDesign) -> Iterator[tuple[int, PhaseDesign, int]]:
    """Every (phase number, phase, trial) of the study, in order."""
    for number, phase in enumerate(design.phases, start=1):
        for trial in range(1, phase.trials + 1):
            yield number, phase, trial


def _summary_prefix(number: int, trials: int, trial: int) -> str:
    """``p3`` for a phase of one trial (the paper's columns), ``p3_t2`` in a longer phase."""
    return f"p{number}" if trials == 1 else f"p{number}_t{trial}"


def _summary_columns(design: StudyDesign) -> tuple[Column, ...]:
    per_phase = []
    for number, phase, trial in _summary_trials(design):
        guided = f", guided for {', '.join(phase.score_groups)}" if phase.score_groups else ""
        of_trial = "" if phase.trials == 1 else f" trial {trial}"
        what = f"phase {number}{of_trial} ({phase.skill}{guided})"
        prefix = _summary_prefix(number, phase.trials, trial)
        per_phase += [
            Column(f"{prefix}_abs_det_phibar", "number", "[0, 1]", f"|det Phibar| in {what}."),
            Column(f"{prefix}_e_rmse", "number", "state units", f"E_RMSE in {what}."),
            Column(f"{prefix}_diverged", "boolean", "", f"Whether the rollout of {what} diverged."),
        ]
    answers = [
        Column(
            _summary_answer_column(questionnaire, item),
            _item_type(item),
            _item_unit(item),
            f"{item.text} ({questionnaire.name}; {_item_coding(item)})",
        )
        for questionnaire in design.questionnaires
        for item in questionnaire.items
    ]
    return (
        Column("participant_id", "integer", "", "The participant (see participants)."),
        Column("group", "text", "", "The participant's group."),
        Column("completed_at", _TIMESTAMP, _UTC, "When the last phase was submitted."),
        Column("phases_submitted", "integer", "", "How many phases the participant submitted."),
        *per_phase,
        *answers,
    )


def _summary_answer_column(questionnaire: QuestionnaireDesign, item: QuestionnaireItem) -> str:
    return f"{questionnaire.name}__{item.name}"


def _item_type(item: QuestionnaireItem) -> str:
    if isinstance(item, MultipleChoiceItem):
        return "JSON array"
    if isinstance(item, LikertItem) or (isinstance(item, NumberItem) and item.integer):
        return "integer"
    return "number" if isinstance(item, NumberItem) else "text"


def _item_unit(item: QuestionnaireItem) -> str:
    return (item.unit or "") if isinstance(item, NumberItem) else ""


def _item_coding(item: QuestionnaireItem) -> str:
    """How an answer to ``item`` is written, for the codebook."""
    optional = "" if item.required else "; empty if not answered (optional)"
    if isinstance(item, SingleChoiceItem):
        return f"one of: {' / '.join(item.options)}{optional}"
    if isinstance(item, MultipleChoiceItem):
        return f"the chosen options, in this order: {' / '.join(item.options)}{optional}"
    if isinstance(item, LikertItem):
        values = item.values
        return (
            f"{item.points}-point scale {values[0]} ({item.low_label}) to {values[-1]} "
            f"({item.high_label}) in steps of {values[1] - values[0]}{optional}"
        )
    if isinstance(item, NumberItem):
        whole = "a whole number" if item.integer else "a number"
        return f"{whole} in [{item.min:g}, {item.max:g}]{optional}"
    return f"free text, at most {item.max_length} characters{optional}"


def _answer_columns(design: StudyDesign) -> tuple[Column, ...]:
    names = ", ".join(q.name for q in design.questionnaires)
    return (
        Column("participant_id", "integer", "", "The participant (see participants)."),
        Column("questionnaire", "text", "", f"The questionnaire, one of {names}."),
        Column("item", "text", "", "The item's name (the codebook lists each item's coding)."),
        Column(
            "value",
            "text, number or JSON array",
            "",
            "The answer as coded for its item (see the questionnaire items below).",
        ),
        Column("submitted_at", _TIMESTAMP, _UTC, "When the questionnaire was submitted."),
    )


# --- rows ---------------------------------------------------------------------------------


def _participants_in(include_previews: bool) -> tuple[ColumnElement[bool], ...]:
    """The WHERE clauses of a query of participants: none, or every one but the previews."""
    return () if include_previews else (real_participants(),)


def _rows_in(column: Any, include_previews: bool) -> tuple[ColumnElement[bool], ...]:
    """The WHERE clauses of a table whose ``column`` names a participant (or none)."""
    if include_previews:
        return ()
    counted = select(Participant.id).where(real_participants())
    return (or_(column.is_(None), column.in_(counted)),)


def _participant_rows(
    session: Session, design: StudyDesign, include_previews: bool
) -> Iterator[Row]:
    as_of = session.info.get(AS_OF) or utcnow()
    status = participant_status(design, as_of).label("status")
    rows = session.execute(
        select(
            status,
            Participant.id,
            Participant.external_id,
            Participant.recruiter_params,
            Participant.group,
            Participant.noise_seed,
            Participant.current_phase,
            Participant.current_trial,
            Participant.assigned_at,
            Participant.created_at,
            Participant.consented_at,
            Participant.last_seen_at,
            Participant.completed_at,
            Participant.completion_code,
            Participant.is_preview,
        )
        .where(*_participants_in(include_previews))
        .order_by(Participant.id)
        .execution_options(yield_per=FETCH_ROWS)
    )
    for row in rows:
        yield {
            "participant_id": row.id,
            "external_id": row.external_id,
            "recruiter_params": row.recruiter_params,
            "group": row.group,
            "noise_seed": row.noise_seed,
            "current_phase": row.current_phase,
            **({"current_trial": row.current_trial} if design.has_multi_trial_phase else {}),
            "status": row.status,
            "assigned_at": row.assigned_at,
            "created_at": row.created_at,
            "consented_at": row.consented_at,
            "last_seen_at": row.last_seen_at,
            "completed_at": row.completed_at,
            "completion_code": row.completion_code,
            "preview": row.is_preview,
        }


def _indexed(prefix: str, values: list[Any], n: int, what: str) -> Row:
    if len(values) > n:
        raise ValueError(f"{what} has {len(values)} values, but the study exports {n}")
    return {f"{prefix}_{i}": values[i - 1] if i <= len(values) else None for i in range(1, n + 1)}


def _matrix(prefix: str, matrix: list[list[float]], rows: int, n: int, what: str) -> Row:
    out: Row = {}
    for r in range(1, rows + 1):
        values = matrix[r - 1] if r <= len(matrix) else []
        out |= _indexed(f"{prefix}_{r}", values, n, what)
    return out


def _points(points: list[list[float]], n: int, what: str) -> Row:
    if len(points) > n:
        raise ValueError(f"{what} has {len(points)} points, but the study exports {n}")
    row: Row = {}
    for i in range(1, n + 1):
        q, qd = points[i - 1] if i <= len(points) else (None, None)
        row[f"q_{i}"] = q
        row[f"qd_{i}"] = qd
    return row


def _robot_values(row: Any, n: int, design: StudyDesign, what: str) -> Row:
    """The robot's own cells of a submission of another robot than the pendulum."""
    robot = design.robot_model
    outputs, s = robot.theta_shape
    if row.robot != robot.name:
        raise ValueError(f"{what} is of the {row.robot}, but the study exports the {robot.name}")
    if len(row.points) > n:
        raise ValueError(f"{what} has {len(row.points)} points, but the study exports {n}")
    names = robot.coordinate_names
    cells: Row = {}
    for i in range(1, n + 1):
        point = row.points[i - 1] if i <= len(row.points) else [None] * len(names)
        cells |= {f"{name}_{i}": value for name, value in zip(names, point, strict=True)}
    noise = row.noise or []  # none in an actions trial
    for i in range(1, n + 1):
        eps = noise[i - 1] if i <= len(noise) else [None] * outputs
        cells |= {f"noise_{r}_{i}": eps[r - 1] for r in range(1, outputs + 1)}
    cells["theta_shape"] = f"{len(row.theta)}x{len(row.theta[0])}"
    cells |= _matrix("theta", row.theta, outputs, s, what)
    for name in names:
        low, high = row.domain[name]
        cells |= {f"{name}_min": low, f"{name}_max": high}
    return cells


def _submission_rows(
    session: Session, design: StudyDesign, include_previews: bool
) -> Iterator[Row]:
    if design.robot != "pendulum":
        yield from _robot_submission_rows(session, design, include_previews)
        return
    n = _exported_points(design)
    s = PendulumFeatures().n_features
    rows = session.execute(
        select(*Submission.__table__.columns, Participant.group)
        .join(Participant, Submission.participant_id == Participant.id)
        .where(*_participants_in(include_previews))
        .order_by(Submission.participant_id, Submission.phase, Submission.trial)
        .execution_options(yield_per=FETCH_ROWS)
    )
    for row in rows:
        what = f"submission of participant {row.participant_id}, phase {row.phase}"
        yield {
            "participant_id": row.participant_id,
            "group": row.group,
            "phase": row.phase,
            **_trial_value(design, row.trial),
            **({"session": row.session} if design.sessions else {}),
            "skill": row.skill,
            "guided": row.guided,
            **_feedback_kind_value(design, row),
            **_points(row.points, n, what),
            "abs_det_phibar": row.abs_det_phibar,
            "score": row.score,
            **_indexed("noise", row.noise or [], n, what),
            "theta_k": row.theta_k,
            "theta_d": row.theta_d,
            "e_rmse": row.e_rmse,
            "e_l2": row.e_l2,
            **_action_values(design, row, what),
            "diverged": row.diverged,
            "seconds_from_display": row.seconds_from_display,
            "seconds_from_first_move": row.seconds_from_first_move,
            **_feedback_values(design, row),
            "shown_at": row.shown_at,
            "submitted_at": row.submitted_at,
            "first_move_at": row.first_move_at,
            "sigma": row.sigma,
            "v_max": row.v_max,
            "lam": row.lam,
            **_matrix("phi", row.phi, s, n, what),
            **_matrix("phibar", row.phibar, s, n, what),
        }


def _robot_submission_rows(
    session: Session, design: StudyDesign, include_previews: bool
) -> Iterator[Row]:
    n = _exported_points(design)
    s = design.robot_model.n_features
    rows = session.execute(
        select(*Submission.__table__.columns, Participant.group)
        .join(Participant, Submission.participant_id == Participant.id)
        .where(*_participants_in(include_previews))
        .order_by(Submission.participant_id, Submission.phase, Submission.trial)
        .execution_options(yield_per=FETCH_ROWS)
    )
    for row in rows:
        what = f"submission of participant {row.participant_id}, phase {row.phase}"
        yield {
            "participant_id": row.participant_id,
            "group": row.group,
            "phase": row.phase,
            **_trial_value(design, row.trial),
            "skill": row.skill,
            "guided": row.guided,
            **_feedback_kind_value(design, row),
            "robot": row.robot,
            "abs_det_phibar": row.abs_det_phibar,
            "score": row.score,
            "e_rmse": row.e_rmse,
            "e_l2": row.e_l2,
            **_action_values(design, row, what),
            "diverged": row.diverged,
            "seconds_from_display": row.seconds_from_display,
            "seconds_from_first_move": row.seconds_from_first_move,
            **_feedback_values(design, row),
            "shown_at": row.shown_at,
            "submitted_at": row.submitted_at,
            "first_move_at": row.first_move_at,
            "sigma": row.sigma,
            "v_max": row.v_max,
            "lam": row.lam,
            **_robot_values(row, n, design, what),
            **_matrix("phi", row.phi, s, n, what),
            **_matrix("phibar", row.phibar, s, n, what),
        }


def _event_rows(session: Session, design: StudyDesign, include_previews: bool) -> Iterator[Row]:
    rows = session.execute(
        select(
            Event.id,
            Event.participant_id,
            Event.kind,
            Event.phase,
            Event.payload,
            Event.created_at,
            Event.prev_hash,
            Event.hash,
        )
        .where(*_rows_in(Event.participant_id, include_previews))
        .order_by(Event.id)
        .execution_options(yield_per=FETCH_ROWS)
    )
    for row in rows:
        yield {
            "event_id": row.id,
            "participant_id": row.participant_id,
            "kind": row.kind,
            "phase": row.phase,
            "payload": row.payload,
            "created_at": row.created_at,
            "prev_hash": row.prev_hash,
            "hash": row.hash,
        }


def _answer_rows(session: Session, design: StudyDesign, include_previews: bool) -> Iterator[Row]:
    """One row per answered item, in the participants' order and the items' order.

    Answers to a questionnaire no longer in the study file are exported too (in the
    order they were stored), so that editing the file loses no data.
    """
    order = {
        (q.name, item.name): position
        for position, (q, item) in enumerate(
            (q, item) for q in design.questionnaires for item in q.items
        )
    }
    rows = session.execute(
        select(
            QuestionnaireResponse.participant_id,
            QuestionnaireResponse.questionnaire,
            QuestionnaireResponse.answers,
            QuestionnaireResponse.submitted_at,
        )
        .where(*_rows_in(QuestionnaireResponse.participant_id, include_previews))
        .order_by(QuestionnaireResponse.participant_id, QuestionnaireResponse.submitted_at)
        .execution_options(yield_per=FETCH_ROWS)
    )
    for row in rows:
        unknown = len(order)
        items = sorted(row.answers, key=lambda name: order.get((row.questionnaire, name), unknown))
        for item in items:
            yield {
                "participant_id": row.participant_id,
                "questionnaire": row.questionnaire,
                "item": item,
                "value": row.answers[item],
                "submitted_at": row.submitted_at,
            }


def _answers_by_participant(
    session: Session, design: StudyDesign, include_previews: bool
) -> dict[int, Row]:
    """The summary's answer cells of every participant who answered anything."""
    if not design.questionnaires:
        return {}
    cells: dict[int, Row] = {}
    rows = session.execute(
        select(
            QuestionnaireResponse.participant_id,
            QuestionnaireResponse.questionnaire,
            QuestionnaireResponse.answers,
        ).where(*_rows_in(QuestionnaireResponse.participant_id, include_previews))
    )
    for participant_id, questionnaire, answers in rows:
        row = cells.setdefault(participant_id, {})
        for item, value in answers.items():
            row[f"{questionnaire}__{item}"] = value
    return cells


def _summary_rows(session: Session, design: StudyDesign, include_previews: bool) -> Iterator[Row]:
    rows = session.execute(
        select(
            Participant.id,
            Participant.group,
            Participant.completed_at,
            Submission.phase,
            Submission.trial,
            Submission.abs_det_phibar,
            Submission.e_rmse,
            Submission.diverged,
        )
        .outerjoin(Submission, Submission.participant_id == Participant.id)
        .where(*_participants_in(include_previews))
        .order_by(Participant.id, Submission.phase, Submission.trial)
        .execution_options(yield_per=FETCH_ROWS)
    )
    trials = list(_summary_trials(design))
    answer_columns = [
        _summary_answer_column(q, item) for q in design.questionnaires for item in q.items
    ]
    # Answers are few (a handful of rows per participant) next to the submissions.
    answers = _answers_by_participant(session, design, include_previews)
    for participant_id, group in groupby(rows, key=lambda row: row.id):
        submitted = list(group)
        first = submitted[0]
        by_trial = {(row.phase, row.trial): row for row in submitted if row.phase is not None}
        row: Row = {
            "participant_id": participant_id,
            "group": first.group,
            "completed_at": first.completed_at,
            # A phase counts once its last trial is in.
            "phases_submitted": sum(
                (number, phase.trials) in by_trial
                for number, phase in enumerate(design.phases, start=1)
            ),
        }
        for number, phase, trial in trials:
            cell = by_trial.get((number, trial))
            prefix = _summary_prefix(number, phase.trials, trial)
            row[f"{prefix}_abs_det_phibar"] = None if cell is None else cell.abs_det_phibar
            row[f"{prefix}_e_rmse"] = None if cell is None else cell.e_rmse
            row[f"{prefix}_diverged"] = None if cell is None else cell.diverged
        given = answers.get(participant_id, {})
        for column in answer_columns:
            row[column] = given.get(column)
        yield row


@dataclass(frozen=True)
class _Table:
    columns: Callable[[StudyDesign], tuple[Column, ...]]
    rows: Callable[[Session, StudyDesign, bool], Iterator[Row]]
    description: str


_TABLES: dict[str, _Table] = {
    "participants": _Table(_participant_columns, _participant_rows, "One row per participant."),
    "submissions": _Table(
        _submission_columns,
        _submission_rows,
        "One row per participant and phase: the via points and what they taught the learner.",
    ),
    "events": _Table(
        _event_columns,
        _event_rows,
        "The append-only, hash-chained event log: every score check, page view, focus "
        "change, slider move and submission.",
    ),
    "summary": _Table(
        _summary_columns,
        _summary_rows,
        "One wide row per participant with every phase's |det Phibar|, E_RMSE and diverged "
        "flag (empty for a phase not submitted), the shape statistics programs want.",
    ),
}

#: The exported tables of every study, in the order of the bundle.
TABLES: tuple[str, ...] = tuple(_TABLES)

#: Exported only by a study with questionnaires.
_ANSWERS_TABLE = _Table(
    _answer_columns,
    _answer_rows,
    "One row per participant, questionnaire and answered item (a long table); an optional "
    "item left unanswered has no row.",
)


def tables_of(design: StudyDesign) -> dict[str, _Table]:
    """The tables a study exports: the four of every study, and ``answers`` when it asks
    questionnaires."""
    if not design.questionnaires:
        return _TABLES
    return {**_TABLES, "answers": _ANSWERS_TABLE}


def _table(name: str, design: StudyDesign) -> _Table:
    tables = tables_of(design)
    try:
        return tables[name]
    except KeyError:
        raise UnknownTable(f"unknown table {name!r}; the tables are {', '.join(tables)}") from None


def table_columns(table: str, design: StudyDesign) -> tuple[Column, ...]:
    """The columns of ``table`` for a study, in file order (UnknownTable for a bad name)."""
    return _table(table, design).columns(design)


# --- encodings ----------------------------------------------------------------------------


def _csv_cell(value: Any) -> str:
    # Most cells are floats and strings: test for them first (this runs once per cell).
    kind = type(value)
    if kind is float:
        return repr(_finite(value))
    if kind is str:
        return neutralised_text(value)
    if value is None:
        return ""
    if kind is bool:
        return "true" if value else "false"
    if kind is int:
        return str(value)
    if isinstance(value, datetime):
        return value.isoformat()
    if isinstance(value, dict | list):
        return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return str(value)


#: What a spreadsheet takes for the start of a formula (OWASP, CSV injection; CWE-1236).
FORMULA_TRIGGERS = ("=", "+", "-", "@", "\t", "\r")


def neutralised_text(text: str) -> str:
    """``text``, with a leading apostrophe if a spreadsheet would run it as a formula.

    A recruiter id such as ``=HYPERLINK(...)`` is data a participant chose; opened in a
    spreadsheet as it is, it would run. Only text cells pass through here: numbers (-0.5)
    are written by their own branch of :func:`_csv_cell` and never changed, and the JSON
    exports keep every text exactly.
    """
    return "'" + text if text.startswith(FORMULA_TRIGGERS) else text


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError(f"refusing to export the non-finite number {value}")
    return value


def _json_value(value: Any) -> Any:
    return value.isoformat() if isinstance(value, datetime) else value


def encode_csv(columns: Iterable[str], rows: Iterable[Row]) -> Iterator[str]:
    """CSV text in chunks: a header line, then the rows (empty cell = no value)."""
    names = list(columns)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    # With lines ending in "\n" the csv module quotes a cell holding "\n" but not one
    # holding a bare "\r" (a hostile recruiter id), which readers then take for a line
    # break; the rare row with one is written with every cell quoted.
    quoting_all = csv.writer(buffer, lineterminator="\n", quoting=csv.QUOTE_ALL)
    writer.writerow(names)
    for count, row in enumerate(rows, start=1):
        cells = [_csv_cell(row[name]) for name in names]
        (quoting_all if "\r" in "".join(cells) else writer).writerow(cells)
        if count % CHUNK_ROWS == 0:
            yield buffer.getvalue()
            buffer.seek(0)
            buffer.truncate()
    yield buffer.getvalue()


def encode_json(columns: Iterable[str], rows: Iterable[Row]) -> Iterator[str]:
    """A JSON array of objects in chunks, one object per row with the columns as keys."""
    names = list(columns)
    parts = ["["]
    for count, row in enumerate(rows):
        item = json.dumps({name: _json_value(row[name]) for name in names}, allow_nan=False)
        parts.append(("\n" if count == 0 else ",\n") + item)
        if len(parts) >= CHUNK_ROWS:
            yield "".join(parts)
            parts = []
    parts.append("\n]\n")
    yield "".join(parts)


_ENCODERS = {"csv": encode_csv, "json": encode_json}


# --- snapshots and streams ----------------------------------------------------------------


@contextmanager
def read_snapshot(engine: Engine, as_of: datetime | None = None) -> Iterator[Session]:
    """A session that reads one consistent snapshot of the database and holds no write lock.

    SQLite begins it deferred (:func:`app.db.reading`); PostgreSQL runs it REPEATABLE READ,
    read only, so every table of a bundle comes from the same moment. ``session.info[AS_OF]``
    is that moment (now, or the app's clock) for what depends on it: a participant's status.
    """
    with reading(engine).connect() as connection:
        if connection.dialect.name == "postgresql":
            connection.execution_options(
                isolation_level="REPEATABLE READ", postgresql_readonly=True
            )
        with Session(bind=connection, info={AS_OF: as_of or utcnow()}) as session:
            yield session


def iter_table(
    engine: Engine,
    table: str,
    file_format: str,
    design: StudyDesign,
    *,
    include_previews: bool = False,
    as_of: datetime | None = None,
) -> Iterator[str]:
    """Stream ``table`` as ``"csv"`` or ``"json"`` text chunks from one snapshot (the
    previews' rows too with ``include_previews``).

    The table name and format are checked at once (UnknownTable, ValueError), before the
    first chunk is asked for, so a route can answer 404 instead of failing mid-stream.
    """
    spec = _table(table, design)
    encoder = _ENCODERS.get(file_format)
    if encoder is None:
        raise ValueError(f"unknown format {file_format!r}; the formats are csv, json")
    names = [column.name for column in spec.columns(design)]

    def chunks() -> Iterator[str]:
        with read_snapshot(engine, as_of) as session:
            yield from encoder(names, spec.rows(session, design, include_previews))

    return chunks()


class _ZipSink:
    """A write-only file that hands out what was written since it was last drained."""

    def __init__(self) -> None:
        self._chunks: list[bytes] = []

    def write(self, data: bytes, /) -> int:
        self._chunks.append(bytes(data))
        return len(data)

    def flush(self) -> None:
        """Nothing is buffered here; zipfile calls it."""

    def close(self) -> None:
        """Nothing to release; part of the file protocol zipfile accepts for writing."""

    def drain(self) -> bytes:
        data = b"".join(self._chunks)
        self._chunks.clear()
        return data


def _counting(rows: Iterator[Row], counts: dict[str, int], table: str) -> Iterator[Row]:
    counts[table] = 0
    for row in rows:
        counts[table] += 1
        yield row


def iter_zip(
    engine: Engine,
    design: StudyDesign,
    *,
    include_previews: bool = False,
    as_of: datetime | None = None,
) -> Iterator[bytes]:
    """Stream a zip of every table as CSV and JSON, and ``codebook.md``, from one snapshot.

    The zip is written to a non-seekable sink (sizes follow each member in a data
    descriptor), so it is never held whole in memory. The codebook comes last, with the
    row count of every table.
    """
    sink = _ZipSink()
    counts: dict[str, int] = {}
    with (
        read_snapshot(engine, as_of) as session,
        zipfile.ZipFile(sink, "w", compression=zipfile.ZIP_DEFLATED) as bundle,
    ):
        for table, spec in tables_of(design).items():
            names = [column.name for column in spec.columns(design)]
            for file_format, encoder in _ENCODERS.items():
                rows = _counting(spec.rows(session, design, include_previews), counts, table)
                with bundle.open(f"{table}.{file_format}", "w") as member:
                    for chunk in encoder(names, rows):
                        member.write(chunk.encode("utf-8"))
                        yield sink.drain()
        codebook = codebook_markdown(design, counts, include_previews=include_previews)
        bundle.writestr("codebook.md", codebook)
    yield sink.drain()


def write_export(
    engine: Engine, design: StudyDesign, out_dir: Path, *, include_previews: bool = False
) -> list[Path]:
    """Write every table as CSV and JSON, ``codebook.md`` and ``export.zip`` into ``out_dir``.

    The files are what the routes serve, read from one snapshot and streamed to disk; the
    zip bundles the files just written. Returns the written paths.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    counts: dict[str, int] = {}
    with read_snapshot(engine) as session:
        for table, spec in tables_of(design).items():
            names = [column.name for column in spec.columns(design)]
            for file_format, encoder in _ENCODERS.items():
                path = out_dir / f"{table}.{file_format}"
                rows = _counting(spec.rows(session, design, include_previews), counts, table)
                with path.open("w", encoding="utf-8", newline="") as stream:
                    stream.writelines(encoder(names, rows))
                written.append(path)
    codebook = out_dir / "codebook.md"
    codebook.write_text(
        codebook_markdown(design, counts, include_previews=include_previews), encoding="utf-8"
    )
    written.append(codebook)
    bundle = out_dir / "export.zip"
    with zipfile.ZipFile(bundle, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for path in written:
            archive.write(path, arcname=path.name)
    return [*written, bundle]


# --- codebook -----------------------------------------------------------------------------

_PREVIEWS_LEFT_OUT = (
    "Previews (the experimenter's walks through the study from the dashboard) are left out "
    "of every table, their events too: the events' hash chain then skips their rows, so "
    "check the chain with teachlab verify on the database or on an export with previews."
)
_PREVIEWS_INCLUDED = (
    "Previews (the experimenter's walks through the study from the dashboard) are included: "
    "participants.preview is true for them; leave out their participant_id's to analyse "
    "the participants alone."
)


def _robot_design_section(design: StudyDesign) -> list[str]:
    """The configuration of a study of another robot than the pendulum (the arm)."""
    robot = design.robot_model
    outputs, s = robot.theta_shape
    bounds = ", ".join(
        f"{name} in [{lo:g}, {hi:g}]" for name, (lo, hi) in design.via_domain.bounds().items()
    )
    reach = (
        "" if design.via_domain.max_reach is None else f", |p| <= {design.via_domain.max_reach:g} m"
    )
    lines = [
        "## The study's configuration",
        "",
        f"- Robot: the {robot.name}. The submissions table has the {robot.name}'s columns "
        f"(marked ({robot.name})): {', '.join(f'{n}_i' for n in robot.coordinate_names)}, "
        "noise_r_i, theta_shape, theta_r_c and the domain's _min and _max; a study of the "
        "pendulum has q_i, qd_i, noise_i, theta_k and theta_d in their place.",
        f"- Groups: {', '.join(design.groups)}, balanced by permuted blocks of "
        f"{design.block_size}.",
        f"- Via points per trial: N = {design.points_per_trial}, in the domain {bounds}{reach}.",
        f"- Noise of the teacher's actions: eps ~ Normal(0, sigma^2 I) per output, sigma = "
        f"{design.sigma:g}.",
        f"- Inactivity timeout: {design.inactivity_timeout_minutes:g} minutes.",
        f"- Learner: ridge regression for each of the {outputs} output rows, Theta~ = U Phi^T "
        f"(Phi Phi^T + lambda I)^-1, s = {s} features; rollouts of the skill's duration at "
        f"dt = {robot.dt:g} s (RK4).",
        "",
        "| skill | Theta* (rows) | start | description |",
        "| --- | --- | --- | --- |",
    ]
    for name in design.skills:
        skill = design.skill(name)
        rows = "; ".join(", ".join(f"{v:.6g}" for v in row) for row in skill.theta_star_matrix)
        start = ", ".join(f"{v:g}" for v in skill.x0)
        lines.append(
            f"| {name} | [{rows}] | ({start}), {skill.duration:g} s | {skill.description} |"
        )
    return [*lines, *_phase_table(design), "", *_questionnaire_section(design)]


def _design_section(design: StudyDesign) -> list[str]:
    if design.robot != "pendulum":
        return _robot_design_section(design)
    lines = [
        "## The study's configuration",
        "",
        f"- Groups: {', '.join(design.groups)}, balanced by permuted blocks of "
        f"{design.block_size}.",
        f"- Via points per trial: N = {design.points_per_trial}, in the box q in [-pi, pi] rad, "
        f"qd in [-{design.v_max:g}, {design.v_max:g}] rad/s (V = {design.v_max:g}).",
        f"- Noise of the teacher's actions: eps ~ Normal(0, sigma = {design.sigma:g}).",
        f"- Inactivity timeout: {design.inactivity_timeout_minutes:g} minutes.",
        f"- Completion link: {design.outcome_template('completed') or 'none'}.",
        *(
            f"- Link when {outcome}: {link}."
            for outcome, link in (
                ("consent is declined", design.outcome_template("declined")),
                ("a return visit is too late", design.outcome_template("closed")),
            )
            if link is not None
        ),
        "- Learner: ridge regression theta~ = (Phi Phi^T + lambda I)^-1 Phi u on the features "
        "phi(x) = (sin q, qd); rollouts of 3 s from (pi/2, 0) at 10 kHz (RK4).",
        "",
        "| skill | theta* = (k, d) | description |",
        "| --- | --- | --- |",
    ]
    for name in design.skills:
        skill = design.skill(name)
        k, d = skill.theta_star
        lines.append(f"| {name} | ({k:.6g}, {d:.6g}) | {skill.description} |")
    return [*lines, *_phase_table(design), "", *_questionnaire_section(design)]


def _phase_table(design: StudyDesign) -> list[str]:
    """The phases: skill and guided groups; with a phase of several trials, or feedback
    other than the score, also its trials, demonstration and every group's feedback."""
    plain = not design.has_multi_trial_phase and all(
        set(phase.feedback.values()) <= {("score",)} and phase.demonstration == "states"
        for phase in design.phases
    )
    if plain:
        lines = ["", "| phase | skill | guided groups |", "| --- | --- | --- |"]
        for number, phase in enumerate(design.phases, start=1):
            guided = ", ".join(phase.score_groups) or "none"
            lines.append(f"| {number} | {phase.skill} | {guided} |")
        return lines
    lines = [
        "",
        "| phase | skill | trials | demonstration | guided groups | feedback |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for number, phase in enumerate(design.phases, start=1):
        guided = ", ".join(phase.score_groups) or "none"
        feedback = "; ".join(
            f"{group}: {', '.join(kinds)}" for group, kinds in phase.feedback.items()
        )
        lines.append(
            f"| {number} | {phase.skill} | {phase.trials} | {phase.demonstration} | {guided} "
            f"| {feedback or 'none'} |"
        )
    return lines


def _questionnaire_section(design: StudyDesign) -> list[str]:
    """Every questionnaire item with its text and coding (nothing for a study without)."""
    if not design.questionnaires:
        return []
    lines = ["## The questionnaires", ""]
    for questionnaire in design.questionnaires:
        place = (
            f"after phase {questionnaire.after_phase}"
            if questionnaire.after_phase is not None
            else ("before phase 1" if questionnaire.at == "start" else "after the last phase")
        )
        lines += [
            f"### {questionnaire.name}: {questionnaire.title} ({place})",
            "",
            "| item | kind | text | coding |",
            "| --- | --- | --- | --- |",
        ]
        for item in questionnaire.items:
            cells = (item.name, item.kind, item.text, _item_coding(item))
            lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
        lines.append("")
    return lines


def codebook_markdown(
    design: StudyDesign,
    row_counts: dict[str, int] | None = None,
    *,
    include_previews: bool = False,
) -> str:
    """``codebook.md``: the study's configuration and every column of every table.

    ``row_counts`` (table -> rows), when given, is stated under each table; the export's
    treatment of previews (``include_previews``) is said at the top.
    """
    lines = [
        "# teachlab export: codebook",
        "",
        "Each table comes as CSV (an empty cell is no value; booleans are true/false; JSON "
        "cells are compact JSON) and as JSON (an array of objects with the same keys, null "
        "for no value). Timestamps are UTC in ISO 8601. Units assume the pendulum's "
        "m = 1 kg, l = 1 m.",
        "",
        "In the CSV files a text cell that begins with =, +, -, @, a tab or a carriage "
        "return (a recruiter id, say) starts with an added apostrophe ('), so that a "
        "spreadsheet shows it instead of running it as a formula; drop that apostrophe to "
        "get the text back. Numbers are never changed, and the JSON files keep every text "
        "exactly as stored.",
        "",
        _PREVIEWS_INCLUDED if include_previews else _PREVIEWS_LEFT_OUT,
        "",
        *_design_section(design),
    ]
    for table, spec in tables_of(design).items():
        lines += [f"## {table}.csv, {table}.json", "", spec.description]
        if row_counts is not None and table in row_counts:
            lines.append(f"Rows in this export: {row_counts[table]}.")
        lines += ["", "| column | type | unit | meaning |", "| --- | --- | --- | --- |"]
        for column in spec.columns(design):
            cells = (column.name, column.type, column.unit, column.meaning)
            lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
        lines.append("")
    return "\n".join(lines)
