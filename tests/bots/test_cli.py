"""``teachlab pilot`` and ``teachlab power`` as a user runs them."""

from __future__ import annotations

import contextlib
import io
import json
from collections.abc import Iterator
from pathlib import Path

import pytest

from app.cli import main
from app.config import get_settings


@pytest.fixture(autouse=True)
def clean_settings(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    for name in ("TEACHLAB_ADMIN_TOKEN", "TEACHLAB_STUDY_FILE", "TEACHLAB_DATABASE_URL"):
        monkeypatch.delenv(name, raising=False)
    get_settings.cache_clear()
    yield
    get_settings.cache_clear()


@pytest.fixture(scope="module")
def pilot_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """``teachlab pilot`` with four learners: its folder and what it printed."""
    out = tmp_path_factory.mktemp("cli") / "pilot"
    argv = ["pilot", "--participants", "4", "--teacher", "learner", "--seed", "3"]
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    return out, printed.getvalue()


@pytest.mark.slow
def test_pilot_writes_the_analysis_and_the_sample_size_plan(pilot_run: tuple[Path, str]) -> None:
    out, printed = pilot_run
    for name in ("report.md", "report.html", "analysis.json", "pilot.md", "power.json"):
        assert str(out / name) in printed.split()
    analysis = json.loads((out / "analysis.json").read_text())
    assert analysis["n_participants"] == {"target": 2, "control": 2}
    plan = json.loads((out / "power.json").read_text())
    guidance = next(
        row
        for row in plan["comparisons"]
        if row["label"].startswith("guidance") and row["measure"] == "abs_det_phibar"
    )
    assert guidance["effect"] > 0.8  # learners improve when guided
    assert guidance["needed"]["n_per_group"] >= 2
    pilot_md = (out / "pilot.md").read_text()
    assert "teacher: `learner`" in pilot_md and "retention 0.3, transfer 0.5" in pilot_md


@pytest.mark.slow
def test_power_from_a_pilot_folder(
    pilot_run: tuple[Path, str], capsys: pytest.CaptureFixture[str]
) -> None:
    out, _ = pilot_run
    assert main(["power", "--from", str(out), "--power", "0.9"]) == 0
    table = capsys.readouterr().out
    assert "alpha 0.05, power 0.9" in table
    assert "guidance: P1 -> P3 (S1)" in table and "retention: P1 -> P5 (S1)" in table


@pytest.mark.parametrize(
    ("effect", "expected"), [("0.5", "64 per group (128 in total)"), ("-0.8", "26 per group")]
)
def test_power_from_an_effect_size(
    effect: str, expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["power", "--effect", effect]) == 0
    assert expected in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["pilot", "--retention", "1.5"], "--retention: expected a share between 0 and 1"),
        (["pilot", "--transfer", "-0.1"], "--transfer: expected a share between 0 and 1"),
        (["pilot", "--teacher", "expert"], "unknown teacher 'expert'"),
        (["pilot", "--participants", "0"], "--participants: expected a number >= 1"),
        (["power", "--effect", "0"], "other than 0"),
        (["power", "--effect", "0.5", "--alpha", "1"], "--alpha: expected a number"),
        (["power"], "one of the arguments --effect --from is required"),
    ],
)
def test_bad_values_exit_2_with_a_message(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["power", "--effect", "0.5", "--alpha", "0.5", "--power", "0.4"], "larger than"),
        (["power", "--from", "no-such-folder"], "cannot read no-such-folder/analysis.json"),
        (["pilot", "--url", "http://127.0.0.1:9"], "needs the server's admin token"),
        (
            ["pilot", "--url", "http://127.0.0.1:9", "--admin-token", "x", "--no-progress"],
            "cannot talk to http://127.0.0.1:9",
        ),
    ],
)
def test_failures_are_one_line_with_exit_1(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert message in err
    assert len(err.splitlines()) == 1 and "Traceback" not in err


def test_power_refuses_a_folder_without_an_analysis(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "analysis.json").write_text('{"groups": []}')
    assert main(["power", "--from", str(tmp_path)]) == 1
    assert "not an analysis document" in capsys.readouterr().err
