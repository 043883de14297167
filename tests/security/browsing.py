"""Acting as a browser does: with the participant's or the experimenter's cookie."""

from __future__ import annotations

from study_client import BASE_URL, Enrolled

from app.config import Settings
from app.routes.api import PARTICIPANT_COOKIE
from app.services.admin_auth import ADMIN_COOKIE, AdminToken

FOREIGN_ORIGIN = "https://evil.example"
SAME_ORIGIN = {"Origin": BASE_URL}


def participant_cookie(enrolled: Enrolled) -> dict[str, str]:
    """Headers of a browser that holds the participant's cookie (and no Bearer header)."""
    return {"Cookie": f"{PARTICIPANT_COOKIE}={enrolled.token}"}


def admin_cookie(settings: Settings) -> dict[str, str]:
    """Headers of the experimenter's signed-in browser."""
    assert settings.admin_token is not None
    token = AdminToken(settings.admin_token.get_secret_value(), "environment")
    return {"Cookie": f"{ADMIN_COOKIE}={token.issue_session()}"}
