"""The simulation study and its command ``teachlab study`` (SPEC section 3)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.teaching import S1, S2, PendulumFeatures, expected_teaching_risk
from app.teaching.study import (
    CellResult,
    StudyConfig,
    StudyResult,
    demonstration_states,
    run_cell,
    run_study,
    write_study_outputs,
)


@pytest.mark.parametrize("k", [1, 7, 18])
def test_demonstrated_states_have_the_features_of_eq_phi2d(k: int) -> None:
    w = k * math.pi / 36
    Phi = PendulumFeatures().transform(demonstration_states(w)).T
    np.testing.assert_allclose(Phi, [[1.0, math.cos(w)], [0.0, math.sin(w)]], atol=1e-15)


def test_noiseless_study_leaves_only_the_ridge_bias() -> None:
    # With sigma = 0, eq. trisk_mse is the squared ridge bias
    # lambda^2 ||(Phi Phi^T + lambda I)^-1 theta*||^2.
    config = StudyConfig(skills=(S2,), sigmas=(0.0,), trials=2)
    for k in (1, 18):
        cell = run_cell(config, S2, 0.0, k)
        Phi = PendulumFeatures().transform(demonstration_states(cell.w)).T
        bias = math.sqrt(expected_teaching_risk(Phi, 0.0, config.lam, S2.theta_star))
        assert cell.abs_det_phi == pytest.approx(math.sin(cell.w))
        np.testing.assert_allclose(cell.e_l2, bias, rtol=1e-6)
        assert np.all(cell.e_rmse < 1e-3)


def test_mean_squared_model_error_follows_2_sigma2_over_sin2_w() -> None:
    # E[E_l2^2] = sigma^2 trace((Phi Phi^T)^-1) = 2 sigma^2 / sin^2 w (SPEC section 1).
    config = StudyConfig(skills=(S1,), sigmas=(0.1,), trials=400, seed=3)
    for k in (6, 18):
        cell = run_cell(config, S1, 0.1, k)
        squared = cell.e_l2**2
        standard_error = squared.std(ddof=1) / math.sqrt(squared.size)
        assert abs(squared.mean() - 2 * 0.01 / math.sin(cell.w) ** 2) < 3 * standard_error


def test_cells_keep_their_draws_when_other_skills_or_sigmas_change() -> None:
    alone = run_cell(StudyConfig(skills=(S1,), sigmas=(0.1,), trials=5, seed=4), S1, 0.1, 3)
    config = StudyConfig(skills=(S2, S1), sigmas=(0.05, 0.1), trials=5, seed=4)
    together = run_cell(config, S1, 0.1, 3)
    np.testing.assert_array_equal(alone.e_l2, together.e_l2)
    other_seed = run_cell(StudyConfig(trials=5, seed=5), S1, 0.1, 3)
    assert not np.array_equal(alone.e_l2, other_seed.e_l2)


def test_study_reports_progress_for_every_rollout() -> None:
    config = StudyConfig(skills=(S1,), sigmas=(0.1,), trials=3)
    done: list[int] = []
    result = run_study(config, progress=done.append)
    assert sum(done) == config.n_rollouts == 18 * 3
    assert [cell.k for cell in result.cells] == list(range(1, 19))


def test_config_rejects_duplicates_and_bad_values() -> None:
    with pytest.raises(ValueError, match="once"):
        StudyConfig(skills=(S1, S1))
    with pytest.raises(ValueError, match="once"):
        StudyConfig(sigmas=(0.1, 0.1))
    with pytest.raises(ValueError, match="seed"):
        StudyConfig(seed=-1)


def _read_dat(path: Path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    return lines[0].split(), np.array([[float(v) for v in line.split()] for line in lines[1:]])


def test_cli_writes_the_papers_tables_csv_and_figure(tmp_path: Path) -> None:
    args = ["study", "--trials", "2", "--skills", "S2", "S1", "--sigmas", "0.1"]
    assert main([*args, "--seed", "1", "--out", str(tmp_path / "a"), "--no-progress"]) == 0
    assert main([*args, "--seed", "1", "--out", str(tmp_path / "b"), "--no-progress"]) == 0
    names = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert names == sorted(
        [f"{skill}_010{metric}.dat" for skill in ("s1", "s2") for metric in ("", "_l2")]
        + ["study.csv", "study.png"]
    )
    for name in names:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()

    header, table = _read_dat(tmp_path / "a" / "s1_010.dat")
    assert header == ["x", "y", "high", "low"]
    np.testing.assert_allclose(table[:, 0], np.arange(1, 19) * math.pi / 36, rtol=1e-9)
    with (tmp_path / "a" / "study.csv").open() as handle:
        rows = [r for r in csv.DictReader(handle) if r["skill"] == "S1" and r["sigma"] == "0.1"]
    means = np.array([float(r["e_rmse_mean"]) for r in rows])
    sds = np.array([float(r["e_rmse_sd"]) for r in rows])
    np.testing.assert_allclose(table[:, 1], means, rtol=1e-9)
    np.testing.assert_allclose(table[:, 2], means + 0.1 * sds, rtol=1e-9)
    np.testing.assert_allclose(table[:, 3], means - 0.1 * sds, rtol=1e-9)
    assert all(float(r["abs_det_phi"]) == pytest.approx(math.sin(float(r["w"]))) for r in rows)
    assert (tmp_path / "a" / "study.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--skills", "S9"], "unknown skill 'S9'"),
        (["--sigmas", "0.1", "0.1"], "once"),
        (["--seed", "-3"], "seed"),
    ],
)
def test_cli_rejects_bad_options_in_one_line(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["study", *args, "--trials", "1", "--out", str(tmp_path), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("teachlab study: error:") and message in err
    assert err.count("\n") == 1
    assert not any(tmp_path.iterdir())


def test_cli_rejects_malformed_numbers(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["study", "--trials", "0"])
    assert exc.value.code == 2
    assert "expected a number >= 1" in capsys.readouterr().err


def test_tables_hold_mean_and_a_tenth_of_the_sample_sd(tmp_path: Path) -> None:
    def cell(sigma: float, k: int, e_rmse: list[float]) -> CellResult:
        w = k * math.pi / 36
        values = np.array(e_rmse)
        return CellResult("S1", sigma, k, w, math.sin(w), values, 2 * values, values > 5)

    config = StudyConfig(skills=(S1,), sigmas=(0.05, 0.15, 0.125), trials=2)
    cells = tuple(cell(sigma, k, [1.0, 3.0]) for sigma in config.sigmas for k in (1, 2))
    written = write_study_outputs(StudyResult(config, cells), tmp_path)
    assert [p.name for p in written[:6]] == [
        "s1_005.dat",
        "s1_005_l2.dat",
        "s1_015.dat",
        "s1_015_l2.dat",
        "s1_0125.dat",
        "s1_0125_l2.dat",
    ]
    # mean 2, sample sd sqrt(2); E_l2 is twice that.
    _, table = _read_dat(tmp_path / "s1_015.dat")
    np.testing.assert_allclose(
        table[0], [math.pi / 36, 2, 2 + 0.1 * math.sqrt(2), 2 - 0.1 * math.sqrt(2)]
    )
    _, table = _read_dat(tmp_path / "s1_015_l2.dat")
    np.testing.assert_allclose(
        table[1], [math.pi / 18, 4, 4 + 0.2 * math.sqrt(2), 4 - 0.2 * math.sqrt(2)]
    )
