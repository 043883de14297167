"""No token or secret reaches the server's output, except the first start's sign-in link.

A real ``teachlab serve`` runs with uvicorn's access log on, and is used the way the
study uses it: the experimenter follows the printed link (the token is in its query),
mistypes a token, participants enrol and act with their tokens as cookie and Bearer
header. Then it restarts on the same database. Its standard output and error are read
back: the admin token may appear once, in the first start's message, and nothing else
secret may appear at all.
"""

from __future__ import annotations

import re
import secrets
import sys
from contextlib import AbstractContextManager
from pathlib import Path

import httpx
import pytest
from serving import ServerRun, clean_environment, free_port, running_server

from app.routes.api import PARTICIPANT_COOKIE

pytestmark = [pytest.mark.slow, pytest.mark.process]

SIGN_IN_LINK = re.compile(r"https?://\S+/admin/login\?token=(\S+)")
POINTS = [{"q": 1.0, "qd": 2.0}, {"q": -0.5, "qd": 1.0}]


def _serve(folder: Path, logs: Path) -> AbstractContextManager[ServerRun]:
    port = free_port()
    env = clean_environment(
        TEACHLAB_DATABASE_URL=f"sqlite:///{folder / 'study.db'}",
        TEACHLAB_PORT=str(port),
        TEACHLAB_LOG_LEVEL="info",  # the access log on: every request is a line
    )
    return running_server(
        [sys.executable, "-m", "app", "serve"], port=port, cwd=folder, env=env, logs=logs
    )


def _use_the_study(base_url: str, admin_token: str, guesses: list[str]) -> list[str]:
    """Sign in, mistype, enrol and act as participants; the participants' tokens."""
    with httpx.Client(base_url=base_url, timeout=30) as browser:
        signed_in = browser.get(f"/admin/login?token={admin_token}")
        assert signed_in.status_code == 303 and signed_in.headers["location"] == "/admin"
        assert browser.get("/admin").status_code == 200
        assert browser.get(f"/admin/login?token={guesses[0]}").status_code == 401
        wrong_form = browser.post(
            "/admin/login", data={"token": guesses[1]}, headers={"Origin": base_url}
        )
        assert wrong_form.status_code == 401
    tokens = []
    with httpx.Client(base_url=base_url, timeout=30) as participant:
        for _ in range(2):
            participant.cookies.clear()
            enrolled = participant.post("/api/participants", json={"consent": True})
            assert enrolled.status_code == 201
            token = enrolled.json()["token"]
            tokens.append(token)
            assert participant.cookies[PARTICIPANT_COOKIE] == token
            assert participant.get("/api/participants/me").status_code == 200
            bearer = {"Authorization": f"Bearer {token}"}
            submitted = participant.post(
                "/api/participants/me/demonstrations",
                json={"phase": 1, "points": POINTS},
                headers=bearer,
            )
            assert submitted.status_code == 201
        admin_api = httpx.get(
            f"{base_url}/api/admin/progress", headers={"Authorization": f"Bearer {admin_token}"}
        )
        assert admin_api.status_code == 200
    return tokens


def test_a_run_logs_no_token_after_the_first_start_message(tmp_path: Path) -> None:
    guesses = [f"guess-{secrets.token_hex(8)}" for _ in range(2)]
    with _serve(tmp_path, tmp_path / "first") as first:
        printed = SIGN_IN_LINK.search(first.stdout.read_text())
        assert printed is not None, first.output()
        admin_token = printed.group(1)
        participant_tokens = _use_the_study(first.base_url, admin_token, guesses)
    with _serve(tmp_path, tmp_path / "second") as second:
        relinked = httpx.get(f"{second.base_url}/admin/login?token={admin_token}")
        assert relinked.status_code == 303

    first_start_message = [
        line.strip() for line in first.stdout.read_text().splitlines() if admin_token in line
    ]
    assert first_start_message == [printed.group(0).strip()]
    everything_after = first.stderr.read_text() + second.output()
    first_output = first.output()
    for secret in [*participant_tokens, *guesses]:
        assert secret not in first_output
    for secret in [admin_token, *participant_tokens, *guesses]:
        assert secret not in everything_after
    # The access log was on: the sign-in requests are there, with their query redacted.
    assert "/admin/login?token=[redacted]" in first_output
    assert "/admin/login?token=[redacted]" in second.output()
