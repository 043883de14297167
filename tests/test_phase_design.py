"""The study file's per-phase keys: trials, the demonstration and the feedback per group."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.config import Settings
from app.design import DesignError, default_design, parse_design
from app.main import create_app

TRIALS_FILE = Path(__file__).resolve().parent / "trials_study.toml"

PENDULUM_ACTIONS = """skills = ["S1", "S2"]

[[phases]]
skill = "S1"

[[phases]]
skill = "S1"
trials = 8
demonstration = "actions"
given_states = [{q = 0.5, qd = -1.0}, {q = -1.0, qd = 2.0}, {q = 2.0, qd = 0.0}]
u_max = 20.0
[phases.feedback]
target = ["optimal_action", "replay"]
control = ["replay"]

[[comparisons]]
name = "training"
measure = ["e_l2", "e_rmse"]
earlier = {phase = 1}
later = {phase = 2, trial = 8}
"""

ARM_ACTIONS = """robot = "arm"
skills = ["A1", "A2"]
points_per_trial = 5

[[phases]]
skill = "A1"
demonstration = "actions"
given_states = [
  {px = 0.5, py = 0.5, pxd = 0.0, pyd = 0.0},
  {px = 0.8, py = 0.4, pxd = 0.1, pyd = 0.0},
  {px = 1.0, py = 1.0, pxd = 0.0, pyd = 0.2},
  {px = 0.4, py = 1.2, pxd = -0.1, pyd = 0.0},
  {px = 1.2, py = 0.6, pxd = 0.0, pyd = -0.1},
]
F_max = 15.0
"""


def _line_of(text: str, needle: str) -> int:
    return next(n for n, line in enumerate(text.splitlines(), start=1) if needle in line)


def test_the_paper_has_one_trial_of_chosen_states_per_phase() -> None:
    design = default_design()
    assert [phase.trials for phase in design.phases] == [1] * 6
    assert {phase.demonstration for phase in design.phases} == {"states"}
    assert design.feedback(3, "target") == ("score",)
    assert [design.feedback(n, "control") for n in range(1, 7)] == [()] * 6
    assert design.has_multi_trial_phase is False


def test_the_keys_of_a_training_block_of_actions_are_read() -> None:
    design = parse_design(PENDULUM_ACTIONS)
    block = design.phase(2)
    assert (design.trials_of(1), design.trials_of(2), design.trials_before(2)) == (1, 8, 1)
    assert block.demonstration == "actions" and block.action_bound == 20.0
    assert block.given_states == (
        {"q": 0.5, "qd": -1.0},
        {"q": -1.0, "qd": 2.0},
        {"q": 2.0, "qd": 0.0},
    )
    assert design.feedback(2, "target") == ("optimal_action", "replay")
    assert design.feedback(2, "control") == ("replay",)
    assert design.is_guided(2, "target") is False
    assert [shape.trials for shape in design.phase_shapes] == [1, 8]


def test_the_arm_takes_its_force_bound_and_states_by_its_coordinates() -> None:
    phase = parse_design(ARM_ACTIONS).phase(1)
    assert phase.F_max == 15.0 and phase.action_bound == 15.0 and phase.u_max is None
    assert phase.given_states is not None and phase.given_states[2]["py"] == 1.0


def test_feedback_with_score_is_the_same_as_guided_groups() -> None:
    text = TRIALS_FILE.read_text(encoding="utf-8")
    design = parse_design(text)
    assert design.phase(2).score_groups == ("target",) and design.phase(2).guided_groups == ()
    assert design.is_guided(2, "target") and not design.is_guided(2, "control")
    shorthand = default_design().phase(3)
    assert shorthand.feedback == {"target": ("score",)}


@pytest.mark.parametrize(
    ("text", "old", "new", "key", "line_needle", "says"),
    [
        (PENDULUM_ACTIONS, "trials = 8", "trials = 0", "phases[1].trials", "trials = 0", "greater"),
        (
            PENDULUM_ACTIONS,
            'target = ["optimal_action", "replay"]',
            'target = ["score", "replay"]',
            "phases[1].feedback.target",
            'target = ["score"',
            "feedback 'score' needs demonstration = 'states'",
        ),
        (
            TRIALS_FILE.read_text(encoding="utf-8"),
            'control = ["replay"]',
            'control = ["optimal_action"]',
            "phases[1].feedback.control",
            'control = ["optimal_action"]',
            "feedback 'optimal_action' needs demonstration = 'actions'",
        ),
        (
            PENDULUM_ACTIONS,
            'control = ["replay"]',
            'contrl = ["replay"]',
            "phases[1].feedback.contrl",
            "contrl =",
            "unknown group 'contrl'",
        ),
        (
            PENDULUM_ACTIONS,
            'control = ["replay"]',
            'control = ["replays"]',
            "phases[1].feedback.control[0]",
            'control = ["replays"]',
            "'score', 'optimal_action' or 'replay'",
        ),
        (
            PENDULUM_ACTIONS,
            "{q = 2.0, qd = 0.0}",
            "{q = 2.0, qd = 9.0}",
            "phases[1].given_states[2]",
            "given_states =",
            "given state 3 is outside the domain: qd = 9",
        ),
        (
            PENDULUM_ACTIONS,
            "{q = 2.0, qd = 0.0}",
            "{x = 2.0, qd = 0.0}",
            "phases[1].given_states[2]",
            "given_states =",
            "gives q, qd",
        ),
        (
            PENDULUM_ACTIONS,
            "u_max = 20.0",
            "F_max = 20.0",
            "phases[1].F_max",
            "F_max = 20.0",
            "not the pendulum's action bound; write u_max",
        ),
        (
            PENDULUM_ACTIONS,
            "u_max = 20.0",
            "u_max = -1.0",
            "phases[1].u_max",
            "u_max = -1.0",
            "greater than 0",
        ),
        (
            PENDULUM_ACTIONS,
            "u_max = 20.0\n",
            "",
            "phases[1].demonstration",
            'demonstration = "actions"',
            "needs the action's bound",
        ),
        (
            PENDULUM_ACTIONS,
            'demonstration = "actions"',
            'demonstration = "states"',
            "phases[1].given_states",
            "given_states =",
            'given_states are for demonstration = "actions"',
        ),
        (
            PENDULUM_ACTIONS,
            '[[phases]]\nskill = "S1"\n\n',
            '[[phases]]\nskill = "S1"\nu_max = 3.0\n\n',
            "phases[0].u_max",
            "u_max = 3.0",
            "a states phase has none",
        ),
        (
            PENDULUM_ACTIONS,
            'demonstration = "actions"',
            'demonstration = "actions"\nguided_groups = ["target"]',
            "phases[1].guided_groups",
            "guided_groups",
            "give either guided_groups",
        ),
        (
            PENDULUM_ACTIONS,
            "u_max = 20.0\n",
            'u_max = 20.0\nreplay_measure = "rmse"\n',
            "phases[1].replay_measure",
            'replay_measure = "rmse"',
            "'none', 'e_rmse' or 'summary'",
        ),
        (
            PENDULUM_ACTIONS,
            '[[phases]]\nskill = "S1"\n\n',
            '[[phases]]\nskill = "S1"\nreplay_measure = "e_rmse"\n\n',
            "phases[0].replay_measure",
            'replay_measure = "e_rmse"',
            "no group gets the replay in this phase",
        ),
        (
            PENDULUM_ACTIONS,
            "later = {phase = 2, trial = 8}",
            "later = {phase = 2, trial = 9}",
            "comparisons[0].later.trial",
            "later = {phase = 2, trial = 9}",
            "phase 2 has 8 trials, so trial 9 does not exist",
        ),
        (
            PENDULUM_ACTIONS,
            'measure = ["e_l2", "e_rmse"]',
            'measure = ["abs_det_phibar"]',
            "comparisons[0].measure",
            'measure = ["abs_det_phibar"]',
            "abs_det_phibar does not apply to phase 2",
        ),
    ],
)
def test_a_mistake_is_refused_with_its_key_and_line(
    text: str, old: str, new: str, key: str, line_needle: str, says: str
) -> None:
    assert old in text
    bad = text.replace(old, new, 1)
    with pytest.raises(DesignError) as raised:
        parse_design(bad, source="lab.toml")
    message = str(raised.value)
    assert f"lab.toml, line {_line_of(bad, line_needle)}: {key}: " in message
    assert says in message


def test_the_replay_says_nothing_of_the_learnt_movement_unless_the_phase_chooses() -> None:
    assert all(phase.replay_measure == "none" for phase in default_design().phases)
    assert parse_design(PENDULUM_ACTIONS).phase(2).replay_measure == "none"
    for measure in ("e_rmse", "summary"):
        text = PENDULUM_ACTIONS.replace(
            "u_max = 20.0\n", f'u_max = 20.0\nreplay_measure = "{measure}"\n'
        )
        assert parse_design(text).phase(2).replay_measure == measure


def test_guided_groups_in_an_actions_phase_is_refused() -> None:
    bad = ARM_ACTIONS.replace("F_max = 15.0", 'F_max = 15.0\nguided_groups = ["target"]')
    with pytest.raises(DesignError, match=r"line 16: phases\[0\].guided_groups: .*rates chosen"):
        parse_design(bad, source="lab.toml")


def test_the_server_serves_a_study_with_an_actions_phase(tmp_path: Path) -> None:
    study = tmp_path / "actions.toml"
    study.write_text(PENDULUM_ACTIONS, encoding="utf-8")
    settings = Settings(database_url=f"sqlite:///{tmp_path / 'a.db'}", study_file=study)
    app = create_app(settings)
    assert app.state.design.phase(2).demonstration == "actions"
    assert "/api/participants/me/optimal-action" in app.openapi()["paths"]
