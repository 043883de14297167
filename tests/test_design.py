"""The study file: the default is the paper's protocol; errors name the key and the line."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.config import Settings
from app.db import Base
from app.design import DesignError, default_design, load_design, parse_design
from app.main import create_app

PAPER_FILE = Path(__file__).resolve().parent.parent / "studies" / "paper.toml"


def test_the_default_is_spec_section_4() -> None:
    design = default_design()
    assert [phase.skill for phase in design.phases] == ["S1", "S2", "S1", "S2", "S1", "S2"]
    assert [phase.guided_groups for phase in design.phases] == [(), (), ("target",), (), (), ()]
    assert design.groups == ("target", "control")
    assert (design.sigma, design.points_per_trial, design.v_max) == (0.1, 2, 5.0)
    assert (design.block_size, design.inactivity_timeout_minutes) == (4, 60)
    assert design.completion_url is None
    assert design.q_range == (-math.pi, math.pi) and design.qd_range == (-5.0, 5.0)


def test_the_example_study_file_equals_the_default() -> None:
    assert load_design(PAPER_FILE) == default_design()


def _paper_text() -> str:
    return PAPER_FILE.read_text(encoding="utf-8")


def _line_of(text: str, needle: str) -> int:
    return next(n for n, line in enumerate(text.splitlines(), start=1) if needle in line)


@pytest.mark.parametrize(
    ("old", "new", "key", "line_needle"),
    [
        ("sigma = 0.1", "sigma = -0.1", "sigma", "sigma = -0.1"),
        ("v_max = 5.0", "vmax = 5.0", "vmax", "vmax = 5.0"),
        ("block_size = 4", "block_size = 3", "block_size", "block_size = 3"),
        (
            'guided_groups = ["target"]',
            'guided_groups = ["tagret"]',
            "phases[2].guided_groups",
            "tagret",
        ),
        (
            '[[phases]]\nskill = "S2"\n\n[[phases]]\nskill = "S1"\nguided',
            '[[phases]]\nskill = "S7"\n\n[[phases]]\nskill = "S1"\nguided',
            "phases[1].skill",
            '"S7"',
        ),
        (
            "points_per_trial = 2",
            'points_per_trial = "two"',
            "points_per_trial",
            "points_per_trial",
        ),
    ],
)
def test_an_error_names_the_key_and_its_line(
    old: str, new: str, key: str, line_needle: str
) -> None:
    text = _paper_text()
    assert old in text
    bad = text.replace(old, new, 1)
    with pytest.raises(DesignError) as raised:
        parse_design(bad, source="lab.toml")
    message = str(raised.value)
    assert f"lab.toml, line {_line_of(bad, line_needle)}: {key}" in message


def test_a_toml_syntax_error_gives_its_line() -> None:
    with pytest.raises(DesignError, match=r"line 2"):
        parse_design("sigma = 0.1\nv_max = = 5\n")


def test_a_skill_of_another_robot_is_refused() -> None:
    # A1 is the arm's: scored as a pendulum's skill it would give meaningless numbers.
    text = _paper_text().replace('skills = ["S1", "S2"]', 'skills = ["S1", "S2", "A1"]')
    with pytest.raises(DesignError, match=r"skills: 'A1' is a skill of the arm"):
        parse_design(text)


def test_an_unknown_skill_in_the_skills_list_is_refused() -> None:
    text = _paper_text().replace('skills = ["S1", "S2"]', 'skills = ["S1", "S2", "S9"]')
    with pytest.raises(DesignError, match=r"skills: .*S9"):
        parse_design(text)


def test_a_missing_file_is_a_design_error(tmp_path: Path) -> None:
    with pytest.raises(DesignError, match="cannot read"):
        load_design(tmp_path / "absent.toml")


def test_the_app_follows_the_study_file(tmp_path: Path) -> None:
    variant = tmp_path / "three.toml"
    variant.write_text(
        'skills = ["S1"]\npoints_per_trial = 3\nv_max = 4.0\nsigma = 0.05\n'
        'completion_url = "https://example.org/done?cc={completion_code}"\n'
        '[[phases]]\nskill = "S1"\nguided_groups = ["target", "control"]\n',
        encoding="utf-8",
    )
    settings = Settings(database_url=f"sqlite:///{tmp_path / 'v.db'}", study_file=variant)
    application = create_app(settings)
    Base.metadata.create_all(application.state.engine)
    three = [{"q": 1.0, "qd": 3.9}, {"q": -1.0, "qd": 3.0}, {"q": 2.0, "qd": -1.0}]
    with TestClient(application) as client:
        client.post("/api/participants", json={"consent": True})
        state = client.get("/api/participants/me").json()
        too_fast = client.post(
            "/api/participants/me/demonstrations",
            json={"phase": 1, "points": [*three[:2], {"q": 0, "qd": 4.5}]},
        )
        score = client.post("/api/participants/me/score", json={"points": three})
        done = client.post(
            "/api/participants/me/demonstrations", json={"phase": 1, "points": three}
        ).json()
        final = client.get("/api/participants/me").json()
    application.state.engine.dispose()

    assert (state["phases_total"], state["points_per_trial"], state["guided"]) == (1, 3, True)
    assert state["domain"]["qd"] == [-4.0, 4.0]
    assert too_fast.status_code == 422 and too_fast.json()["detail"].startswith("points[2].qd")
    assert score.status_code == 200 and 0 <= score.json()["score"] <= 100
    assert done["completed"] is True and done["next_phase"] is None
    assert final["completion_url"] == f"https://example.org/done?cc={done['completion_code']}"


def test_the_paper_study_takes_any_recruiter_id_or_none() -> None:
    design = default_design()
    assert (design.require_external_id, design.external_id_pattern) == (False, None)
    assert design.external_id_problem(None) is None
    assert design.external_id_problem("=1+1") is None


def test_the_example_file_documents_the_recruiter_keys() -> None:
    text = _paper_text()
    assert "# require_external_id = true" in text
    assert '# external_id_pattern = "^[0-9a-f]{24}$"' in text
    commented = text.replace("# require_external_id", "require_external_id").replace(
        "# external_id_pattern", "external_id_pattern"
    )
    design = parse_design(commented)
    assert design.external_id_problem("5f8d0c2a9b1e4d3c2b1a0f9e") is None
    assert design.external_id_problem(None) is not None
    assert design.external_id_problem("not-prolific") is not None


@pytest.mark.parametrize("pattern", ["[0-9a-f", "(?P<x>a", "a{2,1}", "*"])
def test_a_bad_external_id_pattern_is_refused_with_key_and_line(pattern: str) -> None:
    text = _paper_text().replace(
        '# external_id_pattern = "^[0-9a-f]{24}$"', f"external_id_pattern = '{pattern}'"
    )
    with pytest.raises(DesignError) as raised:
        parse_design(text, source="lab.toml")
    message = str(raised.value)
    line = _line_of(text, "external_id_pattern = '")
    assert message.startswith(f"lab.toml, line {line}: external_id_pattern: not a valid regular")
    assert repr(pattern) in message


ARM_FILE = PAPER_FILE.with_name("arm.toml")


def test_the_arm_study_is_the_papers_protocol_with_the_arm() -> None:
    design = load_design(ARM_FILE)
    paper = default_design()
    assert (design.robot, design.skills, design.points_per_trial) == ("arm", ("A1", "A2"), 5)
    assert [phase.skill for phase in design.phases] == ["A1", "A2"] * 3
    assert [p.guided_groups for p in design.phases] == [p.guided_groups for p in paper.phases]
    assert design.via_domain.bounds() == {
        "px": (0.0, 2.0),
        "py": (0.0, 2.0),
        "pxd": (-1.5, 1.5),
        "pyd": (-1.5, 1.5),
    }
    assert default_design().robot == "pendulum"


ARM_SKILL_TABLES = """robot = "arm"
points_per_trial = 5

