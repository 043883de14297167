"""Checking a study database, and taking a consistent copy of a live SQLite one.

:func:`verify_database` is what ``teachlab verify`` runs. It proves three things from the
database alone:

1. every submission recomputes: its noise is the participant's own stream
   (``default_rng([noise_seed, phase])``, or for a return visit or a later trial the stream
   :func:`app.services.trials.noise_entropy` names, of :func:`~app.services.trials.draw_noise`) and
   ``app.teaching.evaluate_demonstration`` of its stored points and noise gives the stored
   Phi, Phibar, |det Phibar|, score, theta~, E_RMSE, E_l2 and diverged flag;
2. the event log's SHA-256 chain is intact: each row's hash is
   sha256(prev_hash + canonical JSON of the row) and its prev_hash is the hash of the row
   before it, so an edited row fails the first test and a deleted one the second, at the
   row after the gap;
3. submissions and the log agree: every submission has its "submission" event (same id,
   same points) and every such event its submission, so a deleted submission or one whose
   points were changed shows even though the submission table carries no hash.

:func:`backup_sqlite` copies a SQLite database with SQLite's online backup API in one step:
the copy is one consistent snapshot even while participants keep submitting (in WAL mode
the reader neither blocks nor is restarted by writers).
"""

from __future__ import annotations

import math
import os
import sqlite3
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import Engine, select
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session

from app.models import Event, Participant, Submission
from app.services.events import GENESIS_HASH, recomputed_hash
from app.services.export import read_snapshot
from app.services.trials import draw_noise
from app.teaching import (
    ActionDemonstrationResult,
    DemonstrationResult,
    Domain,
    Skill,
    evaluate_actions,
    evaluate_demonstration,
    get_robot,
)

# Stored results come from the same deterministic computation; the tolerance only allows
# for the last bit a different CPU or numba build may round differently.
RELATIVE_TOLERANCE = 1e-9
ABSOLUTE_TOLERANCE = 1e-12
BATCH_ROWS = 1000  # rows fetched at a time, so a large study is checked in bounded memory


class IntegrityError(Exception):
    """A database that cannot be checked or copied (wrong backend, missing file)."""


@dataclass(frozen=True)
class Finding:
    """One problem: the table, the row's id and what is wrong with it."""

    table: str
    row_id: int
    problem: str

    def __str__(self) -> str:
        return f"{self.table} {self.row_id}: {self.problem}"


@dataclass(frozen=True)
class IntegrityReport:
    """What :func:`verify_database` checked and found.

    Attributes
    ----------
    submissions : int
        Submissions recomputed.
    events : int
        Event rows whose hash was checked.
    chain_head : str
        The hash of the last event (64 zeros for an empty log); note it to detect later
        that rows were cut off the end, which no chain can show by itself.
    findings : tuple of Finding
        Empty when the database is intact.
    """

    submissions: int
    events: int
    chain_head: str
    findings: tuple[Finding, ...]

    @property
    def intact(self) -> bool:
        return not self.findings


# --- submissions ------------------------------------------------------------------------


def _close(stored: float, recomputed: float) -> bool:
    return math.isclose(stored, recomputed, rel_tol=RELATIVE_TOLERANCE, abs_tol=ABSOLUTE_TOLERANCE)


def _all_close(stored: Any, recomputed: Any) -> bool:
    """Nested lists of numbers, compared element by element (a shape change is a mismatch)."""
    if isinstance(recomputed, list):
        return (
            isinstance(stored, list)
            and len(stored) == len(recomputed)
            and all(_all_close(a, b) for a, b in zip(stored, recomputed, strict=True))
        )
    return isinstance(stored, int | float) and _close(float(stored), float(recomputed))


def _taught_skill(submission: Submission) -> Skill:
    """The skill as the submission stored it (a study file may define its own skills)."""
    target = submission.target
    return Skill(
        name=submission.skill,
        theta_star=tuple(float(value) for row in target["theta_star"] for value in row),
        x0=tuple(target["x0"]),
        duration=float(target["duration"]),
        robot=submission.robot,
    )


def _stored_domain(submission: Submission) -> Domain:
    robot = get_robot(submission.robot)
    names = robot.coordinate_names
    return Domain(
        names=names,
        low=tuple(float(submission.domain[name][0]) for name in names),
        high=tuple(float(submission.domain[name][1]) for name in names),
        max_reach=robot.domain().max_reach,
    )


