"""The arm study's pages as the server renders them (studies/arm.toml, English and German).

The browser side (drawing, drags, keys) is tests/browser/test_arm_pages.py; here what the
server puts in the page: an input per coordinate of every via point with the domain's
bounds and steps, the saved draft on them, the robot's description for the drawing, and
the arm's words in the page's language, none of the pendulum's.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterator
from html.parser import HTMLParser
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker
from study_client import ARM_ORDINARY, BASE_URL, Enrolled, app_on, enrol

from app.config import Settings
from app.routes.arm_inputs import ArmInputPosition, ArmInputs
from app.teaching import get_robot

ARM_STUDY = Path(__file__).resolve().parents[2] / "studies" / "arm.toml"
COORDINATES = ("px", "py", "pxd", "pyd")


class _RangeInputs(HTMLParser):
    """Every <input type="range"> of a page: its attributes by id."""

    def __init__(self) -> None:
        super().__init__()
        self.inputs: dict[str, dict[str, str]] = {}

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        attributes = {name: value or "" for name, value in attrs}
        if tag == "input" and attributes.get("type") == "range":
            self.inputs[attributes["id"]] = attributes


def range_inputs(html: str) -> dict[str, dict[str, str]]:
    parser = _RangeInputs()
    parser.feed(html)
    return parser.inputs


@pytest.fixture(scope="module", params=["en", "de"])
def site(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[tuple[str, TestClient, sessionmaker[Session]]]:
    from app.db import Base, create_db_engine

    language: str = request.param
    folder = tmp_path_factory.mktemp(f"arm-pages-{language}")
    study_file = folder / "arm.toml"
    study_file.write_text(f'language = "{language}"\n' + ARM_STUDY.read_text())
    database_url = f"sqlite:///{folder / 'study.db'}"
    engine = create_db_engine(database_url)
    Base.metadata.create_all(engine)
    settings = Settings(
        database_url=database_url,
        admin_token="test-admin-token-0123456789abcdef",
        study_file=study_file,
    )
    try:
        with TestClient(app_on(settings, engine), base_url=BASE_URL) as client:
            yield language, client, sessionmaker(engine, class_=Session)
    finally:
        engine.dispose()


def _page(client: TestClient, path: str, enrolled: Enrolled | None = None) -> str:
    response = client.get(path, headers=enrolled.headers if enrolled else {})
    assert response.status_code == 200, response.text
    return response.text


def test_the_trial_has_an_input_per_coordinate_of_every_point(
    site: tuple[str, TestClient, sessionmaker[Session]],
) -> None:
    _, client, db = site
    html = _page(client, "/study", enrol(client, db))
    inputs = range_inputs(html)
    assert sorted(inputs) == sorted(f"{name}-{i}" for name in COORDINATES for i in range(1, 6))
    starts = []
    for i in range(1, 6):
        # The domain of SPEC section 6 on 0.01 m and 0.05 m/s steps.
        assert [inputs[f"px-{i}"][k] for k in ("min", "max", "step")] == ["0.0", "2.0", "0.01"]
        assert [inputs[f"py-{i}"][k] for k in ("min", "max")] == ["0.0", "2.0"]
        assert [inputs[f"pyd-{i}"][k] for k in ("min", "max", "step", "value")] == [
            "-1.5", "1.5", "0.05", "0.0"
        ]  # fmt: skip
        assert inputs[f"pxd-{i}"]["value"] == "0.0"
        starts.append((float(inputs[f"px-{i}"]["value"]), float(inputs[f"py-{i}"]["value"])))
    # At rest, apart from each other (no handle of the drawing on another) and in reach.
    assert all(math.hypot(x, y) <= 2.0 for x, y in starts)
    assert min(math.dist(a, b) for k, a in enumerate(starts) for b in starts[k + 1 :]) > 0.3
    assert 'data-robot="arm"' in html
    match = re.search(r'<script type="application/json" id="robot">(.*?)</script>', html, re.S)
    assert match
    description = json.loads(match.group(1))
    assert description["link_lengths"] == [1.0, 1.0]
    assert description["max_reach"] == 2.0


def test_a_saved_draft_is_shown_on_the_inputs_in_the_pages_language(
    site: tuple[str, TestClient, sessionmaker[Session]],
) -> None:
    language, client, db = site
    enrolled = enrol(client, db)
    response = client.put(
        "/api/participants/me/draft",
        json={"phase": 1, "points": ARM_ORDINARY},
        headers=enrolled.headers,
    )
    assert response.status_code == 204, response.text
    html = _page(client, "/study", enrolled)
    inputs = range_inputs(html)
    for i, point in enumerate(ARM_ORDINARY, 1):
        assert {name: float(inputs[f"{name}-{i}"]["value"]) for name in COORDINATES} == point
    readout = "1,20 m" if language == "de" else "1.20 m"
    assert f'<output id="px-1-readout" for="px-1">{readout}</output>' in html


def test_the_pages_speak_of_the_arm_not_the_pendulum(
    site: tuple[str, TestClient, sessionmaker[Session]],
) -> None:
    language, client, db = site
    enrolled = enrol(client, db)
    pendulum = {"en": "pendulum", "de": "Pendel"}[language]
    arm = {"en": "an arm with two links", "de": "einem Arm mit zwei Gliedern"}[language]
    consent = _page(client, "/?PROLIFIC_PID=arm-words")
    assert arm in consent
    for html in (
        consent,
        _page(client, "/instructions", enrolled),
        _page(client, "/study", enrolled),
    ):
        assert pendulum not in html
    if language == "de":
        english = ("Position x (to the right)", "Drag a numbered circle", "Move the hand")
        for html in (_page(client, "/instructions", enrolled), _page(client, "/study", enrolled)):
            assert not [text for text in english if text in html]


def test_a_draft_that_rounding_would_carry_past_the_reach_is_rounded_towards_the_base() -> None:
    robot = get_robot("arm")
    inputs = ArmInputs.of(robot.domain(), 2.0)
    # 1.415 and 1.4105 round to 1.42 and 1.41: |p| = 2.0011, beyond the reach.
    shown = ArmInputPosition.of(1, {"px": 1.415, "py": 1.4105, "pxd": 0.02, "pyd": -1.6}, inputs)
    assert (shown.px, shown.py) == (1.41, 1.41)
    assert (shown.pxd, shown.pyd) == (0.0, -1.5)  # nearest step, inside the box
