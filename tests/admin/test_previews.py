"""Preview as <group>: the experimenter walks the study as a group would, counted nowhere."""

from __future__ import annotations

import csv
import io
import re
import zipfile
from datetime import timedelta
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine, select
from sqlalchemy.orm import Session, sessionmaker
from study_client import BASE_URL, ORDINARY, Enrolled, enrol, submit

from app.cli import main
from app.db import utcnow
from app.design import default_design
from app.models import AssignmentSlot, Participant
from app.routes.api import PARTICIPANT_COOKIE
from app.services.integrity import verify_database
from app.services.participants import hash_token
from app.services.protocol import reclaim_slot

SAME_SITE = {"Origin": BASE_URL}


def _preview(client: TestClient, bearer: dict[str, str], group: str) -> Enrolled:
    """Start a preview of ``group`` as the dashboard's button does; the preview's token."""
    response = client.post(
        "/admin/previews", data={"group": group}, headers=bearer, follow_redirects=False
    )
    assert response.status_code == 303, response.text
    assert response.headers["location"] == "/"
    token = response.cookies[PARTICIPANT_COOKIE]
    client.cookies.clear()
    return Enrolled(token=token, participant_id=0, group=group)


def _state(client: TestClient, who: Enrolled) -> dict:
    response = client.get("/api/participants/me", headers=who.headers)
    assert response.status_code == 200, response.text
    return response.json()


def _score(client: TestClient, who: Enrolled) -> int:
    return client.post(
        "/api/participants/me/score", json={"points": ORDINARY}, headers=who.headers
    ).status_code


@pytest.mark.every_backend
def test_a_preview_walks_the_study_as_its_group_and_takes_no_place_in_the_balance(
    client: TestClient, db: sessionmaker[Session], bearer: dict[str, str]
) -> None:
    target, control = _preview(client, bearer, "target"), _preview(client, bearer, "control")
    for preview in (target, control):
        for phase in (1, 2):
            assert _score(client, preview) == 409  # no group is guided before P3
            submit(client, preview, phase, ORDINARY)
    # P3 is guided for the target group only (SPEC section 4), and so for its preview.
    assert _state(client, target)["guided"] and _score(client, target) == 200
    assert not _state(client, control)["guided"] and _score(client, control) == 409
    for phase in range(3, 7):
        submit(client, target, phase, ORDINARY)
    assert _state(client, target)["completed"]
    with db() as session:
        assert session.scalars(select(AssignmentSlot)).all() == []
        previews = session.scalars(select(Participant).order_by(Participant.id)).all()
        assert [(p.group, p.is_preview) for p in previews] == [
            ("target", True),
            ("control", True),
        ]
    # The balance starts where it would have without the previews: at slot 0.
    first = enrol(client, db)
    with db() as session:
        (slot,) = session.scalars(select(AssignmentSlot)).all()
        assert (slot.slot, slot.participant_id) == (0, first.participant_id)


def test_an_unknown_group_is_refused_with_its_reason(
    client: TestClient, bearer: dict[str, str]
) -> None:
    response = client.post("/admin/previews", data={"group": "nobody"}, headers=bearer)
    assert response.status_code == 422
    assert "must be one of ['target', 'control']" in str(response.json()["detail"])


def test_another_site_cannot_start_a_preview(
    browser_client: TestClient, admin_token: str, db: sessionmaker[Session]
) -> None:
    signed_in = browser_client.post("/admin/login", data={"token": admin_token}, headers=SAME_SITE)
    assert signed_in.status_code == 303
    refused = browser_client.post(
        "/admin/previews", data={"group": "target"}, headers={"Origin": "https://evil.example"}
    )
    assert refused.status_code == 403
    started = browser_client.post("/admin/previews", data={"group": "target"}, headers=SAME_SITE)
    assert started.status_code == 303
    with db() as session:
        assert len(session.scalars(select(Participant)).all()) == 1


def test_a_preview_jumps_to_any_phase_and_a_participant_cannot(
    client: TestClient, db: sessionmaker[Session], bearer: dict[str, str]
) -> None:
    preview = _preview(client, bearer, "target")
    submit(client, preview, 1, ORDINARY)
    for phase in (5, 1, 3):
        jumped = client.post(
            "/preview/jump", data={"phase": phase}, headers=preview.headers, follow_redirects=False
        )
        assert jumped.status_code == 303, jumped.text
        preview = Enrolled(jumped.cookies[PARTICIPANT_COOKIE], 0, "target")
        client.cookies.clear()
        state = _state(client, preview)
        assert (state["phase"], state["guided"], state["completed"]) == (phase, phase == 3, False)
    outside = client.post("/preview/jump", data={"phase": 7}, headers=preview.headers)
    assert outside.status_code == 422 and "must be in 1..6" in str(outside.json()["detail"])
    participant = enrol(client, db)
    refused = client.post("/preview/jump", data={"phase": 3}, headers=participant.headers)
    assert refused.status_code == 409
    assert "only a preview can jump" in refused.json()["detail"]
    assert _state(client, participant)["phase"] == 1


