"""The migrations build, from an empty database, exactly the schema the models describe."""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime

import pytest
import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect, select, text
from sqlalchemy.orm import Session

from app.db import Base, UTCDateTime, create_db_engine, migrate_to_head
from app.models import Submission

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend

TABLES = {
    "participant",
    "assignment_slot",
    "submission",
    "draft",
    "event",
    "admin_session_end",
    "questionnaire_response",
    "questionnaire_draft",
    "return_visit",
    "optimal_action_reveal",
    "retired_token",
    "alembic_version",
}


def test_empty_to_head_creates_every_table_and_matches_the_models(database_url: str) -> None:
    migrate_to_head(database_url)

    engine = create_db_engine(database_url)
    try:
        with engine.connect() as connection:
            assert set(inspect(connection).get_table_names()) == TABLES
            context = MigrationContext.configure(connection, opts={"compare_type": True})
            assert compare_metadata(context, Base.metadata) == []
            head = connection.execute(text("SELECT version_num FROM alembic_version")).scalar()
            assert head is not None
    finally:
        engine.dispose()


def test_migrating_twice_changes_nothing(database_url: str) -> None:
    migrate_to_head(database_url)
    migrate_to_head(database_url)
    engine = create_db_engine(database_url)
    try:
        with engine.connect() as connection:
            versions = connection.execute(text("SELECT version_num FROM alembic_version")).all()
            assert len(versions) == 1
    finally:
        engine.dispose()


def test_sqlite_files_run_in_wal_mode_with_foreign_keys(tmp_path) -> None:
    url = f"sqlite:///{tmp_path / 'study.db'}"
    migrate_to_head(url)
    engine = create_db_engine(url)
    try:
        with engine.connect() as connection:
            assert connection.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
            assert connection.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
            assert connection.exec_driver_sql("PRAGMA busy_timeout").scalar() > 0
    finally:
        engine.dispose()


def test_a_database_of_the_first_schema_upgrades_with_its_participants(
    database_url: str,
) -> None:
    from alembic import command
    from alembic.config import Config

    from app.db import MIGRATIONS_DIR

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    command.upgrade(config, "0001")
    engine = create_db_engine(database_url)
    try:
        with engine.begin() as connection:
            connection.execute(
                text(
                    'INSERT INTO participant (token_hash, recruiter_params, "group", '
                    "assigned_at, noise_seed, current_phase, created_at, consented_at, "
                    "last_seen_at) VALUES ('t', '{}', 'target', :now, 7, 2, :now, :now, :now)"
                ),
                {"now": "2026-12-01 10:00:00"},
            )
        migrate_to_head(database_url)
        with engine.connect() as connection:
            rows = connection.execute(
                text("SELECT token_hash, current_phase, enrolment_key_hash FROM participant")
            ).all()
        assert [tuple(row) for row in rows] == [("t", 2, None)]
    finally:
        engine.dispose()


