"""The arm's study of random demonstration sets (SPEC section 6), on a small run."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.teaching import A1, S1, get_robot
from app.teaching.index_study import (
    IndexStudyConfig,
    index_bins,
    run_index_study,
    write_index_study_outputs,
)

SMALL = IndexStudyConfig(skills=(A1,), sigmas=(0.1,), n_sets=12, optimum_draws=3, seed=7)


def test_a_small_study_is_byte_for_byte_reproducible(tmp_path: Path) -> None:
    first = write_index_study_outputs(run_index_study(SMALL), tmp_path / "a")
    second = write_index_study_outputs(run_index_study(SMALL), tmp_path / "b")
    assert [p.name for p in first] == [
        "arm_sets.csv",
        "arm_bins.csv",
        "arm_summary.csv",
        "arm_optimum.csv",
        "arm_study.png",
    ]
    for a, b in zip(first, second, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_the_study_reports_every_set_its_bins_and_spearman(tmp_path: Path) -> None:
    result = run_index_study(SMALL)
    arm = get_robot("arm")
    assert result.points.shape == (12, 5, 4)
    assert all(np.all(arm.contains(points, arm.domain())) for points in result.points)
    assert np.all((result.index >= 0) & (result.index <= 100))
    (cell,) = result.cells
    assert cell.e_rmse.shape == (12,) and np.all(np.isfinite(cell.e_rmse))
    assert cell.spearman_rho is not None and -1 <= cell.spearman_rho <= 1
    assert sum(row[2] for row in index_bins(result.index, cell.e_rmse)) == 12
    paths = write_index_study_outputs(result, tmp_path)
    with paths[0].open(encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 12
    assert float(rows[0]["index"]) == pytest.approx(result.index[0])
    with paths[2].open(encoding="utf-8") as handle:
        (summary,) = list(csv.DictReader(handle))
    assert float(summary["spearman_rho"]) == pytest.approx(cell.spearman_rho)


def test_the_study_needs_n_at_least_s_and_one_robot() -> None:
    with pytest.raises(ValueError, match="N >= s = 5"):
        IndexStudyConfig(skills=(A1,), n_points=4)
    with pytest.raises(ValueError, match="of one robot"):
        IndexStudyConfig(skills=(A1, S1))


def test_teachlab_study_robot_arm_writes_the_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["study", "--robot", "arm", "--sets", "4", "--skills", "A1", "--sigmas", "0.1"]
    assert main([*args, "--out", str(tmp_path), "--no-progress"]) == 0
    assert (tmp_path / "arm_study.png").is_file()
    assert str(tmp_path / "arm_summary.csv") in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--robot", "arm", "--trials", "3"], "--trials applies to the pendulum"),
        (["--sets", "3"], "--sets applies to --robot arm"),
        (["--robot", "crane"], "unknown robot 'crane'"),
        (["--robot", "arm", "--skills", "S1"], "skill S1 is of the pendulum, not the arm"),
    ],
)
def test_teachlab_study_refuses_options_of_the_other_robot(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["study", *args, "--out", str(tmp_path), "--no-progress"]) == 1
    assert message in capsys.readouterr().err