@pytest.mark.every_backend
def test_previews_are_left_out_of_the_counts_the_analysis_and_the_export_unless_asked_for(
    client: TestClient,
    db: sessionmaker[Session],
    engine: Engine,
    bearer: dict[str, str],
) -> None:
    preview = _preview(client, bearer, "target")
    submit(client, preview, 1, ORDINARY)
    assert client.get("/api/admin/analysis", headers=bearer).status_code == 409
    participant = enrol(client, db, "PID-1")
    submit(client, participant, 1, ORDINARY)

    progress = client.get("/api/admin/progress", headers=bearer).json()
    assert progress["totals"]["participants"] == 1
    assert [r["id"] for r in progress["recent"]] == [participant.participant_id]
    assert sum(progress["phases"][0]["submitted"].values()) == 1
    assert client.get("/api/admin/results", headers=bearer).json()["n_submissions"] == 1
    analysis = client.get("/api/admin/analysis", headers=bearer).json()
    assert sum(analysis["n_participants"].values()) == 1

    def rows(table: str, query: str = "") -> list[dict[str, str]]:
        response = client.get(f"/api/admin/export/{table}.csv{query}", headers=bearer)
        assert response.status_code == 200
        return list(csv.DictReader(io.StringIO(response.text)))

    assert [(r["external_id"], r["preview"]) for r in rows("participants")] == [("PID-1", "false")]
    for table in ("submissions", "events", "summary"):
        assert {r["participant_id"] for r in rows(table)} == {str(participant.participant_id)}
    marked = rows("participants", "?include_previews=true")
    assert [(r["external_id"], r["preview"]) for r in marked] == [("", "true"), ("PID-1", "false")]
    assert len(rows("submissions", "?include_previews=true")) == 2
    bundle = zipfile.ZipFile(
        io.BytesIO(
            client.get("/api/admin/export.zip?include_previews=true", headers=bearer).content
        )
    )
    assert "Previews (the experimenter's walks" in bundle.read("codebook.md").decode()
    assert bundle.read("participants.csv").decode().count("true") == 1
    detail = client.get(f"/api/admin/participants/{marked[0]['participant_id']}", headers=bearer)
    assert detail.json()["participant"]["preview"] is True
    page = client.get(f"/admin/participants/{marked[0]['participant_id']}", headers=bearer)
    assert "a preview (counted nowhere)" in page.text

    report = verify_database(engine)
    assert report.findings == () and report.submissions == 2


@pytest.mark.every_backend
def test_a_preview_back_after_the_timeout_reclaims_no_slot(
    client: TestClient, db: sessionmaker[Session], bearer: dict[str, str]
) -> None:
    preview = _preview(client, bearer, "target")
    departed = enrol(client, db)
    with Session(client.app.state.engine) as session:  # type: ignore[attr-defined]
        (slot,) = session.scalars(select(AssignmentSlot)).all()
        slot.participant_id = None  # the participant dropped out and freed their place
        row = session.scalar(
            select(Participant).where(Participant.token_hash == hash_token(preview.token))
        )
        assert row is not None and departed.participant_id != row.id
        row.group = slot.group
        later = utcnow() + timedelta(days=1)
        assert reclaim_slot(session, row, default_design(), later) is None
        assert slot.participant_id is None


def test_only_a_preview_sees_the_preview_bar(
    client: TestClient, db: sessionmaker[Session], bearer: dict[str, str]
) -> None:
    preview = _preview(client, bearer, "control")
    submit(client, preview, 1, ORDINARY)
    page = client.get("/study", headers=preview.headers).text
    assert 'class="preview-bar"' in page and "Preview as control" in page
    options = re.findall(r'<option value="(\d)"( selected)?>Phase \d \((S\d)\)', page)
    assert options == [
        (str(n), " selected" if n == 2 else "", s)
        for n, s in enumerate(["S1", "S2", "S1", "S2", "S1", "S2"], start=1)
    ]
    participant = enrol(client, db)
    submit(client, participant, 1, ORDINARY)
    assert "preview" not in client.get("/study", headers=participant.headers).text.lower()


@pytest.mark.every_backend
def test_teachlab_export_includes_previews_when_asked(
    client: TestClient, bearer: dict[str, str], database_url: str, tmp_path: Path, capsys
) -> None:
    _preview(client, bearer, "target")
    for folder, extra in (("plain", []), ("with", ["--include-previews"])):
        out = tmp_path / folder
        assert main(["export", "--out", str(out), "--db", database_url, *extra]) == 0
    capsys.readouterr()
    plain = list(csv.DictReader((tmp_path / "plain" / "participants.csv").open()))
    marked = list(csv.DictReader((tmp_path / "with" / "participants.csv").open()))
    assert plain == [] and [row["preview"] for row in marked] == ["true"]