def test_pendulum_submissions_upgrade_to_the_robots_schema_without_loss(
    database_url: str,
) -> None:
    """0006 (any robot): a pendulum submission keeps every value and gains its robot, its
    Theta~ by rows, the box its points were taken in and the skill it taught."""
    from alembic import command
    from alembic.config import Config

    from app.db import MIGRATIONS_DIR

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    command.upgrade(config, "0005")
    engine = create_db_engine(database_url)
    now = datetime(2026, 12, 1, 10, tzinfo=UTC)
    kept = {
        "skill": "S2",
        "points": [[1.2, -0.5], [-0.3, 2.5]],
        "noise": [0.05, -0.1],
        "phi": [[0.93, -0.3], [-0.5, 2.5]],
        "phibar": [[0.66, -0.21], [-0.07, 0.35]],
        "theta_k": 9.7,
        "theta_d": 6.1,
        "e_rmse": 0.02,
    }
    columns = {name: sa.JSON() for name in ("points", "noise", "phi", "phibar")}
    submission = sa.table(
        "submission",
        *(sa.column(name, columns.get(name)) for name in kept),
        *(sa.column(name) for name in ("participant_id", "phase", "guided", "sigma", "v_max")),
        *(sa.column(name) for name in ("lam", "abs_det_phibar", "score", "e_l2", "diverged")),
        sa.column("submitted_at", UTCDateTime(timezone=True)),
    )
    try:
        with engine.begin() as connection:
            connection.execute(
                text(
                    'INSERT INTO participant (id, token_hash, recruiter_params, "group", '
                    "assigned_at, noise_seed, current_phase, created_at, consented_at, "
                    "last_seen_at) VALUES (1, 't', '{}', 'target', :now, 7, 2, :now, :now, :now)"
                ),
                {"now": "2026-12-01 10:00:00"},
            )
            connection.execute(
                submission.insert().values(
                    **kept,
                    participant_id=1,
                    phase=1,
                    guided=False,
                    sigma=0.1,
                    v_max=4.0,
                    lam=1e-6,
                    abs_det_phibar=0.25,
                    score=25.0,
                    e_l2=0.4,
                    diverged=False,
                    submitted_at=now,
                )
            )
        migrate_to_head(database_url)
        with Session(engine) as session:
            row = session.scalars(select(Submission)).one()
            assert {name: getattr(row, name) for name in kept} == kept
            assert (row.robot, row.theta) == ("pendulum", [[9.7, 6.1]])
            assert row.domain == {"q": [-math.pi, math.pi], "qd": [-4.0, 4.0]}
            assert row.target == {
                "theta_star": [[9.81, 2 * math.sqrt(9.81)]],
                "x0": [math.pi / 2, 0.0],
                "duration": 3.0,
            }
            assert (row.v_max, row.score, row.submitted_at) == (4.0, 25.0, now)
    finally:
        engine.dispose()


def test_participants_gain_the_preview_flag_without_losing_what_refers_to_them(
    database_url: str,
) -> None:
    """0007 adds participant.is_preview in place: rebuilding the table would cascade-delete
    every draft, submission and event of the participants (their foreign keys are on)."""
    from alembic import command
    from alembic.config import Config

    from app.db import MIGRATIONS_DIR

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    command.upgrade(config, "0006")
    engine = create_db_engine(database_url)
    try:
        with engine.begin() as connection:
            connection.execute(
                text(
                    'INSERT INTO participant (id, token_hash, recruiter_params, "group", '
                    "assigned_at, noise_seed, current_phase, created_at, consented_at, "
                    "last_seen_at) VALUES (1, 't', '{}', 'target', :now, 7, 1, :now, :now, :now)"
                ),
                {"now": "2026-12-01 10:00:00"},
            )
            connection.execute(
                text(
                    "INSERT INTO draft (participant_id, phase, points, updated_at) "
                    "VALUES (1, 1, '[[0.5, 1.0]]', :now)"
                ),
                {"now": "2026-12-01 10:00:00"},
            )
        migrate_to_head(database_url)
        with engine.connect() as connection:
            assert connection.execute(text("SELECT is_preview FROM participant")).all() == [
                (False,)
            ]
            assert connection.execute(text("SELECT count(*) FROM draft")).scalar() == 1
    finally:
        engine.dispose()


def test_submissions_stored_before_return_visits_belong_to_session_one(
    database_url: str,
) -> None:
    from alembic import command
    from alembic.config import Config

    from app.db import MIGRATIONS_DIR

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    command.upgrade(config, "0005")
    engine = create_db_engine(database_url)
    columns = (
        "participant_id, phase, skill, guided, points, noise, sigma, v_max, lam, phi, phibar, "
        "abs_det_phibar, score, theta_k, theta_d, e_rmse, e_l2, diverged, submitted_at"
    )
    try:
        with engine.begin() as connection:
            connection.execute(
                text(
                    'INSERT INTO participant (token_hash, recruiter_params, "group", '
                    "assigned_at, noise_seed, current_phase, created_at, consented_at, "
                    "last_seen_at) VALUES ('t', '{}', 'target', :now, 7, 2, :now, :now, :now)"
                ),
                {"now": "2026-12-01 10:00:00"},
            )
            connection.execute(
                text(
                    f"INSERT INTO submission ({columns}) VALUES (1, 1, 'S1', false, '[]', '[]', "
                    "0.1, 5.0, 1e-6, '[]', '[]', 0.5, 50.0, 1.0, 0.1, 0.2, 0.3, false, :now)"
                ),
                {"now": "2026-12-01 10:05:00"},
            )
        migrate_to_head(database_url)
        with engine.connect() as connection:
            rows = connection.execute(text("SELECT phase, session FROM submission")).all()
            visits = connection.execute(text("SELECT count(*) FROM return_visit")).scalar()
        assert [tuple(row) for row in rows] == [(1, 1)] and visits == 0
        command.downgrade(config, "0007")
        with engine.connect() as connection:
            assert "return_visit" not in inspect(connection).get_table_names()
            names = {c["name"] for c in inspect(connection).get_columns("submission")}
            assert "session" not in names
    finally:
        engine.dispose()


