"""``[[comparisons]]`` in the study file: read as written, refused with the key and its line."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.analysis import plan_from_design
from app.comparison_design import PhaseShape, TrialReference, check_comparisons
from app.design import DesignError, default_design, parse_design

PAPER_FILE = Path(__file__).resolve().parent.parent / "studies" / "paper.toml"


def _paper_with(extra: str) -> str:
    return PAPER_FILE.read_text(encoding="utf-8") + extra


def _uncommented_comparisons(text: str) -> str:
    """The paper's study file with its commented-out [[comparisons]] example turned on: the
    comment lines from the first ``# [[comparisons]]`` to the next line that is no comment."""
    lines = text.splitlines()
    start = lines.index("# [[comparisons]]")
    end = next(n for n in range(start, len(lines)) if not lines[n].startswith("#"))
    example = [line.removeprefix("#").removeprefix(" ") for line in lines[start:end]]
    return "\n".join(lines[:start] + example + lines[end:])


def test_the_papers_commented_comparisons_give_the_default_analysis() -> None:
    text = _uncommented_comparisons(PAPER_FILE.read_text(encoding="utf-8"))
    design = parse_design(text)
    assert [c.name for c in design.comparisons] == [
        "guidance",
        "retention",
        "generalisation",
        "transfer",
    ]
    assert plan_from_design(design) == plan_from_design(default_design())


def test_a_comparison_reads_one_measure_or_several_and_the_trial_defaults_to_1() -> None:
    design = parse_design(
        _paper_with(
            '\n[[comparisons]]\nname = "late"\nmeasure = "e_l2"\n'
            "earlier = {phase = 2}\nlater = {phase = 6, trial = 1}\n"
            '\n[[comparisons]]\nname = "early"\nmeasure = ["e_rmse", "abs_det_phibar"]\n'
            "[comparisons.earlier]\nphase = 1\n[comparisons.later]\nphase = 3\n"
        )
    )
    late, early = design.comparisons
    assert late.measures == ("e_l2",)
    assert late.earlier == TrialReference(phase=2, trial=1)
    assert early.measures == ("e_rmse", "abs_det_phibar")
    assert early.later == TrialReference(phase=3)


def _refusal(extra: str) -> str:
    with pytest.raises(DesignError) as caught:
        parse_design(_paper_with(extra), source="lab.toml")
    return str(caught.value)


def _line(extra: str, needle: str) -> int:
    """The line of ``needle`` in ``extra``, counted in the whole file it is appended to."""
    before = len(_paper_with("").splitlines())
    return before + 1 + next(n for n, line in enumerate(extra.splitlines()) if needle in line)


@pytest.mark.parametrize(
    ("block", "key_line", "key", "reason"),
    [
        (
            'name = "x"\nmeasure = "e_rmse"\nearlier = {phase = 1}\nlater = {phase = 7}\n',
            "later = ",
            "comparisons[0].later.phase",
            "phase 7 is not a phase of the study (1..6)",
        ),
        (
            'name = "x"\nmeasure = "e_rmse"\nearlier = {phase = 1, trial = 2}\n'
            "later = {phase = 3}\n",
            "earlier = ",
            "comparisons[0].earlier.trial",
            "phase 1 has 1 trial, so trial 2 does not exist",
        ),
        (
            'name = "x"\nmeasure = "e_rsme"\nearlier = {phase = 1}\nlater = {phase = 3}\n',
            "measure = ",
            "comparisons[0].measure[0]",
            "Input should be 'abs_det_phibar', 'e_rmse', 'e_l2' or 'action_error'",
        ),
        (
            'name = "x"\nmeasure = ["e_l2", "action_error"]\nearlier = {phase = 1}\n'
            "later = {phase = 3}\n",
            "measure = ",
            "comparisons[0].measure",
            "action_error does not apply to phase 1, whose demonstration is 'states'; "
            "it needs actions",
        ),
        (
            'name = "x"\nmeasure = "e_rmse"\nearlier = {phase = 3}\nlater = {phase = 1}\n',
            "later = ",
            "comparisons[0].later",
            "the later trial (phase 1 trial 1) must come after the earlier one (phase 3 trial 1)",
        ),
        (
            'name = "x"\nmeasure = ["e_rmse", "e_rmse"]\nearlier = {phase = 1}\n'
            "later = {phase = 3}\n",
            "measure = ",
            "comparisons[0].measure",
            "measures must be distinct",
        ),
        (
            'name = "x"\nmeasure = "e_rmse"\nearlier = {phase = 1}\n',
            "[[comparisons]]",
            "comparisons[0].later",
            "Field required",
        ),
    ],
)
def test_a_comparison_that_does_not_fit_the_study_is_refused_at_its_key(
    block: str, key_line: str, key: str, reason: str
) -> None:
    extra = "\n[[comparisons]]\n" + block
    message = _refusal(extra)
    assert message.startswith(f"lab.toml, line {_line(extra, key_line)}: {key}: "), message
    assert reason in message


def test_a_name_used_twice_is_refused_at_the_second() -> None:
    one = 'name = "x"\nmeasure = "e_rmse"\nearlier = {phase = 1}\nlater = {phase = 3}\n'
    extra = "\n[[comparisons]]\n" + one + "\n[[comparisons]]\n" + one
    lines = [n for n, line in enumerate(_paper_with(extra).splitlines(), 1) if line == 'name = "x"']
    assert _refusal(extra).startswith(
        f"lab.toml, line {lines[1]}: comparisons[1].name: comparison name 'x' is used twice"
    )


def test_trials_and_demonstrations_of_a_phase_decide_what_a_comparison_may_name() -> None:
    """SPEC section 7: |det Phibar| scores chosen states, the action error set actions."""
    (comparison,) = parse_design(
        _paper_with(
            '\n[[comparisons]]\nname = "x"\nmeasure = ["abs_det_phibar", "e_l2"]\n'
            "earlier = {phase = 1}\nlater = {phase = 2}\n"
        )
    ).comparisons
    training = comparison.model_copy(update={"later": TrialReference(phase=2, trial=3)})
    states = PhaseShape(trials=3, demonstration="states")
    actions = PhaseShape(trials=3, demonstration="actions")
    check_comparisons([training], [states, states])
    with pytest.raises(ValueError, match="abs_det_phibar does not apply to phase 2"):
        check_comparisons([training], [states, actions])
    with pytest.raises(ValueError, match="phase 2 has 3 trials, so trial 4 does not exist"):
        check_comparisons(
            [comparison.model_copy(update={"later": TrialReference(phase=2, trial=4)})],
            [states, states],
        )
