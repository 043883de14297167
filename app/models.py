"""The study's tables (SQLAlchemy 2, typed).

Everything needed to recompute a result lives in the database: a submission keeps the
raw points, the noise draws and the constants (sigma, v_max, lambda) next to what was
computed from them. Events are append-only and hash-chained (``prev_hash``, ``hash``), so
an edited or deleted row breaks the chain. Timestamps are timezone-aware UTC.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    CheckConstraint,
    Float,
    ForeignKey,
    Integer,
    String,
    UniqueConstraint,
    false,
)
from sqlalchemy.orm import Mapped, mapped_column, relationship

from app.db import Base, utcnow

SHA256_HEX_LENGTH = 64


class Participant(Base):
    """A person taking part; found again by the SHA-256 of their token, never the token."""

    __tablename__ = "participant"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    token_hash: Mapped[str] = mapped_column(String(SHA256_HEX_LENGTH), unique=True)
    external_id: Mapped[str | None] = mapped_column(String(128), unique=True)
    # SHA-256 of the random key the browser made for its consent: a repeat of the consent
    # request whose answer was lost finds this participant again instead of a second one.
    enrolment_key_hash: Mapped[str | None] = mapped_column(String(SHA256_HEX_LENGTH), unique=True)
    # The recruiter's other query parameters (e.g. Prolific's STUDY_ID and SESSION_ID).
    recruiter_params: Mapped[dict[str, str]] = mapped_column(JSON, default=dict)
    group: Mapped[str] = mapped_column(String(32))
    assigned_at: Mapped[datetime]
    noise_seed: Mapped[int] = mapped_column(BigInteger)
    current_phase: Mapped[int] = mapped_column(Integer, default=1)
    # The trial of the current phase the participant is on (1 in a phase of one trial). No
    # CHECK as current_phase has: SQLite adds one only by rebuilding participant, which would
    # cascade-delete every row that refers to it; only advance() writes it.
    current_trial: Mapped[int] = mapped_column(Integer, default=1, server_default="1")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    consented_at: Mapped[datetime]
    # Indexed: every enrolment looks for the slots of participants silent since a cutoff,
    # and the dashboard sorts by it; neither should read the whole table.
    last_seen_at: Mapped[datetime] = mapped_column(index=True)
    completed_at: Mapped[datetime | None]
    completion_code: Mapped[str | None] = mapped_column(String(32))
    # A walk through the study the experimenter started from the dashboard ("preview as
    # <group>"): it holds no place in the group balance and counts in no result.
    is_preview: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())

    submissions: Mapped[list[Submission]] = relationship(
        back_populates="participant", order_by=lambda: (Submission.phase, Submission.trial)
    )

    __table_args__ = (CheckConstraint("current_phase >= 1", name="current_phase_positive"),)


class AssignmentSlot(Base):
    """A place in the permuted-block sequence of groups.

    Slot n belongs to block n // block_size. A holder who goes inactive without finishing
    is removed (``participant_id`` back to NULL, ``released_at`` set) and the next arrival
    takes the lowest free slot, so the groups stay balanced among those who finish.
    """

    __tablename__ = "assignment_slot"

    slot: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=False)
    block: Mapped[int] = mapped_column(Integer)
    group: Mapped[str] = mapped_column(String(32))
    participant_id: Mapped[int | None] = mapped_column(
        ForeignKey("participant.id", ondelete="SET NULL"), unique=True
    )
    assigned_at: Mapped[datetime]
    released_at: Mapped[datetime | None]


class Submission(Base):
    """The one set of via points a participant submitted in a trial, and what it taught."""

    __tablename__ = "submission"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), index=True
    )
    phase: Mapped[int] = mapped_column(Integer)
    # The trial of the phase, 1-based (1 in a phase of one trial): its noise stream depends on it.
    trial: Mapped[int] = mapped_column(Integer, default=1, server_default="1")
    # The visit it was made in (1 in a study of one sitting): its noise stream depends on it.
    session: Mapped[int] = mapped_column(Integer, default=1, server_default="1")
    skill: Mapped[str] = mapped_column(String(64))
    # The skill as taught, so that a skill the study file defined recomputes from the
    # database alone: {"theta_star": rows, "x0": start state, "duration": seconds}.
    target: Mapped[dict[str, Any]] = mapped_column(JSON)
    # The learner robot taught: "pendulum" (every row before the arm) or "arm".
    robot: Mapped[str] = mapped_column(String(32), default="pendulum", server_default="pendulum")
    guided: Mapped[bool] = mapped_column(Boolean)
    # Every kind of feedback the trial gave the participant, in FEEDBACK_KINDS' order
    # ("score", "optimal_action", "replay"; [] for none), as the server enforced it then.
    # Null for a submission stored before it was recorded.
    feedback: Mapped[list[str] | None] = mapped_column(JSON)
    # What the trial asked for: "states" (via points the participant chose; every row
    # before actions) or "actions" (set at the study's given states).
    demonstration: Mapped[str] = mapped_column(
        String(16), default="states", server_default="states"
    )
    # The states the learner was taught at, each its coordinates in the robot's order:
    # [[q, qd], ...] in rad and rad/s for the pendulum, [[px, py, pxd, pyd], ...] in m and
    # m/s for the arm. As submitted in a states trial; the study's given states in an
    # actions trial.
    points: Mapped[list[list[float]]] = mapped_column(JSON)
    # The noise eps_i added to the teacher's actions: one number per point for the
    # pendulum, one row of outputs per point for the arm ([[eps_x, eps_y], ...]). Typed as
    # a list of either: SQLAlchemy 2.0.30, our floor, cannot map a union of generics.
    # Null in an actions trial: the participant's actions are taught as set.
    noise: Mapped[list[Any] | None] = mapped_column(JSON)
    # An actions trial's actions as set, one row per given state ([[u], ...] for the
    # pendulum, [[fx, fy], ...] for the arm), their bound (u_max or F_max), the skill's own
    # Theta* phi(x_i) there, and the action error (SPEC section 7); null in a states trial.
    actions: Mapped[list[list[float]] | None] = mapped_column(JSON)
    action_bound: Mapped[float | None] = mapped_column(Float)
    optimal_actions: Mapped[list[list[float]] | None] = mapped_column(JSON)
    action_error: Mapped[float | None] = mapped_column(Float)
    sigma: Mapped[float] = mapped_column(Float)
    v_max: Mapped[float] = mapped_column(Float)
    # Where the points were taken: every coordinate's [min, max] (Phibar and the index
    # depend on it), e.g. {"q": [-pi, pi], "qd": [-5, 5]}.
    domain: Mapped[dict[str, list[float]]] = mapped_column(JSON)
    lam: Mapped[float] = mapped_column(Float)
    # Phi and Phibar in the paper's layout, s x N.
    phi: Mapped[list[list[float]]] = mapped_column(JSON)
    phibar: Mapped[list[list[float]]] = mapped_column(JSON)
    # sqrt(det G), G = (s/N) Phibar Phibar^T: |det Phibar| for N = s, the raw volume the
    # index is made of (stored beside it).
    abs_det_phibar: Mapped[float] = mapped_column(Float)
    # The index: 100 |det Phibar| for the pendulum, 100 (det G / det G*)^(1/s) for another
    # robot (SPEC section 6); null in an actions trial, where the study chose the states and
    # no score rates them.
    score: Mapped[float | None] = mapped_column(Float)
    # Theta~ row by row, shape (outputs, s): [[k, d]] for the pendulum, 2 x 5 for the arm.
    theta: Mapped[list[list[float]]] = mapped_column(JSON)
    # The pendulum's theta~ = (k, d) as columns of their own; null for another robot.
    theta_k: Mapped[float | None] = mapped_column(Float)
    theta_d: Mapped[float | None] = mapped_column(Float)
    e_rmse: Mapped[float] = mapped_column(Float)
    e_l2: Mapped[float] = mapped_column(Float)
    diverged: Mapped[bool] = mapped_column(Boolean)
    shown_at: Mapped[datetime | None]
    first_move_at: Mapped[datetime | None]
    submitted_at: Mapped[datetime]
    seconds_from_display: Mapped[float | None] = mapped_column(Float)
    seconds_from_first_move: Mapped[float | None] = mapped_column(Float)
    # A trial with the replay feedback: when the participant went on from the replay of the
    # learnt movement, and the seconds from the submission to then (the time spent on the
    # feedback). Null until then, and in every trial without it.
    feedback_continued_at: Mapped[datetime | None]
    feedback_seconds: Mapped[float | None] = mapped_column(Float)

    participant: Mapped[Participant] = relationship(back_populates="submissions")

    __table_args__ = (UniqueConstraint("participant_id", "phase", "trial"),)


class Draft(Base):
    """The sliders' latest values in the participant's current trial, for resuming.

    One row per participant: it holds the (phase, trial) it was saved in and counts only
    while that is the participant's current trial (a new trial starts from no draft).
    """

    __tablename__ = "draft"

    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), primary_key=True
    )
    phase: Mapped[int] = mapped_column(Integer)
    trial: Mapped[int] = mapped_column(Integer, default=1, server_default="1")
    points: Mapped[list[list[float]]] = mapped_column(JSON)
    # In an actions trial the actions set so far, one entry per given state (a row of the
    # robot's outputs, or null where none is set yet); points is then []. Null otherwise.
    actions: Mapped[list[list[float] | None] | None] = mapped_column(JSON)
    updated_at: Mapped[datetime]


class OptimalActionReveal(Base):
    """The optimal action shown to a participant at one given state of an actions trial,
    with the action they confirmed there before it appeared (which then cannot change)."""

    __tablename__ = "optimal_action_reveal"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), index=True
    )
    phase: Mapped[int] = mapped_column(Integer)
    # The visit it was made in (1 in a study of one sitting).
    session: Mapped[int] = mapped_column(Integer, default=1, server_default="1")
    trial: Mapped[int] = mapped_column(Integer)
    # 0-based index of the given state in the phase's given_states.
    index: Mapped[int] = mapped_column(Integer)
    # One row of the robot's outputs each: [u] for the pendulum, [fx, fy] for the arm.
    action: Mapped[list[float]] = mapped_column(JSON)
    optimal: Mapped[list[float]] = mapped_column(JSON)
    revealed_at: Mapped[datetime]

    __table_args__ = (UniqueConstraint("participant_id", "phase", "trial", "index"),)


class Event(Base):
    """An append-only log row; ``hash`` = sha256(prev_hash + canonical JSON of the row)."""

    __tablename__ = "event"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    participant_id: Mapped[int | None] = mapped_column(
        ForeignKey("participant.id", ondelete="RESTRICT"), index=True
    )
    kind: Mapped[str] = mapped_column(String(32), index=True)
    phase: Mapped[int | None] = mapped_column(Integer)
    payload: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    created_at: Mapped[datetime]
    prev_hash: Mapped[str] = mapped_column(String(SHA256_HEX_LENGTH))
    hash: Mapped[str] = mapped_column(String(SHA256_HEX_LENGTH), unique=True)


class AdminSessionEnd(Base):
    """An experimenter's session that was signed out before its cookie expired.

    Keyed by the SHA-256 of the session id; kept until the cookie would have expired.
    """

    __tablename__ = "admin_session_end"

    session_id_hash: Mapped[str] = mapped_column(String(SHA256_HEX_LENGTH), primary_key=True)
    ended_at: Mapped[datetime]
    expires_at: Mapped[datetime] = mapped_column(index=True)


class QuestionnaireResponse(Base):
    """A participant's submitted answers to one questionnaire; never changed afterwards.

    ``answers`` maps each answered item's name to its value as validated (a string, a list
    of strings, an integer or a number); an optional item left out has no key.
    """

    __tablename__ = "questionnaire_response"

    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), primary_key=True
    )
    questionnaire: Mapped[str] = mapped_column(String(48), primary_key=True)
    answers: Mapped[dict[str, Any]] = mapped_column(JSON)
    submitted_at: Mapped[datetime]


class QuestionnaireDraft(Base):
    """The answers given so far to the questionnaire a participant is on, for resuming."""

    __tablename__ = "questionnaire_draft"

    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), primary_key=True
    )
    questionnaire: Mapped[str] = mapped_column(String(48), primary_key=True)
    answers: Mapped[dict[str, Any]] = mapped_column(JSON)
    updated_at: Mapped[datetime]


class ReturnVisit(Base):
    """A participant's visit after their first: when it opens and closes, and their return.

    Made when the previous session ends. ``return_key`` is the key of the participant's
    return link (``/return/<key>``); the dashboard shows it so that the experimenter can
    send it, so it is kept as it is, like a token the participant has yet to receive. It
    signs in only this participant, and only until they complete the study or are closed.
    ``late`` and ``closed_at`` record a return after ``closes_at`` and what the study's
    rule made of it.
    """

    __tablename__ = "return_visit"

    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), primary_key=True
    )
    session: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=False)
    return_key: Mapped[str] = mapped_column(String(64), unique=True)
    opens_at: Mapped[datetime]
    closes_at: Mapped[datetime]
    returned_at: Mapped[datetime | None]
    late: Mapped[bool | None] = mapped_column(Boolean)
    closed_at: Mapped[datetime | None]


class RetiredToken(Base):
    """A participant token that a newer one replaced (the SHA-256, as the participant's).

    A return link opened in another browser gives the participant a new token there; the
    browser that held the old one is no longer signed in, but it is still the browser of
    someone in the study. Kept so that its pages can say the study continues elsewhere, and
    its consent page cannot enrol the same person a second time.
    """

    __tablename__ = "retired_token"

    token_hash: Mapped[str] = mapped_column(String(SHA256_HEX_LENGTH), primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), index=True
    )
    retired_at: Mapped[datetime]
