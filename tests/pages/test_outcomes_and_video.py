"""The recruiter's link of each outcome, and the instruction video, over HTTP.

Expectations come from issue 13: Prolific's completion codes belong to the study (one per
outcome, built into its completion URL), a participant who declines consent is sent back
with that outcome's code, and the video named by the study file is served with range
requests and shown, with captions, before the walk-through.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine, select
from sqlalchemy.orm import Session, sessionmaker
from study_client import BASE_URL, ORDINARY, app_on, enrol, submit

from app.config import Settings
from app.models import Event, Participant

PHASES = 6
MEDIA = Path(__file__).resolve().parents[1] / "media"
PROLIFIC = "https://app.prolific.com/submissions/complete?cc="
OUTCOMES_STUDY = """\
[completion]
completed = {code = "I2PWSFRG"}
declined = {code = "C1NOCONS"}
closed = "https://lab.example/closed?code={completion_code}"
"""
VIDEO_STUDY = """\
[instruction_video]
file = "media/intro.webm"
captions = "media/intro.vtt"
captions_language = "en"
captions_label = "English"
"""


def _client_for(
    study_text: str, settings: Settings, engine: Engine, folder: Path
) -> Iterator[TestClient]:
    study_file = folder / "study.toml"
    study_file.write_text(study_text, encoding="utf-8")
    application = app_on(settings.model_copy(update={"study_file": study_file}), engine)
    with TestClient(application, base_url=BASE_URL) as client:
        yield client


@pytest.fixture
def outcomes_client(settings: Settings, engine: Engine, tmp_path: Path) -> Iterator[TestClient]:
    yield from _client_for(OUTCOMES_STUDY, settings, engine, tmp_path)


@pytest.fixture
def video_client(settings: Settings, engine: Engine, tmp_path: Path) -> Iterator[TestClient]:
    # The study file names the video relative to its own folder, not the working directory.
    (tmp_path / "media").mkdir()
    shutil.copy(MEDIA / "instructions.webm", tmp_path / "media" / "intro.webm")
    shutil.copy(MEDIA / "instructions.vtt", tmp_path / "media" / "intro.vtt")
    yield from _client_for(VIDEO_STUDY, settings, engine, tmp_path)


# --- completion codes per outcome ------------------------------------------------------------


def test_a_finished_participant_goes_to_prolific_with_the_studys_code(
    outcomes_client: TestClient, db: sessionmaker[Session]
) -> None:
    enrolled = enrol(outcomes_client, db)
    for phase in range(1, PHASES + 1):
        outcome = submit(outcomes_client, enrolled, phase, ORDINARY)
    state = outcomes_client.get("/api/participants/me", headers=enrolled.headers).json()
    assert state["completion_url"] == PROLIFIC + "I2PWSFRG"
    # teachlab's own code stays, as the key of its records.
    assert state["completion_code"] == outcome["completion_code"]
    with db() as session:
        stored = session.get(Participant, enrolled.participant_id)
        assert stored is not None and stored.completion_code == outcome["completion_code"]
    done = outcomes_client.get("/done", headers=enrolled.headers, follow_redirects=False)
    assert done.status_code == 303
    assert done.headers["location"] == PROLIFIC + "I2PWSFRG"


def test_declining_consent_goes_back_to_prolific_with_the_declined_code(
    outcomes_client: TestClient, db: sessionmaker[Session]
) -> None:
    consent = outcomes_client.get("/?PROLIFIC_PID=p-1").text
    link = re.search(r'<a class="button secondary" id="decline" href="([^"]+)"', consent)
    assert link, "the consent page offers no way to decline"
    declined = outcomes_client.get(link.group(1), follow_redirects=False)
    assert declined.status_code == 303
    assert declined.headers["location"] == PROLIFIC + "C1NOCONS"
    assert declined.headers["cache-control"] == "no-store"
    with db() as session:
        assert session.scalars(select(Participant)).all() == []


def test_the_closed_outcome_fills_in_the_participants_code(outcomes_client: TestClient) -> None:
    design = outcomes_client.app.state.design  # type: ignore[attr-defined]
    assert design.outcome_link("closed", "ab12") == "https://lab.example/closed?code=ab12"


def test_the_paper_study_has_no_decline_link_and_a_plain_declined_page(
    client: TestClient,
) -> None:
    assert 'id="decline"' not in client.get("/").text
    declined = client.get("/declined", follow_redirects=False)
    assert declined.status_code == 200
    assert "Nothing about you has been recorded" in declined.text


def test_the_older_completion_url_still_puts_in_the_participants_code(
    settings: Settings, engine: Engine, db: sessionmaker[Session], tmp_path: Path
) -> None:
    study = 'completion_url = "https://recruiter.example/done?cc={completion_code}"\n'
    for client in _client_for(study, settings, engine, tmp_path):
        assert 'id="decline"' not in client.get("/").text
        enrolled = enrol(client, db)
        for phase in range(1, PHASES + 1):
            outcome = submit(client, enrolled, phase, ORDINARY)
        state = client.get("/api/participants/me", headers=enrolled.headers).json()
    expected = f"https://recruiter.example/done?cc={outcome['completion_code']}"
    assert state["completion_url"] == expected


# --- the instruction video -------------------------------------------------------------------


def test_the_instructions_show_the_video_with_captions_before_the_walk_through(
    video_client: TestClient, db: sessionmaker[Session]
) -> None:
    page = video_client.get("/instructions", headers=enrol(video_client, db).headers).text
    video = re.search(r"<video[^>]*>.*?</video>", page, flags=re.S)
    assert video, "no video on the instructions page"
    assert 'src="http://testserver/media/instruction-video"' in video.group(0)
    assert " controls" in video.group(0)
    track = re.search(r"<track[^>]*>", video.group(0))
    assert track and 'kind="captions"' in track.group(0) and 'srclang="en"' in track.group(0)
    assert 'src="http://testserver/media/instruction-captions.vtt"' in track.group(0)
    assert page.index("<video") < page.index("Meet the robot")
    steps = re.findall(r"Step (\d) of (\d)", page)
    assert steps == [("1", "4"), ("2", "4"), ("3", "4"), ("4", "4")]


def test_without_a_video_the_instructions_are_as_before(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    page = client.get("/instructions", headers=enrol(client, db).headers).text
    assert "<video" not in page and "<track" not in page
    assert re.findall(r"Step (\d) of (\d)", page) == [("1", "3"), ("2", "3"), ("3", "3")]
    assert page.count("data-step") == 3
    # The walk-through starts visible, at the robot.
    assert re.search(r'data-step aria-labelledby="step-1-title"', page)
    assert client.get("/media/instruction-video").status_code == 404
    assert client.get("/media/instruction-video").json() == {
        "detail": "this study has no instruction video"
    }


def test_the_video_is_served_whole_and_in_ranges(video_client: TestClient) -> None:
    video = (MEDIA / "instructions.webm").read_bytes()
    whole = video_client.get("/media/instruction-video")
    assert whole.status_code == 200 and whole.content == video
    assert whole.headers["content-type"] == "video/webm"
    assert whole.headers["accept-ranges"] == "bytes"

    part = video_client.get("/media/instruction-video", headers={"Range": "bytes=100-199"})
    assert part.status_code == 206
    assert part.headers["content-range"] == f"bytes 100-199/{len(video)}"
    assert part.content == video[100:200]
    tail = video_client.get("/media/instruction-video", headers={"Range": "bytes=-50"})
    assert tail.status_code == 206 and tail.content == video[-50:]


def test_a_range_outside_the_video_is_416_with_a_json_detail(video_client: TestClient) -> None:
    size = (MEDIA / "instructions.webm").stat().st_size
    beyond = video_client.get(
        "/media/instruction-video", headers={"Range": f"bytes={size + 10}-{size + 20}"}
    )
    assert beyond.status_code == 416
    assert beyond.headers["content-range"] == f"bytes */{size}"
    assert beyond.json()["detail"] == (
        f"Range not satisfiable for intro.webm; the file has {size} bytes"
    )
    malformed = video_client.get("/media/instruction-video", headers={"Range": "lines=1-2"})
    assert malformed.status_code == 400
    assert malformed.json()["detail"].startswith("bad Range header for intro.webm")


def test_the_captions_are_served_as_webvtt(video_client: TestClient) -> None:
    captions = video_client.get("/media/instruction-captions.vtt")
    assert captions.status_code == 200
    assert captions.headers["content-type"] == "text/vtt; charset=utf-8"
    assert captions.text == (MEDIA / "instructions.vtt").read_text(encoding="utf-8")


def test_how_much_of_the_video_was_played_is_logged(
    video_client: TestClient, db: sessionmaker[Session]
) -> None:
    enrolled = enrol(video_client, db)
    detail = {"reason": "pause", "watched_seconds": 1.5, "position_seconds": 1.5}
    logged = video_client.post(
        "/api/participants/me/events",
        json={"kind": "video_progress", "detail": {**detail, "duration_seconds": 2.0}},
        headers=enrolled.headers,
    )
    assert logged.status_code == 204, logged.text
    vague = video_client.post(
        "/api/participants/me/events",
        json={"kind": "video_progress", "detail": {"reason": "pause", "position_seconds": 1}},
        headers=enrolled.headers,
    )
    assert vague.status_code == 422
    assert "watched_seconds" in vague.json()["detail"]
    with db() as session:
        events = session.scalars(select(Event).where(Event.kind == "video_progress")).all()
    assert [event.payload for event in events] == [{**detail, "duration_seconds": 2.0}]


def test_the_video_step_and_the_decline_link_speak_the_studys_language(
    settings: Settings, engine: Engine, db: sessionmaker[Session], tmp_path: Path
) -> None:
    (tmp_path / "media").mkdir()
    shutil.copy(MEDIA / "instructions.webm", tmp_path / "media" / "intro.webm")
    shutil.copy(MEDIA / "instructions.vtt", tmp_path / "media" / "intro.vtt")
    study = 'language = "de"\n' + OUTCOMES_STUDY + VIDEO_STUDY
    for client in _client_for(study, settings, engine, tmp_path):
        assert "Ich möchte nicht teilnehmen" in client.get("/").text
        page = client.get("/instructions", headers=enrol(client, db).headers).text
    assert "Sehen Sie sich die Einführung an" in page
    assert "Watch the introduction" not in page
