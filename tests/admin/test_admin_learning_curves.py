"""The experimenter's analysis of a study with a training block: the learning curve in the
API, on the page (its chart and the table that is its text alternative), as a figure and in
the dashboard's results (trial by trial); the paper's page and API as before."""

from __future__ import annotations

import re
import statistics
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import Engine, select
from sqlalchemy.orm import Session, sessionmaker
from study_client import BEST, ORDINARY, app_on, enrol_in_group, submit

from app.config import Settings
from app.models import Participant, Submission

TRIALS_STUDY = Path(__file__).resolve().parent.parent / "trials_study.toml"
SUBMIT = "/api/participants/me/demonstrations"


@pytest.fixture
def web_app(settings: Settings, engine: Engine) -> Iterator[FastAPI]:
    application = app_on(settings.model_copy(update={"study_file": TRIALS_STUDY}), engine)
    yield application
    application.state.engine.dispose()


def _points(step: float) -> list[dict[str, float]]:
    """From the ordinary points (step 0) to the machine teacher's (step 1)."""
    return [
        {key: o[key] + step * (b[key] - o[key]) for key in ("q", "qd")}
        for o, b in zip(ORDINARY, BEST, strict=True)
    ]


def _walk_the_study(client: TestClient, db: sessionmaker[Session]) -> None:
    """Two participants per group: the target group's points near the optimum over the
    block's three trials, the control group's stay where they were."""
    for person in range(2):
        for group in ("target", "control"):
            who = enrol_in_group(client, db, group)
            shift = 0.1 * person
            submit(client, who, 1, _points(shift))
            for trial in (1, 2, 3):
                step = shift + (0.25 * trial if group == "target" else 0.05 * trial)
                body = {"phase": 2, "trial": trial, "points": _points(step)}
                response = client.post(SUBMIT, json=body, headers=who.headers)
                assert response.status_code == 201, response.text
            submit(client, who, 3, _points(shift))


def test_the_block_is_a_learning_curve_in_the_api_the_page_and_the_figure(
    client: TestClient, db: sessionmaker[Session], bearer: dict[str, str]
) -> None:
    _walk_the_study(client, db)
    analysis = client.get("/api/admin/analysis", headers=bearer).json()
    assert {s["phase"] for s in analysis["phases"]} == {1, 3}
    curves = analysis["learning_curves"]
    assert [(c["phase"], c["measure"], c["trials"]) for c in curves] == [
        (2, "abs_det_phibar", 3),
        (2, "e_rmse", 3),
        (2, "e_l2", 3),
    ]
    with db() as session:
        stored = session.execute(
            select(Participant.group, Submission.trial, Submission.e_rmse)
            .join(Submission.participant)
            .where(Submission.phase == 2)
        ).all()
    e_rmse = curves[1]
    for point in e_rmse["points"]:
        values = [v for g, t, v in stored if (g, t) == (point["group"], point["trial"])]
        assert point["summary"]["n"] == 2
        assert point["summary"]["mean"] == pytest.approx(statistics.mean(values))
        assert point["summary"]["sd"] == pytest.approx(statistics.stdev(values))
    training = analysis["comparisons"][0]
    assert (training["label"], training["later_trial"]) == ("training: P1 -> P2 trial 3 (S1)", 3)

    page = client.get("/admin/analysis", headers=bearer).text
    panel = page.split('data-curve-phase="2"')[1].split("</section>")[0]
    buttons = re.findall(r'data-curve-measure="(\w+)" aria-pressed="(\w+)"', panel)
    assert buttons == [("abs_det_phibar", "true"), ("e_rmse", "false"), ("e_l2", "false")]
    # The chart is described by the table of its numbers, in the same panel.
    described_by = re.search(r'<svg class="curve-chart"[^>]*aria-describedby="([\w-]+)"', panel)
    assert described_by is not None and f'id="{described_by[1]}"' in panel
    rows = re.findall(r"<tr><td>(.*?)</td><td>(\d)</td><td>(.*?)</td>", panel)
    assert len(rows) == 9  # three measures by three trials
    target_first = e_rmse["points"][0]["summary"]
    assert ("E_RMSE", "1", f"{target_first['mean']:.3f} ± {target_first['sd']:.3f} (n = 2)") in rows
    # The block's rows are beside its chart, not repeated in the report below.
    assert page.count("Learning curve: P2 (S1), by trial") == 1
    assert page.count('<h2 id="curve-2-head">Learning curve: P2 (S1)</h2>') == 1
    assert 'href="/api/admin/analysis/learning-curves.png"' in page

    # The dashboard's results: an entry per trial of the block, each the curve's numbers.
    results = client.get("/api/admin/results", headers=bearer).json()
    assert [(e["phase"], e.get("trial")) for e in results["phases"]] == [
        (1, None),
        (2, 1),
        (2, 2),
        (2, 3),
        (3, None),
    ]
    for entry, trial in zip(results["phases"][1:4], (1, 2, 3), strict=True):
        for cell in entry["measures"]["e_rmse"]:
            point = next(
                p for p in e_rmse["points"] if (p["trial"], p["group"]) == (trial, cell["group"])
            )
            assert (cell["n"], cell["mean"]) == (2, pytest.approx(point["summary"]["mean"]))
            assert cell["sd"] == pytest.approx(point["summary"]["sd"])

    figure = client.get("/api/admin/analysis/learning-curves.png", headers=bearer)
    assert figure.status_code == 200
    assert figure.headers["content-type"] == "image/png"
    assert figure.content.startswith(b"\x89PNG")


