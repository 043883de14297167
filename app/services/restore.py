"""``teachlab restore``: bring a backup up as the live SQLite database, after checking it.

The backup is first copied beside the live database under a temporary name (SQLite's
backup API, so a backup that still has a write-ahead log of its own is read whole), and
that copy is checked: ``PRAGMA integrity_check``, a schema this teachlab knows (an older
one is migrated), and :func:`app.services.integrity.verify_database` (every submission
recomputes, the event chain is whole). Only then is it renamed over the live file, one
atomic step: a crash at any moment leaves either the old database or the new one. The
old database is kept beside it under ``<name>.before-restore-<time>``.

A server that still has the database open would go on writing to the replaced file and
lose it all, so a database that looks open elsewhere is refused unless ``force``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sqlite3
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from sqlalchemy.engine import make_url

from app.db import MIGRATIONS_DIR, create_db_engine, migrate_to_head
from app.services.integrity import IntegrityError, IntegrityReport, verify_database

_SIDE_FILES = ("-wal", "-shm")


class RestoreRefused(IntegrityError):
    """The backup fails a check, or the live database cannot be replaced now."""


@dataclass(frozen=True)
class RestoreResult:
    backup: Path
    database: Path
    #: Where the database that was replaced is kept; None when there was none.
    replaced_kept_as: Path | None
    #: The schema revision the backup had (it was migrated when older than head).
    backup_revision: str
    report: IntegrityReport


def _target_path(database_url: str) -> Path:
    url = make_url(database_url)
    if url.get_backend_name() != "sqlite":
        raise RestoreRefused(
            f"{url.render_as_string(hide_password=True)} is not a SQLite database; "
            "restore PostgreSQL with pg_restore"
        )
    if not url.database or url.database == ":memory:":
        raise RestoreRefused(f"{database_url} is an in-memory database: there is no file")
    path = Path(url.database)
    if not path.parent.is_dir():
        raise RestoreRefused(f"there is no folder {path.parent} for the database")
    return path


def _head_revision() -> str:
    from alembic.config import Config
    from alembic.script import ScriptDirectory

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    head = ScriptDirectory.from_config(config).get_current_head()
    assert head is not None, "the migrations have a head"
    return head


def _known_revisions() -> set[str]:
    from alembic.config import Config
    from alembic.script import ScriptDirectory

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    return {script.revision for script in ScriptDirectory.from_config(config).walk_revisions()}


def looks_open_elsewhere(database: Path) -> bool:
    """Whether another process has the SQLite database at ``database`` open.

    In WAL mode the last connection to close checkpoints the log and deletes it: so if the
    ``-wal`` file is still there after this process opened and closed the database, some
    other connection (a running server) holds it open.
    """
    if not database.exists():
        return False
    try:
        connection = sqlite3.connect(f"file:{database}?mode=rw", uri=True)
        try:
            connection.execute("SELECT count(*) FROM sqlite_master").fetchone()
        finally:
            connection.close()
    except sqlite3.DatabaseError:
        return False  # not a database SQLite can open: nobody is serving from it
    return Path(f"{database}-wal").exists()


def _stage(backup: Path, staged: Path) -> None:
    """Copy ``backup`` to ``staged`` whole, with SQLite's backup API (read-only source)."""
    staged.unlink(missing_ok=True)
    try:
        source = sqlite3.connect(f"file:{backup}?mode=ro", uri=True)
    except sqlite3.Error as exc:
        raise RestoreRefused(f"cannot open the backup {backup}: {exc}") from None
    try:
        copy = sqlite3.connect(staged)
        try:
            source.backup(copy, pages=-1)
            check = copy.execute("PRAGMA integrity_check").fetchone()[0]
        finally:
            copy.close()
    except sqlite3.Error as exc:
        raise RestoreRefused(
            f"the backup {backup} is not a readable SQLite database: {exc}"
        ) from None
    finally:
        source.close()
    if check != "ok":
        raise RestoreRefused(f"the backup {backup} fails SQLite's integrity check: {check}")


def _schema_revision(staged: Path, backup: Path) -> str:
    connection = sqlite3.connect(f"file:{staged}?mode=ro", uri=True)
    try:
        row = connection.execute("SELECT version_num FROM alembic_version").fetchone()
    except sqlite3.Error:
        row = None
    finally:
        connection.close()
    if row is None:
        raise RestoreRefused(f"the backup {backup} is not a teachlab database (no schema version)")
    revision = str(row[0])
    if revision not in _known_revisions():
        raise RestoreRefused(
            f"the backup {backup} has schema revision {revision}, which this teachlab does not "
            "know (it was made by a newer version): restore it with that version"
        )
    return revision


def _verified(staged: Path, backup: Path) -> IntegrityReport:
    engine = create_db_engine(f"sqlite:///{staged}")
    try:
        report = verify_database(engine)
    finally:
        engine.dispose()
    if not report.intact:
        first = report.findings[0]
        raise RestoreRefused(
            f"the backup {backup} fails teachlab verify ({len(report.findings)} problem(s); "
            f"the first: {first})"
        )
    return report


def _fsync_folder(folder: Path) -> None:
    descriptor = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def restore_sqlite(backup: Path, database_url: str, *, force: bool = False) -> RestoreResult:
    """Check ``backup`` and make it the live database at ``database_url``.

    Raises
    ------
    RestoreRefused
        When the backup is missing, unreadable, corrupt, of an unknown schema or fails
        ``teachlab verify``, or the live database looks open elsewhere (without ``force``).
        The live database is untouched then.
    """
    target = _target_path(database_url)
    if not backup.is_file():
        raise RestoreRefused(f"there is no backup at {backup}")
    if backup.resolve() == target.resolve():
        raise RestoreRefused(f"the backup {backup} is the live database itself")
    if not force and looks_open_elsewhere(target):
        raise RestoreRefused(
            f"the database {target} is open in another process (a running teachlab server?): "
            "stop it first, or pass --force if you are sure nothing uses it"
        )
    staged = target.with_name(f".{target.name}.restoring")
    try:
        _stage(backup, staged)
        revision = _schema_revision(staged, backup)
        if revision != _head_revision():
            migrate_to_head(f"sqlite:///{staged}")
        report = _verified(staged, backup)
        with open(staged, "rb+") as staged_file:
            os.fsync(staged_file.fileno())
        kept = None
        if target.exists():
            stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
            kept = target.with_name(f"{target.name}.before-restore-{stamp}")
            try:
                os.link(target, kept)  # the old database stays whole under another name
            except OSError:  # a file system without hard links
                shutil.copy2(target, kept)
        # A write-ahead log left by the old database would be replayed into the new one.
        for suffix in _SIDE_FILES:
            Path(f"{target}{suffix}").unlink(missing_ok=True)
        os.replace(staged, target)
        _fsync_folder(target.parent)
    finally:
        for leftover in (staged, *(Path(f"{staged}{suffix}") for suffix in _SIDE_FILES)):
            with contextlib.suppress(FileNotFoundError):
                leftover.unlink()
    return RestoreResult(backup, target, kept, revision, report)
