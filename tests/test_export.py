"""The exports give back exactly what the database stores, in CSV, JSON and the zip."""

from __future__ import annotations

import csv
import io
import json
import math
import zipfile
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine, select
from sqlalchemy.orm import Session, sessionmaker
from study_client import BEST, ORDINARY, Enrolled, enrol, submit

from app.analysis import analyse, parse_submissions_csv, plan_from_design
from app.design import StudyDesign, default_design
from app.models import Event, Participant, Submission
from app.services.dashboard import submission_records
from app.services.export import (
    TABLES,
    UnknownTable,
    codebook_markdown,
    iter_table,
    iter_zip,
    table_columns,
    write_export,
)

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend

DESIGN = default_design()
# The export contract (the lead's shared contracts): these columns first, in this order.
SUBMISSION_CONTRACT = [
    "participant_id", "group", "phase", "skill", "guided",
    "q_1", "qd_1", "q_2", "qd_2", "abs_det_phibar", "score", "noise_1", "noise_2",
    "theta_k", "theta_d", "e_rmse", "e_l2", "diverged",
    "seconds_from_display", "seconds_from_first_move", "shown_at", "submitted_at",
]  # fmt: skip
POINTS = [ORDINARY, BEST, [{"q": 0.4, "qd": 1.0}, {"q": 0.5, "qd": 1.3}]]


def _event(client: TestClient, who: Enrolled, kind: str, phase: int | None) -> None:
    response = client.post(
        "/api/participants/me/events",
        json={"kind": kind, "phase": phase, "detail": {"where": "test"}},
        headers=who.headers,
    )
    assert response.status_code == 204, response.text


@pytest.fixture
def study(client: TestClient, db: sessionmaker[Session]) -> list[Enrolled]:
    """A block of four through the API: three finish, one stops after phase 2."""
    people = [enrol(client, db, external_id=f"PID-{i}") for i in range(4)]
    for index, who in enumerate(people):
        last = 2 if index == 3 else DESIGN.phases_total
        for phase in range(1, last + 1):
            _event(client, who, "trial_shown", phase)
            _event(client, who, "slider_move", phase)
            points = POINTS[(index + phase) % len(POINTS)]
            if who.group == "target" and phase == 3:
                scored = client.post(
                    "/api/participants/me/score", json={"points": points}, headers=who.headers
                )
                assert scored.status_code == 200, scored.text
            submit(client, who, phase, points)
    return people


def _csv(engine: Engine, table: str, design: StudyDesign) -> Iterator[str]:
    return iter_table(engine, table, "csv", design)


def _json(engine: Engine, table: str, design: StudyDesign) -> Iterator[str]:
    return iter_table(engine, table, "json", design)


def _csv_rows(text: str) -> tuple[list[str], list[dict[str, str]]]:
    reader = csv.DictReader(io.StringIO(text))
    return list(reader.fieldnames or []), list(reader)


def _assert_cell(cell: Any, stored: Any, where: str) -> None:
    """A CSV cell (text) or JSON value equals the stored value, by the codebook's rules."""
    if isinstance(cell, str) and not isinstance(stored, str):
        if stored is None:
            assert cell == "", where
            return
        if isinstance(stored, bool):
            assert cell == ("true" if stored else "false"), where
            return
        if isinstance(stored, int):
            cell = int(cell)
        elif isinstance(stored, float):
            cell = float(cell)
        elif isinstance(stored, datetime):
            cell = datetime.fromisoformat(cell)
        else:
            cell = json.loads(cell)
    elif isinstance(stored, datetime):
        cell = datetime.fromisoformat(cell)
    assert cell == stored, f"{where}: exported {cell!r}, stored {stored!r}"
    if isinstance(stored, datetime):
        assert cell.utcoffset() is not None and cell.utcoffset().total_seconds() == 0, where


