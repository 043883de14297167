"""An --out that cannot be a folder is reported in one line with exit status 1.

Every command that writes files (study, analyse, export, pilot) goes through the same
writer; a researcher who points --out at an existing file gets a message, not a traceback.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from app.cli import main

ANALYSIS_CSV = """participant_id,group,phase,abs_det_phibar,e_rmse,diverged
1,target,1,0.2,1.0,False
"""


@pytest.fixture
def a_file(tmp_path: Path) -> Path:
    path = tmp_path / "not-a-folder"
    path.write_text("already here\n")
    return path


def _one_line_error(capsys: pytest.CaptureFixture[str], command: str) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"teachlab {command}: error: cannot write to ")
    return lines[0]


def test_study_refuses_an_out_that_is_a_file(
    a_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status = main(
        [
            "study",
            "--trials",
            "1",
            "--skills",
            "S1",
            "--sigmas",
            "0.1",
            "--no-progress",
            "--out",
            str(a_file),
        ]
    )
    assert status == 1
    assert str(a_file) in _one_line_error(capsys, "study")
    assert a_file.read_text() == "already here\n"  # nothing overwritten


def test_analyse_refuses_an_out_that_is_a_file(
    a_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    csv = tmp_path / "submissions.csv"
    csv.write_text(ANALYSIS_CSV)
    status = main(["analyse", "--csv", str(csv), "--out", str(a_file)])
    assert status == 1
    assert str(a_file) in _one_line_error(capsys, "analyse")
    assert a_file.read_text() == "already here\n"