def _submission_problems(submission: Submission, noise_seed: int) -> Iterator[str]:
    try:
        skill = _taught_skill(submission)
        domain = _stored_domain(submission)
    except (KeyError, TypeError, ValueError) as exc:
        yield f"its skill {submission.skill!r} or domain cannot be read: {exc}"
        return
    points = [[float(value) for value in point] for point in submission.points]
    pendulum = skill.robot == "pendulum"
    result: DemonstrationResult | ActionDemonstrationResult
    try:
        if submission.demonstration == "actions":
            result = _recomputed_actions(submission, skill, points, domain)
        else:
            expected_noise = draw_noise(
                noise_seed,
                submission.phase,
                skill,
                points,
                submission.sigma,
                submission.session,
                submission.trial,
            )
            result = evaluate_demonstration(
                skill,
                points,
                np.asarray(submission.noise, dtype=float),
                v_max=submission.v_max,
                lam=submission.lam,
                domain=None if pendulum else domain,
            )
    except ValueError as exc:
        yield f"cannot be recomputed: {exc}"
        return
    if isinstance(result, DemonstrationResult) and not _all_close(
        submission.noise, expected_noise
    ):
        yield (
            f"noise {submission.noise} is not the participant's draw for phase "
            f"{submission.phase}{_trial_text(submission.trial)} ({expected_noise})"
        )
    theta_rows = np.reshape(result.theta, (-1, len(result.phi))).tolist()
    recomputed: dict[str, Any] = {
        "phi": result.phi,
        "phibar": result.phibar,
        "abs_det_phibar": result.abs_det_phibar,
        "theta": theta_rows,
        "e_rmse": result.e_rmse,
        "e_l2": result.e_l2,
    }
    if isinstance(result, DemonstrationResult):
        recomputed["score"] = result.score
    else:
        recomputed |= {
            "optimal_actions": result.optimal_actions,
            "action_error": result.action_error,
        }
    if pendulum:
        recomputed |= {"theta_k": result.theta[0], "theta_d": result.theta[1]}
    for name, value in recomputed.items():
        stored = getattr(submission, name)
        if not _all_close(stored, value):
            yield f"{name} is {stored} but recomputes to {value}"
    if submission.diverged != result.diverged:
        yield f"diverged is {submission.diverged} but recomputes to {result.diverged}"


def _recomputed_actions(
    submission: Submission, skill: Skill, given_states: list[list[float]], domain: Domain
) -> ActionDemonstrationResult:
    """An actions submission taught again: its stored given states and actions, bound and
    domain through :func:`evaluate_actions` (no random draw: nothing else is needed)."""
    if submission.actions is None or submission.action_bound is None:
        raise ValueError("an actions submission without its actions or their bound")
    return evaluate_actions(
        skill,
        given_states,
        submission.actions,
        bound=submission.action_bound,
        domain=domain,
        lam=submission.lam,
    )


def _trial_text(trial: int | None) -> str:
    """`` trial k`` for a later trial of a phase; nothing for trial 1 (the paper's words)."""
    return "" if trial in (None, 1) else f" trial {trial}"


# --- the event chain ----------------------------------------------------------------------


@dataclass(frozen=True)
class _LoggedSubmission:
    event_id: int
    participant_id: int | None
    phase: int | None
    trial: int  # 1 where the payload names none (a phase of one trial)
    points: Any
    actions: Any  # an actions trial's (its points are the study's given states)


def _chain_problems(
    session: Session, logged: dict[int, _LoggedSubmission]
) -> tuple[int, str, list[Finding]]:
    """Walk the log in id order: (rows, last hash, findings); fills ``logged`` on the way."""
    findings: list[Finding] = []
    previous_hash, previous_id, count = GENESIS_HASH, None, 0
    rows = session.scalars(select(Event).order_by(Event.id).execution_options(yield_per=BATCH_ROWS))
    for event in rows:
        count += 1
        if event.hash != recomputed_hash(event):
            findings.append(Finding("event", event.id, "its content does not match its hash"))
        if event.prev_hash != previous_hash:
            after = "the start of the log" if previous_id is None else f"event {previous_id}"
            findings.append(
                Finding(
                    "event",
                    event.id,
                    f"its prev_hash is not the hash of {after}: a row between them was "
                    "deleted, or the row before it was rewritten",
                )
            )
        previous_hash, previous_id = event.hash, event.id
        payload = event.payload if isinstance(event.payload, dict) else {}
        submission_id = payload.get("submission_id")
        if event.kind == "submission" and isinstance(submission_id, int):
            logged[submission_id] = _LoggedSubmission(
                event.id,
                event.participant_id,
                event.phase,
                payload.get("trial", 1),
                payload.get("points"),
                payload.get("actions"),
            )
    return count, previous_hash, findings