def _stored_submissions(session: Session) -> dict[tuple[int, int], dict[str, Any]]:
    """Every submission as the export should show it, written from the tables themselves."""
    out = {}
    for row, group in session.execute(
        select(Submission, Participant.group).join(Submission.participant)
    ):
        expected = {
            "participant_id": row.participant_id,
            "group": group,
            "phase": row.phase,
            "skill": row.skill,
            "guided": row.guided,
            "abs_det_phibar": row.abs_det_phibar,
            "score": row.score,
            "theta_k": row.theta_k,
            "theta_d": row.theta_d,
            "e_rmse": row.e_rmse,
            "e_l2": row.e_l2,
            "diverged": row.diverged,
            "seconds_from_display": row.seconds_from_display,
            "seconds_from_first_move": row.seconds_from_first_move,
            "shown_at": row.shown_at,
            "submitted_at": row.submitted_at,
            "first_move_at": row.first_move_at,
            "sigma": row.sigma,
            "v_max": row.v_max,
            "lam": row.lam,
        }
        for i, ((q, qd), eps) in enumerate(zip(row.points, row.noise, strict=True), start=1):
            expected |= {f"q_{i}": q, f"qd_{i}": qd, f"noise_{i}": eps}
        for name in ("phi", "phibar"):
            for r, values in enumerate(getattr(row, name), start=1):
                for i, value in enumerate(values, start=1):
                    expected[f"{name}_{r}_{i}"] = value
        out[(row.participant_id, row.phase)] = expected
    return out


def _stored(session: Session, table: str) -> dict[Any, dict[str, Any]]:
    if table == "submissions":
        return _stored_submissions(session)
    if table == "participants":
        return {
            p.id: {
                "participant_id": p.id,
                "external_id": p.external_id,
                "recruiter_params": p.recruiter_params,
                "group": p.group,
                "noise_seed": p.noise_seed,
                "current_phase": p.current_phase,
                "assigned_at": p.assigned_at,
                "created_at": p.created_at,
                "consented_at": p.consented_at,
                "last_seen_at": p.last_seen_at,
                "completed_at": p.completed_at,
                "completion_code": p.completion_code,
            }
            for p in session.scalars(select(Participant))
        }
    if table == "events":
        return {
            e.id: {
                "event_id": e.id,
                "participant_id": e.participant_id,
                "kind": e.kind,
                "phase": e.phase,
                "payload": e.payload,
                "created_at": e.created_at,
                "prev_hash": e.prev_hash,
                "hash": e.hash,
            }
            for e in session.scalars(select(Event))
        }
    summary = {}
    for p in session.scalars(select(Participant)):
        row: dict[str, Any] = {
            "participant_id": p.id,
            "group": p.group,
            "completed_at": p.completed_at,
            "phases_submitted": len(p.submissions),
        }
        by_phase = {s.phase: s for s in p.submissions}
        for number in range(1, DESIGN.phases_total + 1):
            s = by_phase.get(number)
            row[f"p{number}_abs_det_phibar"] = s and s.abs_det_phibar
            row[f"p{number}_e_rmse"] = s and s.e_rmse
            row[f"p{number}_diverged"] = s and s.diverged
        summary[p.id] = row
    return summary


def _key(table: str, row: dict[str, Any]) -> Any:
    if table == "submissions":
        return (int(row["participant_id"]), int(row["phase"]))
    return int(row["event_id" if table == "events" else "participant_id"])


@pytest.mark.parametrize("table", TABLES)
def test_csv_and_json_give_back_what_is_stored(
    study: list[Enrolled], engine: Engine, db: sessionmaker[Session], table: str
) -> None:
    with db() as session:
        stored = _stored(session, table)
    assert stored, "the study fixture stores rows in every table"
    header, csv_rows = _csv_rows("".join(_csv(engine, table, DESIGN)))
    json_rows = json.loads("".join(_json(engine, table, DESIGN)))
    assert header == [column.name for column in table_columns(table, DESIGN)]
    assert [list(row) for row in json_rows] == [header] * len(json_rows)
    for rows in (csv_rows, json_rows):
        exported = {_key(table, row): row for row in rows}
        assert exported.keys() == stored.keys()
        for key, expected in stored.items():
            for column, value in expected.items():
                _assert_cell(exported[key][column], value, f"{table} {key} {column}")