def test_participants_and_submissions_before_trials_are_on_trial_one(database_url: str) -> None:
    from alembic import command
    from alembic.config import Config

    from app.db import MIGRATIONS_DIR

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    command.upgrade(config, "0008")
    engine = create_db_engine(database_url)
    columns = (
        "participant_id, phase, session, skill, target, robot, guided, points, noise, sigma, "
        "v_max, domain, lam, phi, phibar, abs_det_phibar, score, theta, theta_k, theta_d, "
        "e_rmse, e_l2, diverged, submitted_at"
    )
    try:
        with engine.begin() as connection:
            connection.execute(
                text(
                    'INSERT INTO participant (token_hash, recruiter_params, "group", '
                    "assigned_at, noise_seed, current_phase, created_at, consented_at, "
                    "last_seen_at, is_preview) VALUES ('t', '{}', 'target', :now, 7, 2, :now, "
                    ":now, :now, false)"
                ),
                {"now": "2026-12-01 10:00:00"},
            )
            connection.execute(
                text(
                    f"INSERT INTO submission ({columns}) VALUES (1, 1, 1, 'S1', '{{}}', "
                    "'pendulum', false, '[]', '[]', 0.1, 5.0, '{}', 1e-6, '[]', '[]', 0.5, "
                    "50.0, '[]', 1.0, 0.1, 0.2, 0.3, false, :now)"
                ),
                {"now": "2026-12-01 10:05:00"},
            )
            connection.execute(
                text(
                    "INSERT INTO draft (participant_id, phase, points, updated_at) "
                    "VALUES (1, 2, '[[0.5, 1.0]]', :now)"
                ),
                {"now": "2026-12-01 10:06:00"},
            )
        migrate_to_head(database_url)
        with engine.begin() as connection:
            assert connection.execute(text("SELECT current_trial FROM participant")).all() == [(1,)]
            rows = connection.execute(text("SELECT phase, trial FROM submission")).all()
            assert [tuple(row) for row in rows] == [(1, 1)]
            draft = connection.execute(text("SELECT phase, trial FROM draft")).all()
            assert [tuple(row) for row in draft] == [(2, 1)]
            # Trial 2 of the same phase is a submission of its own; a second trial 1 is not.
            connection.execute(
                text(
                    f"INSERT INTO submission ({columns}, trial) SELECT {columns}, 2 FROM submission"
                )
            )
        with engine.connect() as connection, pytest.raises(sa.exc.IntegrityError):
            connection.execute(
                text(
                    f"INSERT INTO submission ({columns}, trial) SELECT {columns}, 2 "
                    "FROM submission WHERE trial = 1"
                )
            )
    finally:
        engine.dispose()


def test_submissions_before_the_replay_have_no_time_on_feedback(database_url: str) -> None:
    from alembic import command
    from alembic.config import Config

    from app.db import MIGRATIONS_DIR

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    command.upgrade(config, "0009")
    engine = create_db_engine(database_url)
    columns = (
        "participant_id, phase, trial, session, skill, target, robot, guided, points, noise, "
        "sigma, v_max, domain, lam, phi, phibar, abs_det_phibar, score, theta, theta_k, "
        "theta_d, e_rmse, e_l2, diverged, submitted_at"
    )
    try:
        with engine.begin() as connection:
            connection.execute(
                text(
                    'INSERT INTO participant (token_hash, recruiter_params, "group", '
                    "assigned_at, noise_seed, current_phase, current_trial, created_at, "
                    "consented_at, last_seen_at, is_preview) VALUES ('t', '{}', 'target', :now, "
                    "7, 1, 2, :now, :now, :now, false)"
                ),
                {"now": "2026-12-01 10:00:00"},
            )
            connection.execute(
                text(
                    f"INSERT INTO submission ({columns}) VALUES (1, 1, 1, 1, 'S1', '{{}}', "
                    "'pendulum', false, '[]', '[]', 0.1, 5.0, '{}', 1e-6, '[]', '[]', 0.5, "
                    "50.0, '[]', 1.0, 0.1, 0.2, 0.3, false, :now)"
                ),
                {"now": "2026-12-01 10:05:00"},
            )
        migrate_to_head(database_url)
        with engine.begin() as connection:
            rows = connection.execute(
                text("SELECT trial, feedback_seconds, feedback_continued_at FROM submission")
            ).all()
            assert [tuple(row) for row in rows] == [(1, None, None)]
        command.downgrade(config, "0009")
        with engine.begin() as connection:
            names = {column["name"] for column in inspect(connection).get_columns("submission")}
            assert "feedback_seconds" not in names and "trial" in names
            assert connection.execute(text("SELECT count(*) FROM submission")).scalar() == 1
    finally:
        engine.dispose()


