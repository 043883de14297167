"""The migrations build, from an empty database, exactly the schema the models describe."""

from __future__ import annotations

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect, text

import app.models  # noqa: F401 (registers the tables)
from app.db import Base, create_db_engine, migrate_to_head

TABLES = {
    "participant",
    "assignment_slot",
    "submission",
    "draft",
    "event",
    "admin_session_end",
    "questionnaire_response",
    "questionnaire_draft",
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