def test_submissions_start_with_the_contract_columns(study: list[Enrolled], engine: Engine) -> None:
    header, rows = _csv_rows("".join(_csv(engine, "submissions", DESIGN)))
    assert header[: len(SUBMISSION_CONTRACT)] == SUBMISSION_CONTRACT
    assert len(rows) == 3 * DESIGN.phases_total + 2
    # Timings come from the first trial_shown / slider_move events the test sent.
    assert all(float(row["seconds_from_display"]) >= 0 for row in rows)
    assert all(row["submitted_at"].endswith("+00:00") for row in rows)


def test_participants_export_holds_no_token_hash(study: list[Enrolled], engine: Engine) -> None:
    text = "".join(_csv(engine, "participants", DESIGN))
    header, rows = _csv_rows(text)
    assert "token_hash" not in header
    assert {row["status"] for row in rows} == {"completed", "active"}
    assert sorted(row["external_id"] for row in rows) == [f"PID-{i}" for i in range(4)]


def test_summary_has_one_row_per_participant_with_blanks_for_missing_phases(
    study: list[Enrolled], engine: Engine
) -> None:
    _, rows = _csv_rows("".join(_csv(engine, "summary", DESIGN)))
    assert len(rows) == 4
    unfinished = next(row for row in rows if row["phases_submitted"] == "2")
    assert unfinished["p2_e_rmse"] != "" and unfinished["p3_e_rmse"] == ""


@pytest.mark.parametrize("table", TABLES)
def test_codebook_explains_every_column(table: str) -> None:
    codebook = codebook_markdown(DESIGN)
    assert f"## {table}.csv, {table}.json" in codebook
    for column in table_columns(table, DESIGN):
        row = next(line for line in codebook.splitlines() if line.startswith(f"| {column.name} |"))
        assert len([cell for cell in row.split(" | ") if cell.strip("| ")]) >= 3, row


def test_codebook_states_the_study_configuration() -> None:
    codebook = codebook_markdown(DESIGN, {"submissions": 20})
    assert "sigma = 0.1" in codebook and "N = 2" in codebook and "V = 5" in codebook
    assert "| 3 | S1 | target |" in codebook
    assert "| S2 | (9.81, 6.26418) |" in codebook
    assert "Rows in this export: 20." in codebook


def test_zip_bundles_every_table_and_the_codebook(study: list[Enrolled], engine: Engine) -> None:
    bundle = zipfile.ZipFile(io.BytesIO(b"".join(iter_zip(engine, DESIGN))))
    names = bundle.namelist()
    assert sorted(names) == sorted(
        [f"{t}.{f}" for t in TABLES for f in ("csv", "json")] + ["codebook.md"]
    )
    for table in TABLES:
        assert bundle.read(f"{table}.csv").decode() == "".join(_csv(engine, table, DESIGN))
    assert "Rows in this export: 20." in bundle.read("codebook.md").decode()


def test_zip_reads_one_snapshot_and_lets_participants_write_meanwhile(
    study: list[Enrolled], engine: Engine, client: TestClient, db: sessionmaker[Session]
) -> None:
    chunks = iter_zip(engine, DESIGN)
    first = [next(chunks)]
    # The export is mid-stream, its transaction open: a new participant can still enrol.
    enrol(client, db, external_id="LATE")
    bundle = zipfile.ZipFile(io.BytesIO(b"".join(first + list(chunks))))
    _, csv_rows = _csv_rows(bundle.read("participants.csv").decode())
    json_rows = json.loads(bundle.read("participants.json"))
    assert len(csv_rows) == len(json_rows) == 4
    assert "LATE" not in {row["external_id"] for row in json_rows}
    _, now = _csv_rows("".join(_csv(engine, "participants", DESIGN)))
    assert "LATE" in {row["external_id"] for row in now}


