"""The admin token: from the environment or generated once, kept private, never logged."""

from __future__ import annotations

import logging
import os
import stat
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from app.config import Settings
from app.services import admin_auth
from app.services.admin_auth import (
    SESSION_MAX_AGE_SECONDS,
    TOKEN_FILE_NAME,
    AdminToken,
    AdminTokenError,
    RedactTokenFilter,
    SlidingWindowLimiter,
    announce_admin_token,
    load_admin_token,
    token_file_path,
)


@pytest.fixture(autouse=True)
def _fresh_cache() -> None:
    # Each test plays a fresh process start.
    admin_auth._load.cache_clear()


def _settings(tmp_path: Path, token: str | None = None) -> Settings:
    return Settings(database_url=f"sqlite:///{tmp_path / 'data' / 'study.db'}", admin_token=token)


def test_first_start_generates_a_private_token_file_beside_the_database(tmp_path: Path) -> None:
    token = load_admin_token(_settings(tmp_path), cwd=tmp_path)
    path = tmp_path / "data" / TOKEN_FILE_NAME
    assert token.source == "generated"
    assert token.path == path
    assert path.read_text().strip() == token.value
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    # secrets.token_urlsafe(32): 32 random bytes, 43 url-safe characters, 256 bits.
    assert len(token.value) >= 43
    assert not list(path.parent.glob(f".{TOKEN_FILE_NAME}.*")), "temporary file left behind"


def test_a_restart_reads_the_same_token_from_its_file(tmp_path: Path) -> None:
    first = load_admin_token(_settings(tmp_path), cwd=tmp_path)
    admin_auth._load.cache_clear()
    again = load_admin_token(_settings(tmp_path), cwd=tmp_path)
    assert again.value == first.value
    assert again.source == "file"


def test_two_databases_get_two_different_tokens(tmp_path: Path) -> None:
    a = load_admin_token(Settings(database_url=f"sqlite:///{tmp_path}/a/x.db"), cwd=tmp_path)
    b = load_admin_token(Settings(database_url=f"sqlite:///{tmp_path}/b/x.db"), cwd=tmp_path)
    assert a.value != b.value


def test_the_environment_token_wins_and_no_file_is_written(tmp_path: Path) -> None:
    token = load_admin_token(_settings(tmp_path, "from-the-environment"), cwd=tmp_path)
    assert token.value == "from-the-environment"
    assert token.source == "environment"
    assert not (tmp_path / "data" / TOKEN_FILE_NAME).exists()


@pytest.mark.parametrize(
    "url", ["postgresql+psycopg://u:p@localhost/study", "sqlite://", "sqlite:///:memory:"]
)
def test_a_database_without_a_file_keeps_the_token_in_the_working_directory(
    tmp_path: Path, url: str
) -> None:
    assert token_file_path(url, cwd=tmp_path) == tmp_path / TOKEN_FILE_NAME


def test_a_relative_sqlite_path_is_resolved_against_the_working_directory(tmp_path: Path) -> None:
    assert token_file_path("sqlite:///./db/s.db", cwd=tmp_path) == tmp_path / "db" / TOKEN_FILE_NAME


def test_processes_starting_together_agree_on_one_token(tmp_path: Path) -> None:
    path = tmp_path / TOKEN_FILE_NAME
    with ThreadPoolExecutor(8) as pool:
        written = list(pool.map(lambda _: admin_auth._create_token_file(path), range(8)))
    winners = [value for value in written if value is not None]
    assert len(winners) == 1
    assert path.read_text().strip() == winners[0]


def test_an_empty_token_file_is_reported_not_accepted(tmp_path: Path) -> None:
    path = tmp_path / "data" / TOKEN_FILE_NAME
    path.parent.mkdir()
    path.write_text("\n")
    with pytest.raises(AdminTokenError, match="is empty"):
        load_admin_token(_settings(tmp_path), cwd=tmp_path)


def test_the_sign_in_link_is_printed_only_when_the_token_is_new(tmp_path: Path) -> None:
    token = load_admin_token(_settings(tmp_path), cwd=tmp_path)
    first = announce_admin_token(token, "http://127.0.0.1:8000/")
    assert f"http://127.0.0.1:8000/admin/login?token={token.value}" in first
    admin_auth._load.cache_clear()
    later = announce_admin_token(load_admin_token(_settings(tmp_path), cwd=tmp_path), "http://h:1")
    assert token.value not in later
    assert "http://h:1/admin/login" in later
    assert str(token.path) in later


