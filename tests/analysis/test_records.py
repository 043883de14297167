"""Reading an exported submissions CSV into the analysis's records."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.analysis import SubmissionRecord, SubmissionsFileError, read_submissions_csv

HEADER = "participant_id,group,phase,skill,abs_det_phibar,e_rmse,diverged\n"


def test_reads_the_needed_columns_and_ignores_the_rest(tmp_path: Path) -> None:
    path = tmp_path / "submissions.csv"
    path.write_text(HEADER + "7,target,1,S1,0.25,1.5,false\n8,control,2,S2,1,12.0,true\n")
    assert read_submissions_csv(path) == [
        SubmissionRecord("7", "target", 1, 0.25, 1.5, False),
        SubmissionRecord("8", "control", 2, 1.0, 12.0, True),
    ]


def test_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(SubmissionsFileError, match=r"nope\.csv: no such file"):
        read_submissions_csv(tmp_path / "nope.csv")


def test_missing_columns_are_listed(tmp_path: Path) -> None:
    path = tmp_path / "participants.csv"
    path.write_text("participant_id,group,created_at\n1,target,2026-01-01T00:00:00+00:00\n")
    with pytest.raises(
        SubmissionsFileError, match="missing column\\(s\\) phase, abs_det_phibar, e_rmse, diverged"
    ):
        read_submissions_csv(path)


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ("7,target,one,S1,0.25,1.5,false", "line 2: phase must be a whole number, got 'one'"),
        ("7,target,0,S1,0.25,1.5,false", "line 2: phase must be >= 1"),
        ("7,target,1,S1,nan,1.5,false", "line 2: abs_det_phibar must be a finite number"),
        ("7,target,1,S1,0.25,,false", "line 2: empty e_rmse"),
        ("7,target,1,S1,0.25,1.5,maybe", "line 2: diverged must be true or false"),
    ],
)
def test_bad_cells_are_named_with_their_line(tmp_path: Path, row: str, message: str) -> None:
    path = tmp_path / "submissions.csv"
    path.write_text(HEADER + row + "\n")
    with pytest.raises(SubmissionsFileError, match=message):
        read_submissions_csv(path)