def test_write_export_writes_the_served_files(
    study: list[Enrolled], engine: Engine, tmp_path: Path
) -> None:
    written = write_export(engine, DESIGN, tmp_path / "out")
    assert {p.name for p in written} == {f"{t}.{f}" for t in TABLES for f in ("csv", "json")} | {
        "codebook.md",
        "export.zip",
    }
    for table in TABLES:
        on_disk = (tmp_path / "out" / f"{table}.csv").read_text(encoding="utf-8")
        assert on_disk == "".join(_csv(engine, table, DESIGN))


def test_exported_csv_analyses_like_the_database(
    study: list[Enrolled], engine: Engine, db: sessionmaker[Session]
) -> None:
    text = "".join(_csv(engine, "submissions", DESIGN))
    from_csv = parse_submissions_csv(io.StringIO(text), "submissions.csv")
    with db() as session:
        from_db = submission_records(session)
    assert sorted(from_csv, key=lambda r: (r.participant_id, r.phase)) == from_db
    plan = plan_from_design(DESIGN)
    assert analyse(from_csv, plan) == analyse(from_db, plan)


def test_empty_study_exports_headers_and_an_empty_array(engine: Engine) -> None:
    header, rows = _csv_rows("".join(_csv(engine, "submissions", DESIGN)))
    assert header[: len(SUBMISSION_CONTRACT)] == SUBMISSION_CONTRACT and rows == []
    assert json.loads("".join(_json(engine, "events", DESIGN))) == []


def test_unknown_table_or_format_is_refused_before_streaming(engine: Engine) -> None:
    with pytest.raises(UnknownTable, match="unknown table 'tokens'; the tables are participants"):
        _csv(engine, "tokens", DESIGN)
    with pytest.raises(ValueError, match="unknown format 'xml'"):
        iter_table(engine, "events", "xml", DESIGN)


def test_floats_survive_the_csv_round_trip_exactly() -> None:
    from app.services.export import encode_csv

    values = [math.pi, 1e-300, -0.1, 2.0 / 3.0]
    text = "".join(encode_csv(["x"], ({"x": v} for v in values)))
    assert [float(line) for line in text.splitlines()[1:]] == values


def test_cli_export_and_analyse_of_the_database(
    study: list[Enrolled], engine: Engine, database_url: str, tmp_path: Path, capsys
) -> None:
    from app.cli import main

    assert main(["export", "--db", database_url, "--out", str(tmp_path / "data")]) == 0
    printed = {Path(line).name for line in capsys.readouterr().out.split()}
    assert {"submissions.csv", "codebook.md", "export.zip"} <= printed
    exported = tmp_path / "data" / "submissions.csv"
    assert exported.read_text() == "".join(_csv(engine, "submissions", DESIGN))
    assert main(["analyse", "--db", database_url, "--out", str(tmp_path / "db")]) == 0
    assert main(["analyse", "--csv", str(exported), "--out", str(tmp_path / "csv")]) == 0
    from_db = json.loads((tmp_path / "db" / "analysis.json").read_text())
    assert from_db == json.loads((tmp_path / "csv" / "analysis.json").read_text())
    assert from_db["n_participants"] == {"target": 2, "control": 2}