def test_submissions_before_actions_are_of_states_and_reveals_are_one_per_state(
    database_url: str,
) -> None:
    from alembic import command
    from alembic.config import Config

    from app.db import MIGRATIONS_DIR

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    command.upgrade(config, "0010")
    engine = create_db_engine(database_url)
    columns = (
        "participant_id, phase, trial, session, skill, target, robot, guided, points, noise, "
        "sigma, v_max, domain, lam, phi, phibar, abs_det_phibar, score, theta, theta_k, "
        "theta_d, e_rmse, e_l2, diverged, submitted_at"
    )
    reveal = (
        'INSERT INTO optimal_action_reveal (participant_id, phase, trial, "index", action, '
        "optimal, revealed_at) VALUES (1, 2, 1, 0, '[1.5]', '[4.7]', :now)"
    )
    try:
        with engine.begin() as connection:
            connection.execute(
                text(
                    'INSERT INTO participant (token_hash, recruiter_params, "group", '
                    "assigned_at, noise_seed, current_phase, created_at, consented_at, "
                    "last_seen_at, is_preview) VALUES ('t', '{}', 'target', :now, 7, 2, :now, "
                    ":now, :now, false)"
                ),
                {"now": "2026-12-01 10:00:00"},
            )
            connection.execute(
                text(
                    f"INSERT INTO submission ({columns}) VALUES (1, 1, 1, 1, 'S1', '{{}}', "
                    "'pendulum', false, '[]', '[0.1]', 0.1, 5.0, '{}', 1e-6, '[]', '[]', 0.5, "
                    "50.0, '[]', 1.0, 0.1, 0.2, 0.3, false, :now)"
                ),
                {"now": "2026-12-01 10:05:00"},
            )
        migrate_to_head(database_url)
        with engine.begin() as connection:
            rows = connection.execute(
                text("SELECT demonstration, noise, score, actions, action_error FROM submission")
            ).all()
            # Raw SQL reads JSON as text on SQLite and decoded on PostgreSQL.
            rows = [(d, n if isinstance(n, list) else json.loads(n), *rest) for d, n, *rest in rows]
            assert rows == [("states", [0.1], 50.0, None, None)]
            connection.execute(text(reveal), {"now": "2026-12-01 10:06:00"})
        with engine.connect() as connection, pytest.raises(sa.exc.IntegrityError):
            connection.execute(text(reveal), {"now": "2026-12-01 10:07:00"})
        command.downgrade(config, "0010")
        with engine.connect() as connection:
            assert "optimal_action_reveal" not in inspect(connection).get_table_names()
            names = {c["name"] for c in inspect(connection).get_columns("submission")}
            assert "actions" not in names and "demonstration" not in names
    finally:
        engine.dispose()


