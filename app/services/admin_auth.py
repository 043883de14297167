"""The experimenter's credential: the admin token and the browser session it signs.

The token is ``TEACHLAB_ADMIN_TOKEN`` or, when that is unset, a random token generated at
the first start and kept in a file readable only by its owner beside the database, so
that every worker process and every restart agrees on it. The browser exchanges it once
for a session cookie; the cookie carries no token, only its issue time, a random session
id and an HMAC-SHA256 of both keyed by the token, so changing the token signs every browser
out. Signing out ends the one session on the server too (``app.services.admin_sessions``),
so a copy of its cookie opens nothing afterwards.
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import os
import re
import secrets
import tempfile
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Literal

from sqlalchemy.engine import make_url

from app.config import Settings

ADMIN_COOKIE = "teachlab_admin"
TOKEN_FILE_NAME = "teachlab-admin-token"
SESSION_MAX_AGE_SECONDS = 12 * 3600
# 32 bytes from `secrets`: 256 bits, well beyond the 128 bits the security review asks for.
TOKEN_BYTES = 32

TokenSource = Literal["environment", "file", "generated"]

# v2 added the session id; a v1 cookie (no id, so it could not be signed out) is refused.
_SESSION_PREFIX = "v2"
SESSION_ID_BYTES = 16


class AdminTokenError(Exception):
    """The stored admin token cannot be read or created (the message says where and why)."""


@dataclass(frozen=True)
class AdminToken:
    """The one secret that opens every experimenter page and endpoint.

    Parameters
    ----------
    value : str
        The token itself; it never appears in ``repr`` and is never logged.
    source : {"environment", "file", "generated"}
        Where it came from: ``TEACHLAB_ADMIN_TOKEN``, a file of an earlier start, or
        generated just now (the only case in which the sign-in link is printed).
    path : Path or None
        The token file, when the token lives in one.
    """

    value: str = field(repr=False)
    source: TokenSource
    path: Path | None = None

    def matches(self, candidate: str | None) -> bool:
        """Whether ``candidate`` is the token, compared in constant time."""
        if not candidate:
            return False
        return hmac.compare_digest(candidate.encode(), self.value.encode())

    def _session_mac(self, issued_at: int, session_id: str) -> str:
        # A key derived from the token rather than the token itself, so a session cookie
        # and the token are never interchangeable.
        key = hashlib.sha256(b"teachlab admin session key\0" + self.value.encode()).digest()
        message = f"{_SESSION_PREFIX}.{issued_at}.{session_id}".encode()
        return hmac.new(key, message, hashlib.sha256).hexdigest()

    def issue_session(self, now: float | None = None) -> str:
        """A new session cookie ``v2.<issued_at>.<session id>.<HMAC-SHA256(key, the rest)>``.

        The random session id lets one session be ended (signed out) and not the others.
        """
        issued_at = int(time.time() if now is None else now)
        session_id = secrets.token_urlsafe(SESSION_ID_BYTES)
        mac = self._session_mac(issued_at, session_id)
        return f"{_SESSION_PREFIX}.{issued_at}.{session_id}.{mac}"

    def session_id_of(self, cookie: str | None, now: float | None = None) -> str | None:
        """The id of the session in ``cookie`` if :meth:`issue_session` made it less than
        12 hours ago, else None. Whether it has been signed out is for the caller to ask
        (``app.services.admin_sessions``)."""
        if not cookie:
            return None
        parts = cookie.split(".")
        if len(parts) != 4 or parts[0] != _SESSION_PREFIX or not parts[1].isdigit():
            return None
        issued_at, session_id, mac = int(parts[1]), parts[2], parts[3]
        age = (time.time() if now is None else now) - issued_at
        if not 0 <= age <= SESSION_MAX_AGE_SECONDS or not session_id:
            return None
        if not hmac.compare_digest(mac, self._session_mac(issued_at, session_id)):
            return None
        return session_id

    def session_is_valid(self, cookie: str | None, now: float | None = None) -> bool:
        """Whether ``cookie`` holds a session of this token younger than 12 hours."""
        return self.session_id_of(cookie, now) is not None


def token_file_path(database_url: str, cwd: Path | None = None) -> Path:
    """Where a generated token is kept: beside a SQLite file, else in the working directory."""
    base = Path.cwd() if cwd is None else cwd
    url = make_url(database_url)
    database = url.database or ""
    is_file = (
        url.get_backend_name() == "sqlite"
        and database not in ("", ":memory:")
        and not database.startswith("file:")
    )
    if is_file:
        return (base / Path(database)).resolve().parent / TOKEN_FILE_NAME
    return base / TOKEN_FILE_NAME


def _read_token_file(path: Path) -> str:
    try:
        value = path.read_text(encoding="utf-8").strip()
    except OSError as exc:
        raise AdminTokenError(f"cannot read the admin token file {path}: {exc.strerror}") from None
    if not value:
        raise AdminTokenError(
            f"the admin token file {path} is empty; delete it to generate a new token"
        )
    return value


def _create_token_file(path: Path) -> str | None:
    """Write a fresh token to ``path`` with mode 0600; None when another process won the race.

    The token is written to a private temporary file first and then hard-linked into place,
    so a concurrent reader never sees a half-written file and two workers starting at once
    agree on one token.
    """
    value = secrets.token_urlsafe(TOKEN_BYTES)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{TOKEN_FILE_NAME}.", dir=path.parent)
    except OSError as exc:
        raise AdminTokenError(
            f"cannot create the admin token file in {path.parent}: {exc.strerror}"
        ) from None
    try:
        # mkstemp already creates the file with mode 0600; chmod guards against odd umasks.
        os.fchmod(fd, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(value + "\n")
            handle.flush()
            os.fsync(handle.fileno())
        try:
            os.link(tmp_name, path)
        except FileExistsError:
            return None
    finally:
        os.unlink(tmp_name)
    return value


def _configured_token(settings: Settings) -> str | None:
    if settings.admin_token is None:
        return None
    return settings.admin_token.get_secret_value() or None


@lru_cache(maxsize=16)
def _load(env_token: str | None, database_url: str, cwd: Path) -> AdminToken:
    if env_token is not None:
        return AdminToken(env_token, "environment")
    path = token_file_path(database_url, cwd)
    if path.exists():
        return AdminToken(_read_token_file(path), "file", path)
    created = _create_token_file(path)
    if created is None:
        return AdminToken(_read_token_file(path), "file", path)
    return AdminToken(created, "generated", path)


def load_admin_token(settings: Settings, cwd: Path | None = None) -> AdminToken:
    """The admin token: ``TEACHLAB_ADMIN_TOKEN``, else its file, else generated into its file.

    Read once per process for a given database and working directory: the first call
    of a fresh installation generates the token (``source == "generated"``) and every
    later call returns that same object.
    """
    return _load(
        _configured_token(settings), settings.database_url, Path.cwd() if cwd is None else cwd
    )


def local_base_url(host: str, port: int) -> str:
    """The server's address for a link; a wildcard bind is reached on 127.0.0.1."""
    if host in {"", "0.0.0.0", "::"}:
        host = "127.0.0.1"
    if ":" in host:
        host = f"[{host}]"
    return f"http://{host}:{port}"