def _log_agreement(submission: Submission, entry: _LoggedSubmission | None) -> str | None:
    if entry is None:
        return "no 'submission' event in the log refers to it"
    logged_as = (entry.participant_id, entry.phase, entry.trial)
    if logged_as != (submission.participant_id, submission.phase, submission.trial):
        return (
            f"event {entry.event_id} logs it for participant {entry.participant_id}, "
            f"phase {entry.phase}{_trial_text(entry.trial)}"
        )
    if submission.demonstration == "actions":
        if not _all_close(submission.actions, entry.actions):
            return f"actions {submission.actions} differ from the logged {entry.actions}"
    elif not _all_close(submission.points, entry.points):
        return f"points {submission.points} differ from the logged {entry.points}"
    return None


def verify_database(engine: Engine) -> IntegrityReport:
    """Recompute every submission and check the event chain, from one snapshot."""
    findings: list[Finding] = []
    logged: dict[int, _LoggedSubmission] = {}
    with read_snapshot(engine) as session:
        n_events, head, chain_findings = _chain_problems(session, logged)
        rows = session.execute(
            select(Submission, Participant.noise_seed)
            .join(Participant, Submission.participant_id == Participant.id)
            .order_by(Submission.id)
            .execution_options(yield_per=BATCH_ROWS)
        )
        n_submissions = 0
        for submission, noise_seed in rows:
            n_submissions += 1
            problems = list(_submission_problems(submission, noise_seed))
            disagreement = _log_agreement(submission, logged.pop(submission.id, None))
            if disagreement is not None:
                problems.append(disagreement)
            findings.extend(Finding("submission", submission.id, p) for p in problems)
    findings.extend(chain_findings)
    findings.extend(
        Finding("event", entry.event_id, f"logs submission {submission_id}, which is missing")
        for submission_id, entry in sorted(logged.items())
    )
    return IntegrityReport(n_submissions, n_events, head, tuple(findings))


# --- backup -----------------------------------------------------------------------------


def sqlite_database_path(database_url: str) -> Path:
    """The file of an existing SQLite database at ``database_url``.

    Raises
    ------
    IntegrityError
        For another backend, an in-memory database or a file that does not exist (opening
        one would silently create an empty database).
    """
    url = make_url(database_url)
    if url.get_backend_name() != "sqlite":
        raise IntegrityError(
            f"{url.render_as_string(hide_password=True)} is not a SQLite database; "
            "back up PostgreSQL with pg_dump"
        )
    if not url.database or url.database == ":memory:":
        raise IntegrityError(f"{database_url} is an in-memory database: there is no file")
    path = Path(url.database)
    if not path.is_file():
        raise IntegrityError(f"there is no database at {path}")
    return path


@dataclass(frozen=True)
class BackupResult:
    source: Path
    copy: Path
    pages: int


def backup_sqlite(database_url: str, out: Path) -> BackupResult:
    """Copy the live SQLite database at ``database_url`` to ``out``, consistently.

    The copy is written beside ``out`` under a temporary name, checked with
    ``PRAGMA integrity_check`` and only then renamed to ``out``, so ``out`` is never a
    half-written file.

    Raises
    ------
    IntegrityError
        See :func:`sqlite_database_path`; also when the copy fails its integrity check.
    OSError
        When ``out`` cannot be written.
    """
    source_path = sqlite_database_path(database_url)
    if out.resolve() == source_path.resolve():
        raise IntegrityError(f"the backup {out} would overwrite the database itself")
    partial = out.with_name(f".{out.name}.partial")
    partial.unlink(missing_ok=True)
    source = sqlite3.connect(f"file:{source_path}?mode=ro", uri=True)
    try:
        copy = sqlite3.connect(partial)
        try:
            # pages=-1: all pages in one step under one read transaction, one snapshot.
            source.backup(copy, pages=-1)
            check = copy.execute("PRAGMA integrity_check").fetchone()[0]
            pages = copy.execute("PRAGMA page_count").fetchone()[0]
        finally:
            copy.close()
    except sqlite3.Error as exc:
        partial.unlink(missing_ok=True)
        raise IntegrityError(f"cannot back up {source_path}: {exc}") from None
    finally:
        source.close()
    if check != "ok":
        partial.unlink(missing_ok=True)
        raise IntegrityError(f"the copy of {source_path} fails its integrity check: {check}")
    os.replace(partial, out)
    return BackupResult(source_path, out, pages)
