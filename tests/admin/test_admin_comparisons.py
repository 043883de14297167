"""The dashboard's analysis follows the study file's ``[[comparisons]]``."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker
from study_client import enrol, submit

from app.config import Settings

PAPER_FILE = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"
COMPARISONS = """
[[comparisons]]
name = "late_retention"
measure = ["e_l2", "e_rmse"]
earlier = {phase = 1}
later = {phase = 5}
"""


@pytest.fixture
def settings(database_url: str, tmp_path: Path) -> Settings:
    study = tmp_path / "study.toml"
    study.write_text(PAPER_FILE.read_text(encoding="utf-8") + COMPARISONS, encoding="utf-8")
    return Settings(
        database_url=database_url,
        admin_token="test-admin-token-0123456789abcdef",
        study_file=study,
    )


def test_the_api_and_the_page_show_the_files_comparisons(
    client: TestClient, db: sessionmaker[Session], bearer: dict[str, str]
) -> None:
    for person in range(2):
        enrolled = enrol(client, db, f"PID-{person}")
        for phase in range(1, 7):
            points = [
                {"q": 0.2 + 0.3 * person + 0.05 * phase, "qd": 1.0 + 0.5 * phase - 0.4 * person},
                {"q": -1.0 + 0.1 * person, "qd": 4.0 - 0.3 * phase},
            ]
            submit(client, enrolled, phase, points)

    analysis = client.get("/api/admin/analysis", headers=bearer).json()
    assert [(c["label"], c["measure"]) for c in analysis["comparisons"]] == [
        ("late_retention: P1 -> P5 (S1)", "e_l2"),
        ("late_retention: P1 -> P5 (S1)", "e_rmse"),
    ]
    assert all("later_trial" not in c for c in analysis["comparisons"])
    assert sum(s["summary"]["n"] for s in analysis["comparisons"][0]["samples"]) == 2

    page = client.get("/admin/analysis", headers=bearer).text
    # The chart's measures in the report's order, the first one shown.
    buttons = re.findall(r'data-measure="(\w+)" aria-pressed="(\w+)"', page)
    assert buttons == [("e_rmse", "true"), ("e_l2", "false")]
    assert "late_retention: P1 -&gt; P5 (S1)" in page