def sign_in_link(base_url: str, token: AdminToken) -> str:
    """The link that signs a browser in, as Jupyter prints it."""
    return f"{base_url.rstrip('/')}/admin/login?token={token.value}"


def announce_admin_token(token: AdminToken, base_url: str) -> str:
    """The console message of a start: the sign-in link only when the token is new.

    After the first start the token is never shown again; the message says where it is.
    """
    login = f"{base_url.rstrip('/')}/admin/login"
    if token.source == "generated":
        return (
            "teachlab: a new experimenter token was generated and saved in "
            f"{token.path} (readable only by you). Sign in with this link "
            f"(shown only now):\n    {sign_in_link(base_url, token)}"
        )
    if token.source == "file":
        return f"teachlab: experimenter sign-in at {login} with the token in {token.path}"
    return f"teachlab: experimenter sign-in at {login} with TEACHLAB_ADMIN_TOKEN"


_TOKEN_IN_URL = re.compile(r"(token=)[^&\s\"]+")


def redact_tokens(text: str) -> str:
    """``text`` with every ``token=...`` query value replaced by ``token=[redacted]``."""
    return _TOKEN_IN_URL.sub(r"\1[redacted]", text)


class RedactTokenFilter(logging.Filter):
    """Removes ``token=...`` from log records, so the sign-in link never reaches a log.

    Uvicorn's access log writes the request path with its query string as one of the
    record's arguments; the filter rewrites the message and every string argument.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = redact_tokens(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(
                redact_tokens(arg) if isinstance(arg, str) else arg for arg in record.args
            )
        return True


def install_log_redaction(
    logger_names: tuple[str, ...] = ("uvicorn.access", "uvicorn.error"),
) -> None:
    """Add :class:`RedactTokenFilter` to the server's loggers (once per logger)."""
    for name in logger_names:
        logger = logging.getLogger(name)
        if not any(isinstance(f, RedactTokenFilter) for f in logger.filters):
            logger.addFilter(RedactTokenFilter())


class SlidingWindowLimiter:
    """At most ``max_attempts`` per key within any ``window_seconds``.

    Parameters
    ----------
    max_attempts : int
        Attempts allowed in a window.
    window_seconds : float
        Length of the sliding window.
    clock : callable
        Monotonic time in seconds (injectable for tests).
    max_keys : int
        Keys tracked at most; idle keys are dropped first, so a flood of addresses cannot
        grow memory without bound.
    """

    def __init__(
        self,
        max_attempts: int,
        window_seconds: float,
        clock: Callable[[], float] = time.monotonic,
        max_keys: int = 10_000,
    ) -> None:
        self.max_attempts = max_attempts
        self.window_seconds = window_seconds
        self.clock = clock
        self.max_keys = max_keys
        self._attempts: dict[str, deque[float]] = {}

    def hit(self, key: str) -> float | None:
        """Record an attempt; return None when allowed, else the seconds until one is."""
        now = self.clock()
        horizon = now - self.window_seconds
        attempts = self._attempts.get(key)
        if attempts is None:
            if len(self._attempts) >= self.max_keys:
                self._forget_idle(horizon)
            attempts = self._attempts[key] = deque()
        while attempts and attempts[0] <= horizon:
            attempts.popleft()
        if len(attempts) >= self.max_attempts:
            return attempts[0] + self.window_seconds - now
        attempts.append(now)
        return None

    def _forget_idle(self, horizon: float) -> None:
        idle = [key for key, times in self._attempts.items() if not times or times[-1] <= horizon]
        for key in idle:
            del self._attempts[key]
        if len(self._attempts) >= self.max_keys:
            # Every tracked client is active: forget the one seen least recently.
            oldest = min(self._attempts, key=lambda key: self._attempts[key][-1])
            del self._attempts[oldest]