def test_cli_export_of_a_missing_database_is_one_line(tmp_path: Path, capsys) -> None:
    from app.cli import main

    missing = tmp_path / "none.db"
    assert main(["export", "--db", f"sqlite:///{missing}", "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert err == f"teachlab export: error: there is no database at {missing}\n"
    assert not missing.exists()


# --- spreadsheet formulas (CWE-1236) ------------------------------------------------------

HOSTILE_IDS = [
    '=HYPERLINK("http://attacker.example/?leak="&A1,"x")',
    "+1-555-0100",
    "-2+3",
    "@SUM(A1:A9)",
    "\tTAB",
    "\rCR",
    "in\rside",  # not a formula, but a bare CR that a reader must keep in its cell
]
ADMIN = {"Authorization": "Bearer test-admin-token-0123456789abcdef"}


@pytest.fixture
def hostile_study(client: TestClient, db: sessionmaker[Session]) -> list[Enrolled]:
    """Participants whose recruiter ids and link parameters are spreadsheet formulas, each
    through a phase with negative via-point coordinates."""
    people = []
    for external_id in HOSTILE_IDS:
        answer = client.post(
            "/api/participants",
            json={
                "external_id": external_id,
                "consent": True,
                "recruiter_params": {"STUDY_ID": "=1+1"},
            },
        )
        assert answer.status_code == 201, answer.text
        client.cookies.clear()
        who = Enrolled(answer.json()["token"], 0, "")
        submit(client, who, 1, [{"q": -0.5, "qd": -2.25}, {"q": -3.0, "qd": 4.5}])
        people.append(who)
    return people


def _spreadsheet_safe(cell: str) -> bool:
    return not cell.startswith(("=", "+", "-", "@", "\t", "\r"))


def test_csv_text_cells_cannot_run_as_formulas(
    hostile_study: list[Enrolled], engine: Engine, client: TestClient, tmp_path: Path
) -> None:
    written = write_export(engine, DESIGN, tmp_path / "out")
    served = client.get("/api/admin/export/participants.csv", headers=ADMIN)
    assert served.status_code == 200
    bundle = zipfile.ZipFile(io.BytesIO(client.get("/api/admin/export.zip", headers=ADMIN).content))
    sources = {
        "file": (tmp_path / "out" / "participants.csv").read_bytes().decode(),
        "endpoint": served.text,
        "zip": bundle.read("participants.csv").decode(),
    }
    assert {p.name for p in written} >= {"participants.csv", "export.zip"}
    for where, text in sources.items():
        _, rows = _csv_rows(text)
        ids = [row["external_id"] for row in rows]
        assert ids == [
            ("'" if i < 6 else "") + external_id for i, external_id in enumerate(HOSTILE_IDS)
        ], where
        assert all(_spreadsheet_safe(cell) for row in rows for cell in row.values()), where
    for table in TABLES:
        _, rows = _csv_rows("".join(_csv(engine, table, DESIGN)))
        assert all(_spreadsheet_safe(cell) or _is_number(cell) for r in rows for cell in r.values())


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def test_json_exports_keep_the_text_exactly(hostile_study: list[Enrolled], engine: Engine) -> None:
    rows = json.loads("".join(_json(engine, "participants", DESIGN)))
    assert [row["external_id"] for row in rows] == HOSTILE_IDS
    assert all(row["recruiter_params"] == {"STUDY_ID": "=1+1"} for row in rows)


def test_negative_numbers_are_not_mangled(hostile_study: list[Enrolled], engine: Engine) -> None:
    _, rows = _csv_rows("".join(_csv(engine, "submissions", DESIGN)))
    assert len(rows) == len(HOSTILE_IDS)
    for row in rows:
        assert (row["q_1"], row["qd_1"], row["q_2"], row["qd_2"]) == (
            "-0.5",
            "-2.25",
            "-3.0",
            "4.5",
        )
    from app.services.export import encode_csv

    text = "".join(encode_csv(["x", "n", "t"], [{"x": -0.5, "n": -3, "t": "-3"}]))
    assert text.splitlines()[1] == "-0.5,-3,'-3"


def test_analyse_reads_an_export_of_hostile_ids(
    hostile_study: list[Enrolled], engine: Engine, database_url: str, tmp_path: Path
) -> None:
    from app.cli import main

    assert main(["export", "--db", database_url, "--out", str(tmp_path / "data")]) == 0
    exported = tmp_path / "data" / "submissions.csv"
    from_csv = parse_submissions_csv(io.StringIO(exported.read_text()), "submissions.csv")
    with Session(engine) as session:
        from_db = submission_records(session)
    assert sorted(from_csv, key=lambda r: (r.participant_id, r.phase)) == from_db
    assert main(["analyse", "--csv", str(exported), "--out", str(tmp_path / "csv")]) == 0


def test_the_codebook_says_how_csv_text_is_neutralised() -> None:
    codebook = codebook_markdown(DESIGN)
    assert "added apostrophe" in codebook
    assert "JSON files keep every text exactly" in codebook
