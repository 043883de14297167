"""The table the analysis works on: one record per participant and phase.

The analysis needs only a few columns of the exported ``submissions`` table, so it reads
them from any source (the live database through ``app.services.export`` or an exported CSV
read here) into plain records, without importing the web stack or the database.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

#: The two measures of every demonstration the analysis compares, with their report labels.
MEASURES: dict[str, str] = {"abs_det_phibar": "|det Phibar|", "e_rmse": "E_RMSE"}
#: Every measure a comparison may name (app/comparison_design.py), in the report's order.
MEASURE_LABELS: dict[str, str] = {
    **MEASURES,
    "e_l2": "E_l2",
    "action_error": "action error",
}

#: The columns of an exported ``submissions`` CSV that the analysis reads when they are there
#: (a table of an older export has none of them).
OPTIONAL_COLUMNS: tuple[str, ...] = ("trial", "e_l2", "action_error")
#: The columns of an exported ``submissions`` CSV that the analysis reads.
REQUIRED_COLUMNS: tuple[str, ...] = (
    "participant_id",
    "group",
    "phase",
    "abs_det_phibar",
    "e_rmse",
    "diverged",
)

_TRUE = {"true", "1", "yes"}
_FALSE = {"false", "0", "no"}


class SubmissionsFileError(ValueError):
    """A submissions file that cannot be analysed; the message names the file and the fault."""


@dataclass(frozen=True)
class SubmissionRecord:
    """One participant's submission in one phase, as far as the analysis needs it.

    Parameters
    ----------
    participant_id : str
        Identifier of the participant; any string that is unique per participant.
    group : str
        The participant's group, ``"target"`` or ``"control"`` in the default study.
    phase : int
        Phase number, 1-based, in the order of the study design.
    abs_det_phibar : float
        The teaching quality index ``|det Phibar|`` of the demonstration, in [0, 1].
    e_rmse : float
        The learner's reproduction error ``E_RMSE`` (eq. rmse).
    diverged : bool
        Whether the learnt rollout left the divergence bound.
    trial : int
        Trial number within the phase, 1-based.
    e_l2 : float or None
        The learner's parameter error ``E_l2`` (eq. l2norm); None where the source lacks it.
    action_error : float or None
        The action error of an actions trial (SPEC section 7); None for a states trial.
    """

    participant_id: str
    group: str
    phase: int
    abs_det_phibar: float
    e_rmse: float
    diverged: bool
    trial: int = 1
    e_l2: float | None = None
    action_error: float | None = None

    def measure(self, name: str) -> float | None:
        """The value of the measure ``name`` (a key of :data:`MEASURE_LABELS`), if recorded."""
        value: float | None = getattr(self, name)
        return value


def read_submissions_csv(path: Path) -> list[SubmissionRecord]:
    """Read an exported ``submissions`` CSV (extra columns are ignored).

    Raises
    ------
    SubmissionsFileError
        When the file is missing or unreadable, lacks a required column, or a cell does not
        parse; the message names the file and, for a bad cell, its line and column.
    """
    try:
        with path.open(newline="", encoding="utf-8") as stream:
            return list(_parse(stream, str(path)))
    except FileNotFoundError:
        raise SubmissionsFileError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise SubmissionsFileError(f"{path}: is a directory, not a CSV file") from None
    except UnicodeDecodeError:
        raise SubmissionsFileError(f"{path}: not a UTF-8 text file") from None


def parse_submissions_csv(stream: TextIO, name: str = "<stream>") -> list[SubmissionRecord]:
    """Like :func:`read_submissions_csv`, from an open text stream called ``name`` in errors."""
    return list(_parse(stream, name))


def _parse(stream: TextIO, name: str) -> Iterator[SubmissionRecord]:
    reader = csv.DictReader(stream)
    header = reader.fieldnames or []
    missing = [column for column in REQUIRED_COLUMNS if column not in header]
    if missing:
        raise SubmissionsFileError(
            f"{name}: not a submissions table, missing column(s) {', '.join(missing)}"
        )
    for row in reader:
        line = reader.line_num
        yield SubmissionRecord(
            participant_id=_cell(row, "participant_id", name, line),
            group=_cell(row, "group", name, line),
            phase=_phase(row, name, line),
            abs_det_phibar=_finite(row, "abs_det_phibar", name, line),
            e_rmse=_finite(row, "e_rmse", name, line),
            diverged=_flag(row, name, line),
            trial=_whole(row, "trial", name, line) if row.get("trial") else 1,
            e_l2=_finite(row, "e_l2", name, line) if row.get("e_l2") else None,
            action_error=(
                _finite(row, "action_error", name, line) if row.get("action_error") else None
            ),
        )


def _cell(row: dict[str, str | None], column: str, name: str, line: int) -> str:
    value = row.get(column)
    if value is None or not value.strip():
        raise SubmissionsFileError(f"{name}, line {line}: empty {column}")
    return value.strip()


def _phase(row: dict[str, str | None], name: str, line: int) -> int:
    return _whole(row, "phase", name, line)


def _whole(row: dict[str, str | None], column: str, name: str, line: int) -> int:
    text = _cell(row, column, name, line)
    try:
        number = int(text)
    except ValueError:
        raise SubmissionsFileError(
            f"{name}, line {line}: {column} must be a whole number, got {text!r}"
        ) from None
    if number < 1:
        raise SubmissionsFileError(f"{name}, line {line}: {column} must be >= 1, got {number}")
    return number


def _finite(row: dict[str, str | None], column: str, name: str, line: int) -> float:
    text = _cell(row, column, name, line)
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise SubmissionsFileError(
            f"{name}, line {line}: {column} must be a finite number, got {text!r}"
        )
    return value


def _flag(row: dict[str, str | None], name: str, line: int) -> bool:
    text = _cell(row, "diverged", name, line).lower()
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    raise SubmissionsFileError(f"{name}, line {line}: diverged must be true or false, got {text!r}")


#: A trial of the study: its phase and its number within the phase.
TrialKey = tuple[int, int]


def records_by_participant(
    records: Iterable[SubmissionRecord],
) -> dict[str, dict[TrialKey, SubmissionRecord]]:
    """Index records by participant and trial, ``(phase, trial)``.

    Raises
    ------
    ValueError
        When a participant has two records for one trial or appears in two groups.
    """
    table: dict[str, dict[TrialKey, SubmissionRecord]] = {}
    for record in records:
        trials = table.setdefault(record.participant_id, {})
        key = (record.phase, record.trial)
        if key in trials:
            trial = f" trial {record.trial}" if record.trial != 1 else ""
            where = f"phase {record.phase}{trial}"
            raise ValueError(f"participant {record.participant_id} has two submissions for {where}")
        other = next(iter(trials.values()), None)
        if other is not None and other.group != record.group:
            raise ValueError(
                f"participant {record.participant_id} appears in groups {other.group!r} "
                f"and {record.group!r}"
            )
        trials[key] = record
    return table