def test_the_token_is_not_in_its_repr() -> None:
    assert "s3cret-value" not in repr(AdminToken("s3cret-value", "environment"))


def test_matches_only_the_exact_token() -> None:
    token = AdminToken("correct-horse", "environment")
    assert token.matches("correct-horse")
    for wrong in ("", None, "correct-hors", "correct-horse ", "CORRECT-HORSE"):
        assert not token.matches(wrong)


def test_a_session_is_valid_for_twelve_hours_and_bound_to_the_token() -> None:
    token = AdminToken("one-token", "environment")
    issued = 1_700_000_000
    cookie = token.issue_session(now=issued)
    assert token.session_is_valid(cookie, now=issued + SESSION_MAX_AGE_SECONDS)
    assert not token.session_is_valid(cookie, now=issued + SESSION_MAX_AGE_SECONDS + 1)
    assert not token.session_is_valid(cookie, now=issued - 10)
    assert not AdminToken("another-token", "environment").session_is_valid(cookie, now=issued)
    assert "one-token" not in cookie


def test_a_forged_session_is_refused() -> None:
    token = AdminToken("one-token", "environment")
    issued = 1_700_000_000
    prefix, stamp, session_id, mac = token.issue_session(now=issued).split(".")
    # Moving the issue time forward (to extend the session) breaks the MAC, and so does
    # giving the session another id (to dodge its sign-out).
    assert not token.session_is_valid(
        f"{prefix}.{int(stamp) + 3600}.{session_id}.{mac}", now=issued
    )
    assert not token.session_is_valid(f"{prefix}.{stamp}.{session_id}x.{mac}", now=issued)
    for forged in (
        "",
        "v2",
        "v2.abc.def.ghi",
        f"v2.{stamp}.{session_id}.{'0' * 64}",
        f"v2.{stamp}..{mac}",
        f"v1.{stamp}.{mac}",  # the earlier format, which could not be signed out
        f"v3.{stamp}.{session_id}.{mac}",
    ):
        assert not token.session_is_valid(forged, now=issued)
    # Every session has an id of its own.
    assert token.issue_session(now=issued).split(".")[2] != session_id


def test_the_log_filter_removes_tokens_from_uvicorn_access_lines() -> None:
    record = logging.LogRecord(
        "uvicorn.access",
        logging.INFO,
        __file__,
        1,
        '%s - "%s %s HTTP/%s" %d',
        ("127.0.0.1:5000", "GET", "/admin/login?token=abc123SECRET&next=%2Fadmin", "1.1", 303),
        None,
    )
    RedactTokenFilter().filter(record)
    line = record.getMessage()
    assert "abc123SECRET" not in line
    assert "/admin/login?token=[redacted]&next=%2Fadmin" in line


def test_the_limiter_allows_max_attempts_per_window_per_key() -> None:
    now = [0.0]
    limiter = SlidingWindowLimiter(3, 60.0, clock=lambda: now[0])
    assert [limiter.hit("a") for _ in range(3)] == [None, None, None]
    assert limiter.hit("a") == pytest.approx(60.0)
    assert limiter.hit("b") is None, "another client is not limited"
    now[0] = 60.0
    assert limiter.hit("a") is None, "the window slid past the first attempts"


def test_the_limiter_forgets_idle_clients_instead_of_growing() -> None:
    now = [0.0]
    limiter = SlidingWindowLimiter(1, 10.0, clock=lambda: now[0], max_keys=100)
    for i in range(1000):
        now[0] = float(i)
        limiter.hit(f"client-{i}")
    assert len(limiter._attempts) <= 100


def test_token_file_is_not_world_readable_even_with_a_lax_umask(tmp_path: Path) -> None:
    old = os.umask(0)
    try:
        token = load_admin_token(_settings(tmp_path), cwd=tmp_path)
    finally:
        os.umask(old)
    assert token.path is not None
    assert stat.S_IMODE(token.path.stat().st_mode) == 0o600
