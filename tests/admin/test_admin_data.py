"""The experimenter's downloads and the live analysis, over data made through the API."""

from __future__ import annotations

import csv
import io
import json
import zipfile

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker
from study_client import enrol, submit

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend

TABLES = ("participants", "submissions", "events", "summary")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _points(person: int, phase: int) -> list[dict[str, float]]:
    """Via points that differ between people and phases, inside the box."""
    return [
        {"q": 0.2 + 0.3 * person + 0.05 * phase, "qd": 1.0 + 0.5 * phase - 0.4 * person},
        {"q": -1.0 + 0.1 * person, "qd": 4.0 - 0.3 * phase},
    ]


@pytest.fixture
def finished(client: TestClient, db: sessionmaker[Session]) -> int:
    """Four participants who finish all six phases; the number of submissions."""
    for i in range(4):
        person = enrol(client, db, f"PID-{i}")
        for phase in range(1, 7):
            submit(client, person, phase, _points(i, phase))
    return 4 * 6


def test_before_any_submission_the_analysis_is_409_and_the_page_says_so(
    client: TestClient, bearer: dict[str, str]
) -> None:
    for path in ("/api/admin/analysis", "/api/admin/analysis/figure.png"):
        response = client.get(path, headers=bearer)
        assert response.status_code == 409
        assert "nothing to analyse" in response.json()["detail"]
    page = client.get("/admin/analysis", headers=bearer)
    assert page.status_code == 200
    assert "nothing to analyse" in page.text


def test_a_table_downloads_as_csv_and_json_with_one_row_per_submission(
    client: TestClient, bearer: dict[str, str], finished: int
) -> None:
    as_csv = client.get("/api/admin/export/submissions.csv", headers=bearer)
    assert as_csv.status_code == 200
    assert as_csv.headers["content-type"].startswith("text/csv")
    assert 'filename="submissions.csv"' in as_csv.headers["content-disposition"]
    rows = list(csv.DictReader(io.StringIO(as_csv.text)))
    assert len(rows) == finished
    as_json = client.get("/api/admin/export/submissions.json", headers=bearer)
    assert as_json.headers["content-type"].startswith("application/json")
    records = as_json.json()
    assert len(records) == finished
    assert [(r["participant_id"], r["phase"]) for r in records] == [
        (int(r["participant_id"]), int(r["phase"])) for r in rows
    ]
    for row, record in zip(rows, records, strict=True):
        assert float(row["abs_det_phibar"]) == record["abs_det_phibar"]


def test_an_unknown_table_is_404_and_an_unknown_format_422(
    client: TestClient, bearer: dict[str, str]
) -> None:
    missing = client.get("/api/admin/export/secrets.csv", headers=bearer)
    assert missing.status_code == 404
    assert "unknown table 'secrets'" in missing.json()["detail"]
    assert client.get("/api/admin/export/events.xml", headers=bearer).status_code == 422


def test_the_zip_bundles_every_table_twice_and_the_codebook(
    client: TestClient, bearer: dict[str, str], finished: int
) -> None:
    response = client.get("/api/admin/export.zip", headers=bearer)
    assert response.status_code == 200
    assert response.headers["content-type"] == "application/zip"
    assert response.headers["content-disposition"].endswith('.zip"')
    bundle = zipfile.ZipFile(io.BytesIO(response.content))
    expected = {f"{t}.{f}" for t in TABLES for f in ("csv", "json")} | {"codebook.md"}
    assert set(bundle.namelist()) == expected
    assert len(json.loads(bundle.read("submissions.json"))) == finished
    summary = list(csv.DictReader(io.StringIO(bundle.read("summary.csv").decode())))
    assert len(summary) == 4
    assert "abs_det_phibar" in bundle.read("codebook.md").decode()


def test_the_analysis_covers_every_submission_and_the_papers_comparisons(
    client: TestClient, bearer: dict[str, str], finished: int
) -> None:
    analysis = client.get("/api/admin/analysis", headers=bearer).json()
    assert sum(analysis["n_participants"].values()) == 4
    labels = {c["label"] for c in analysis["comparisons"]}
    # SPEC section 5: guidance P1 -> P3, retention P1 -> P5, generalisation P2 -> P6, P2 -> P4.
    assert {(c["earlier"], c["later"]) for c in analysis["comparisons"]} == {
        (1, 3),
        (1, 5),
        (2, 6),
        (2, 4),
    }
    assert len(labels) == 4
    phase_counts = {
        (s["phase"], s["group"]): s["summary"]["n"]
        for s in analysis["phases"]
        if s["measure"] == "abs_det_phibar"
    }
    assert sum(phase_counts.values()) == finished


def test_the_figure_is_a_png_and_the_page_shows_the_report(
    client: TestClient, bearer: dict[str, str], finished: int
) -> None:
    figure = client.get("/api/admin/analysis/figure.png", headers=bearer)
    assert figure.status_code == 200
    assert figure.headers["content-type"] == "image/png"
    assert figure.content.startswith(PNG_SIGNATURE)
    page = client.get("/admin/analysis", headers=bearer)
    assert page.status_code == 200
    for title in ("Per phase and group", "Baseline check", "Comparisons"):
        assert title in page.text
    assert "/api/admin/analysis/figure.png" in page.text
    assert "<script>" not in page.text, "no inline script (CSP)"
