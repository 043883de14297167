"""The migrations build, from an empty database, exactly the schema the models describe."""

from __future__ import annotations

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect, text

import app.models  # noqa: F401 (registers the tables)
from app.db import Base, create_db_engine, migrate_to_head

TABLES = {"participant", "assignment_slot", "submission", "draft", "event", "alembic_version"}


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
