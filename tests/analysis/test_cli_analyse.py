"""``teachlab analyse`` on an exported CSV: the report, and one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.analysis import REQUIRED_COLUMNS
from app.cli import main

HEADER = ",".join(REQUIRED_COLUMNS) + "\n"


def _study_csv(path: Path) -> Path:
    """16 + 16 participants over six phases; the target group gains 0.4 in P3."""
    rng = np.random.default_rng(3)
    lines = [HEADER]
    for group, gain in (("target", 0.4), ("control", 0.0)):
        for i in range(16):
            for phase in range(1, 7):
                det = 0.3 + (gain if phase == 3 else 0.0) + rng.normal(0, 0.1)
                lines.append(f"{group}{i},{group},{phase},{det},{rng.gamma(2, 0.5)},false\n")
    path.write_text("".join(lines))
    return path


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("teachlab analyse: error: ")
    return err


def test_analyse_writes_the_report_of_a_csv(tmp_path: Path, capsys) -> None:
    source = _study_csv(tmp_path / "submissions.csv")
    assert main(["analyse", "--csv", str(source), "--out", str(tmp_path / "report")]) == 0
    printed = capsys.readouterr().out.split()
    names = {"report.md", "report.html", "analysis.json", "comparisons.png"}
    assert {Path(p).name for p in printed} == names
    data = json.loads((tmp_path / "report" / "analysis.json").read_text())
    assert data["n_participants"] == {"target": 16, "control": 16}
    guidance = data["comparisons"][0]
    assert guidance["label"] == "guidance: P1 -> P3 (S1)"
    assert guidance["test"]["df"] == 30 and guidance["test"]["p"] < 0.01


def test_missing_csv_is_one_line(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "none.csv"
    assert main(["analyse", "--csv", str(missing), "--out", str(tmp_path)]) == 1
    assert f"{missing}: no such file" in _one_error_line(capsys)


def test_csv_without_the_needed_columns_is_one_line(tmp_path: Path, capsys) -> None:
    path = tmp_path / "events.csv"
    path.write_text("event_id,participant_id,kind\n1,1,consent\n")
    assert main(["analyse", "--csv", str(path), "--out", str(tmp_path)]) == 1
    assert "missing column(s) group, phase, abs_det_phibar" in _one_error_line(capsys)


def test_empty_study_is_one_line(tmp_path: Path, capsys) -> None:
    path = tmp_path / "submissions.csv"
    path.write_text(HEADER)
    assert main(["analyse", "--csv", str(path), "--out", str(tmp_path / "out")]) == 1
    assert "no submissions to analyse" in _one_error_line(capsys)
    assert not (tmp_path / "out").exists()


def test_database_and_csv_together_are_refused(tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["analyse", "--csv", "a.csv", "--db", "sqlite:///a.db", "--out", str(tmp_path)])
    assert exit_info.value.code == 2