[[skills]]
name = "A1"

[[skills]]
name = "A3"
description = "a reach to (1, 1)"
theta = [[-2, 0, -2, 0, 2], [0, -2, 0, -2, 2]]
start = {px = 0.5, py = 0.5, pxd = 0.0, pyd = 0.0}
duration = 6

[[phases]]
skill = "A1"

[[phases]]
skill = "A3"
guided_groups = ["target"]
"""


def test_a_study_defines_its_own_skill_beside_the_built_in_ones() -> None:
    design = parse_design(ARM_SKILL_TABLES)
    assert design.skills == ("A1", "A3")
    own = design.skill("A3")
    assert (own.robot, own.x0, own.duration, own.description) == (
        "arm",
        (0.5, 0.5, 0.0, 0.0),
        6.0,
        "a reach to (1, 1)",
    )
    assert own.theta_star_matrix.tolist() == [[-2, 0, -2, 0, 2], [0, -2, 0, -2, 2]]
    assert design.skill("A1").theta_star[:3] == (-1.0, 0.0, -3.0)


def test_the_pendulum_keeps_its_box() -> None:
    text = _paper_text().replace("v_max = 5.0", "v_max = 5.0\ndomain = {qd = [-1.0, 1.0]}")
    with pytest.raises(DesignError, match=r"line \d+: domain.qd: the pendulum's box"):
        parse_design(text)


def test_the_pendulum_at_another_start_angle() -> None:
    text = _paper_text().replace(
        'skills = ["S1", "S2"]',
        'skills = ["S1", "S2", {name = "S1_low", theta = [9.81, 0.0], '
        "start = {q = 0.5, qd = 0.0}}]",
    )
    design = parse_design(text)
    assert design.skill("S1_low").x0 == (0.5, 0.0)
    assert design.skill("S1_low").theta_star == (9.81, 0.0)


@pytest.mark.parametrize(
    ("old", "new", "key", "line_needle", "reason"),
    [
        ('robot = "arm"', 'robot = "crane"', "robot", "crane", "unknown robot 'crane'"),
        (
            'name = "A1"\n',
            'name = "A1"\n\n[[skills]]\nname = "A9"\n',
            "skills",
            "[[skills]]",
            "unknown skill 'A9'",
        ),
        (
            "theta = [[-2, 0, -2, 0, 2], [0, -2, 0, -2, 2]]",
            "theta = [-2, 0, -2, 0, 2]",
            "skills[1].theta",
            "theta = [-2",
            r"shape \(2, 5\)",
        ),
        ("points_per_trial = 5", "points_per_trial = 4", "points_per_trial", "= 4", "s = 5"),
        (
            'name = "A1"\n',
            'name = "A1"\n\n[[skills]]\nname = "S1"\n',
            "skills",
            "[[skills]]",
            "'S1' is a skill of the pendulum",
        ),
        (
            'description = "a reach',
            'robot = "pendulum"\ndescription = "a reach',
            "skills[1].robot",
            'robot = "pendulum"',
            "'A3' is a skill of the pendulum",
        ),
        (
            'name = "A1"\n',
            'name = "A1"\n\n[[skills]]\nname = "A2"\ntheta = [[0, 0, 0, 0, 1], [0, 0, 0, 0, 1]]\n',
            "skills[1].name",
            'name = "A2"',
            "'A2' is a built-in skill",
        ),
        (
            "start = {px = 0.5, py = 0.5,",
            "start = {px = 1.9, py = 1.9,",
            "skills[1].start",
            "start =",
            "reach",
        ),
        (
            "points_per_trial = 5",
            "points_per_trial = 5\n[domain]\npx = [0.0, 2.5]",
            "domain.px",
            "px = [0.0, 2.5]",
            "beyond the arm's reach",
        ),
        (
            "points_per_trial = 5",
            "points_per_trial = 5\n[domain]\npx = [1.5, 2.0]\npy = [1.5, 2.0]",
            "domain.px",
            "px = [1.5, 2.0]",
            "no position of the box",
        ),
        (
            "points_per_trial = 5",
            "points_per_trial = 5\n[domain]\nq = [0.0, 1.0]",
            "domain.q",
            "q = [0.0, 1.0]",
            "not a coordinate of the arm",
        ),
    ],
)
def test_a_study_the_robot_cannot_run_is_refused_with_key_and_line(
    old: str, new: str, key: str, line_needle: str, reason: str
) -> None:
    assert old in ARM_SKILL_TABLES
    bad = ARM_SKILL_TABLES.replace(old, new, 1)
    with pytest.raises(DesignError) as raised:
        parse_design(bad, source="arm.toml")
    message = str(raised.value)
    assert f"arm.toml, line {_line_of(bad, line_needle)}: {key}: " in message
    assert re.search(reason, message), message
