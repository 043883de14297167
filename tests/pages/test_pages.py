"""The participant pages over HTTP: where each visitor is sent, and what each trial shows.

Expectations come from issue 3 and SPEC section 4: only the target group's P3 is guided,
so only that page may mention the score; a visitor without a participant starts at the
consent page; a participant is always sent to where they are in the study.
"""

from __future__ import annotations

import html
import json
import math
import re
from pathlib import Path

import httpx
from fastapi.testclient import TestClient
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker
from study_client import BASE_URL, ORDINARY, Enrolled, app_on, enrol, submit

from app.config import Settings

PHASES = 6


def get(client: TestClient, path: str, enrolled: Enrolled | None = None) -> httpx.Response:
    headers = enrolled.headers if enrolled else {}
    return client.get(path, headers=headers, follow_redirects=False)


def redirect_target(response: httpx.Response) -> str:
    assert response.status_code == 303, response.text
    return response.headers["location"].removeprefix(BASE_URL)


def data_attribute(page: str, name: str) -> str:
    match = re.search(rf'{name}="([^"]*)"', page) or re.search(rf"{name}='([^']*)'", page)
    assert match, f"no {name} in the page"
    return html.unescape(match.group(1))


def test_the_study_link_keeps_the_recruiters_id_and_parameters(client: TestClient) -> None:
    page = get(client, "/?PROLIFIC_PID=p-42&STUDY_ID=study-7&SESSION_ID=s-9").text
    assert data_attribute(page, "data-external-id") == "p-42"
    assert json.loads(data_attribute(page, "data-recruiter")) == {
        "STUDY_ID": "study-7",
        "SESSION_ID": "s-9",
    }
    generic = get(client, "/?participant=lab-3").text
    assert data_attribute(generic, "data-external-id") == "lab-3"
    assert json.loads(data_attribute(generic, "data-recruiter")) == {}


def test_pages_that_need_a_participant_send_a_newcomer_to_the_consent_page(
    client: TestClient,
) -> None:
    for path in ("/instructions", "/study", "/done"):
        assert redirect_target(get(client, path)) == "/"
    forged = Enrolled(token="not-a-token", participant_id=0, group="control")
    assert redirect_target(get(client, "/study", forged)) == "/"
    assert get(client, "/").status_code == 200


def test_a_participant_is_always_sent_to_where_they_are(
    client: TestClient, participant: Enrolled
) -> None:
    assert redirect_target(get(client, "/", participant)) == "/instructions"
    assert redirect_target(get(client, "/done", participant)) == "/study"
    assert get(client, "/instructions", participant).status_code == 200
    client.put(
        "/api/participants/me/draft",
        json={"phase": 1, "points": ORDINARY},
        headers=participant.headers,
    ).raise_for_status()
    assert redirect_target(get(client, "/", participant)) == "/study"
    for phase in range(1, PHASES + 1):
        submit(client, participant, phase, ORDINARY)
    for path in ("/", "/instructions", "/study"):
        assert redirect_target(get(client, path, participant)) == "/done"
    done = get(client, "/done", participant)
    assert done.status_code == 200
    code = client.get("/api/participants/me", headers=participant.headers).json()
    assert code["completion_code"] and code["completion_code"] in done.text


def test_only_the_target_groups_third_trial_mentions_the_score(
    client: TestClient, participant: Enrolled, target_participant: Enrolled
) -> None:
    for enrolled in (participant, target_participant):
        for phase in range(1, PHASES + 1):
            page = get(client, "/study", enrolled).text
            assert f"Phase {phase} of {PHASES}" in page
            guided = enrolled.group == "target" and phase == 3
            assert ("score" in page.lower()) == guided, (enrolled.group, phase)
            assert ('id="check-score"' in page) == guided
            submit(client, enrolled, phase, ORDINARY)


def test_the_sliders_start_where_the_participant_left_them(
    client: TestClient, participant: Enrolled
) -> None:
    fresh = get(client, "/study", participant).text
    assert re.findall(r'data-coordinate="q"\s+min="-180" max="180" step="1"\s+value="0"', fresh)
    points = [{"q": 37 / 180 * math.pi, "qd": -1.3}, {"q": -math.pi, "qd": 5.0}]
    response = client.put(
        "/api/participants/me/draft",
        json={"phase": 1, "points": points},
        headers=participant.headers,
    )
    assert response.status_code == 204, response.text
    page = get(client, "/study", participant).text
    values = re.findall(r'data-coordinate="(q|qd)".*?value="([^"]+)"', page, flags=re.S)
    assert values == [("q", "37"), ("qd", "-1.3"), ("q", "-180"), ("qd", "5.0")]


def test_a_study_with_a_completion_link_sends_the_finished_participant_there(
    settings: Settings, engine: Engine, db: sessionmaker[Session], tmp_path: Path
) -> None:
    study_file = tmp_path / "study.toml"
    study_file.write_text(
        'completion_url = "https://recruiter.example/done?cc={completion_code}"\n'
    )
    application = app_on(settings.model_copy(update={"study_file": study_file}), engine)
    with TestClient(application, base_url=BASE_URL) as client:
        enrolled = enrol(client, db)
        for phase in range(1, PHASES + 1):
            outcome = submit(client, enrolled, phase, ORDINARY)
        location = redirect_target(get(client, "/done", enrolled))
        assert location == f"https://recruiter.example/done?cc={outcome['completion_code']}"


def test_the_trial_page_follows_the_study_file(
    settings: Settings, engine: Engine, db: sessionmaker[Session], tmp_path: Path
) -> None:
    study_file = tmp_path / "study.toml"
    study_file.write_text("points_per_trial = 3\nv_max = 4.0\n")
    application = app_on(settings.model_copy(update={"study_file": study_file}), engine)
    with TestClient(application, base_url=BASE_URL) as client:
        page = get(client, "/study", enrol(client, db)).text
    assert page.count("<fieldset") == 3
    assert "Via point 3" in page
    velocity_sliders = re.findall(r'data-coordinate="qd"\s+min="([^"]+)" max="([^"]+)"', page)
    assert velocity_sliders == [("-4.0", "4.0")] * 3


def test_the_site_icon_is_served_where_pages_and_browsers_ask_for_it(client: TestClient) -> None:
    linked = re.search(r'<link rel="icon" href="([^"]+)"', get(client, "/").text)
    assert linked, "the page links no icon"
    svg = client.get(linked.group(1))
    assert svg.status_code == 200
    assert svg.headers["content-type"].startswith("image/svg+xml")
    classic = client.get("/favicon.ico")
    assert classic.status_code == 200
    assert classic.headers["content-type"] == "image/x-icon"
    assert classic.content.startswith(b"\x00\x00\x01\x00")  # an ICO file's header