def test_the_papers_analysis_has_no_learning_curve(
    settings: Settings, engine: Engine, db: sessionmaker[Session], bearer: dict[str, str]
) -> None:
    paper = app_on(settings, engine)
    with TestClient(paper) as client:
        who = enrol_in_group(client, db, "target")
        submit(client, who, 1, ORDINARY)
        analysis = client.get("/api/admin/analysis", headers=bearer).json()
        page = client.get("/admin/analysis", headers=bearer).text
        figure = client.get("/api/admin/analysis/learning-curves.png", headers=bearer)
        results = client.get("/api/admin/results", headers=bearer).json()
    paper.state.engine.dispose()
    assert "learning_curves" not in analysis
    assert [sorted(entry) for entry in results["phases"]] == [["measures", "phase", "skill"]] * 6
    assert "data-curve-phase" not in page and "Learning curve" not in page
    assert "learning-curves.png" not in page
    assert figure.status_code == 409
    assert figure.json() == {
        "detail": "no learning curve to draw: no phase of several trials has a submission"
    }


def _protocol_rows(page: str) -> list[list[str]]:
    table = page.split('id="design-head"', 1)[1].split("</table>", 1)[0]
    cells = re.compile(r"<t[hd]>(.*?)</t[hd]>", re.S)
    return [
        [re.sub(r"\s+", " ", cell).strip() for cell in cells.findall(row)]
        for row in re.findall(r"<tr>(.*?)</tr>", table, re.S)
    ]


def test_the_dashboard_protocol_gives_each_phases_trials_and_feedback(
    client: TestClient, settings: Settings, engine: Engine, bearer: dict[str, str]
) -> None:
    rows = _protocol_rows(client.get("/admin", headers=bearer).text)
    assert rows == [
        ["Phase", "Skill", "Trials", "Demonstration", "Feedback"],
        ["P1", "S1", "1", "states", "target: none; control: none"],
        ["P2", "S1", "3", "states", "target: score, replay; control: replay"],
        ["P3", "S2", "1", "states", "target: none; control: none"],
    ]
    paper = app_on(settings, engine)  # the paper's table as it has always been
    with TestClient(paper) as paper_client:
        paper_rows = _protocol_rows(paper_client.get("/admin", headers=bearer).text)
    paper.state.engine.dispose()
    assert paper_rows[0] == ["Phase", "Skill", "Guided groups"]
    assert [row[2] for row in paper_rows[1:]] == ["none", "none", "target", "none", "none", "none"]