def test_stored_arm_scores_become_the_d_efficiency_and_the_pendulums_stay(
    database_url: str,
) -> None:
    """0012: an arm score stored as 100 sqrt(det G / det G*) becomes 100 (det G /
    det G*)^(1/s) with s = 5 (its Phibar's rows); a pendulum score (s = 2) is untouched;
    the downgrade gives the stored scores back."""
    from alembic import command
    from alembic.config import Config

    from app.db import MIGRATIONS_DIR

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    command.upgrade(config, "0011")
    engine = create_db_engine(database_url)
    columns = (
        "participant_id, phase, trial, session, skill, target, robot, guided, points, noise, "
        "sigma, v_max, domain, lam, phi, phibar, abs_det_phibar, score, theta, theta_k, "
        "theta_d, e_rmse, e_l2, diverged, submitted_at"
    )
    arm_phibar = json.dumps([[0.1] * 5] * 5)
    rows = [
        # phase, robot, phibar (s x N), score
        (1, "pendulum", json.dumps([[0.5, 0.1], [0.2, 0.4]]), 18.0),
        (2, "arm", arm_phibar, 10.25),
        (3, "arm", arm_phibar, 100.0),
        (4, "arm", arm_phibar, 0.0),
    ]
    try:
        with engine.begin() as connection:
            connection.execute(
                text(
                    'INSERT INTO participant (token_hash, recruiter_params, "group", '
                    "assigned_at, noise_seed, current_phase, created_at, consented_at, "
                    "last_seen_at, is_preview) VALUES ('t', '{}', 'target', :now, 7, 2, :now, "
                    ":now, :now, false)"
                ),
                {"now": "2026-12-01 10:00:00"},
            )
            for phase, robot, phibar, score in rows:
                connection.execute(
                    text(
                        f"INSERT INTO submission ({columns}) VALUES (1, :phase, 1, 1, 'A1', "
                        "'{}', :robot, true, '[]', '[]', 0.1, 1.5, '{}', 1e-6, '[]', :phibar, "
                        "0.1, :score, '[]', null, null, 0.2, 0.3, false, :now)"
                    ),
                    {
                        "phase": phase,
                        "robot": robot,
                        "phibar": phibar,
                        "score": score,
                        "now": "2026-12-01 10:05:00",
                    },
                )
        select_scores = text("SELECT score FROM submission ORDER BY phase")
        migrate_to_head(database_url)
        with engine.connect() as connection:
            scores = connection.execute(select_scores).scalars().all()
        assert scores == pytest.approx([18.0, 100 * 0.1025 ** (2 / 5), 100.0, 0.0], rel=1e-12)
        assert 40 < scores[1] < 41
        command.downgrade(config, "0011")
        with engine.connect() as connection:
            scores = connection.execute(select_scores).scalars().all()
        assert scores == pytest.approx([18.0, 10.25, 100.0, 0.0], rel=1e-12)
    finally:
        engine.dispose()


def test_submissions_before_the_feedback_column_have_none_recorded(database_url: str) -> None:
    """0013 adds submission.feedback, null for the rows before it (the export then reads
    the study file's feedback); the downgrade drops it and keeps the rows."""
    from alembic import command
    from alembic.config import Config

    from app.db import MIGRATIONS_DIR

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    command.upgrade(config, "0012")
    engine = create_db_engine(database_url)
    columns = (
        "participant_id, phase, trial, session, skill, target, robot, guided, points, noise, "
        "sigma, v_max, domain, lam, phi, phibar, abs_det_phibar, score, theta, theta_k, "
        "theta_d, e_rmse, e_l2, diverged, submitted_at"
    )
    try:
        with engine.begin() as connection:
            connection.execute(
                text(
                    'INSERT INTO participant (token_hash, recruiter_params, "group", '
                    "assigned_at, noise_seed, current_phase, created_at, consented_at, "
                    "last_seen_at, is_preview) VALUES ('t', '{}', 'target', :now, 7, 2, :now, "
                    ":now, :now, false)"
                ),
                {"now": "2026-12-01 10:00:00"},
            )
            connection.execute(
                text(
                    f"INSERT INTO submission ({columns}) VALUES (1, 1, 1, 1, 'S1', '{{}}', "
                    "'pendulum', true, '[]', '[0.1]', 0.1, 5.0, '{}', 1e-6, '[]', '[]', 0.5, "
                    "50.0, '[]', 1.0, 0.1, 0.2, 0.3, false, :now)"
                ),
                {"now": "2026-12-01 10:05:00"},
            )
        migrate_to_head(database_url)
        with engine.connect() as connection:
            rows = connection.execute(text("SELECT guided, feedback FROM submission")).all()
        assert [tuple(row) for row in rows] == [(True, None)]
        command.downgrade(config, "0012")
        with engine.connect() as connection:
            names = {c["name"] for c in inspect(connection).get_columns("submission")}
            assert "feedback" not in names
            assert connection.execute(text("SELECT count(*) FROM submission")).scalar() == 1
    finally:
        engine.dispose()
