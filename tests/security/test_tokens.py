"""Tokens are unguessable: drawn from ``secrets``, at least 128 bits, never repeated.

The participant's token and the generated admin token are the only credentials. Each is
checked from its value (URL-safe base64 of at least 16 random bytes) and from its source:
the code is made to draw from a recording stand-in of ``secrets`` and must hand out
exactly what it drew.
"""

from __future__ import annotations

import base64
import math
import re
import secrets
from collections import Counter
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker
from study_client import enrol

import app
from app.config import Settings
from app.services import admin_auth, participants

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend

MIN_BITS = 128
URL_SAFE = re.compile(r"^[A-Za-z0-9_-]+$")
APP_DIR = Path(app.__file__).resolve().parent
# Kept before any test replaces it: the stand-in draws from the real one.
REAL_TOKEN_URLSAFE = secrets.token_urlsafe


def random_bits(token: str) -> int:
    """Bits of a URL-safe base64 token (``secrets.token_urlsafe`` output)."""
    assert URL_SAFE.match(token), token
    raw = base64.urlsafe_b64decode(token + "=" * (-len(token) % 4))
    return 8 * len(raw)


class RecordingSecrets:
    """Stands in for ``token_urlsafe``: really draws from ``secrets``, records each value."""

    def __init__(self) -> None:
        self.drawn: list[str] = []
        self.sizes: list[int | None] = []

    def token_urlsafe(self, nbytes: int | None = None) -> str:
        value = REAL_TOKEN_URLSAFE(nbytes)
        self.sizes.append(nbytes)
        self.drawn.append(value)
        return value


def test_participant_tokens_come_from_secrets(
    client: TestClient, db: sessionmaker[Session], monkeypatch: pytest.MonkeyPatch
) -> None:
    recorder = RecordingSecrets()
    monkeypatch.setattr(participants.secrets, "token_urlsafe", recorder.token_urlsafe)
    tokens = [enrol(client, db).token for _ in range(3)]
    assert tokens == recorder.drawn
    assert all(size is not None and size * 8 >= MIN_BITS for size in recorder.sizes)


def test_participant_tokens_have_at_least_128_bits_and_never_repeat(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    tokens = [enrol(client, db).token for _ in range(40)]
    assert len(set(tokens)) == len(tokens)
    assert min(random_bits(token) for token in tokens) >= MIN_BITS
    # Every symbol of the 64-letter alphabet is about equally likely: over 40 tokens of
    # 43 symbols, no symbol comes near dominating (a counter or a timestamp would).
    symbols = Counter("".join(tokens))
    assert len(symbols) > 48
    assert max(symbols.values()) < 5 * sum(symbols.values()) / 64


def test_the_generated_admin_token_comes_from_secrets_with_at_least_128_bits(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    recorder = RecordingSecrets()
    monkeypatch.setattr(admin_auth.secrets, "token_urlsafe", recorder.token_urlsafe)
    settings = Settings(database_url=f"sqlite:///{tmp_path / 'study.db'}")
    token = admin_auth.load_admin_token(settings, cwd=tmp_path)
    assert token.source == "generated"
    assert [token.value] == recorder.drawn
    assert random_bits(token.value) >= MIN_BITS


def test_completion_codes_are_drawn_from_secrets() -> None:
    # Not a credential (the recruiter's site shows it back), but a guessable code would let
    # someone claim payment without taking part: 10 symbols of 32 are 50 bits.
    from app.services import protocol

    codes = {protocol.new_completion_code() for _ in range(200)}
    assert len(codes) == 200
    bits = protocol.COMPLETION_CODE_LENGTH * math.log2(len(protocol.COMPLETION_CODE_ALPHABET))
    assert bits >= 50


def test_no_module_draws_secrets_from_the_random_module() -> None:
    # `random` is a Mersenne Twister: its outputs can be predicted from earlier ones.
    users = [
        path.relative_to(APP_DIR).as_posix()
        for path in APP_DIR.rglob("*.py")
        if re.search(r"^\s*(import random\b|from random import)", path.read_text(), re.M)
    ]
    assert users == []
