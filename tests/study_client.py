"""Acting as participants through the API, and via points written from SPEC section 2.

The index here is computed from the formula, not by app.teaching, so the tests check the
server against the specification rather than against itself.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import dataclass
from urllib.parse import urljoin

from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from app.config import Settings
from app.db import get_session
from app.main import create_app
from app.models import Participant
from app.services.participants import hash_token

BASE_URL = "http://testserver"
V_MAX = 5.0
# (pi/2, V) and (-pi/2, V): the box's maximum, |det Phibar| = 1 (SPEC section 2).
BEST = [{"q": math.pi / 2, "qd": V_MAX}, {"q": -math.pi / 2, "qd": V_MAX}]
ORDINARY = [{"q": 1.2, "qd": -0.5}, {"q": -0.3, "qd": 2.5}]
# Five via points of the arm inside its reach (SPEC section 6), Phi of full rank.
ARM_ORDINARY = [
    {"px": 1.2, "py": 0.4, "pxd": 0.5, "pyd": -0.2},
    {"px": 0.3, "py": 1.5, "pxd": -0.4, "pyd": 0.8},
    {"px": 0.9, "py": 0.9, "pxd": 1.0, "pyd": 0.3},
    {"px": 0.2, "py": 0.2, "pxd": -1.2, "pyd": -0.6},
    {"px": 1.6, "py": 1.0, "pxd": 0.1, "pyd": 1.4},
]


def ordinary_points(robot: str, count: int) -> list[dict[str, float]]:
    """``count`` ordinary via points of ``robot`` inside its default domain."""
    pool = ARM_ORDINARY if robot == "arm" else ORDINARY
    return [pool[i % len(pool)] for i in range(count)]


def app_on(settings: Settings, engine: Engine) -> FastAPI:
    """A new app (as after a server restart) whose requests use ``engine``."""
    application = create_app(settings)

    def session_on_engine() -> Iterator[Session]:
        with Session(engine, expire_on_commit=False) as request_session:
            yield request_session

    application.dependency_overrides[get_session] = session_on_engine
    return application


def spec_score(points: list[dict[str, float]], v_max: float = V_MAX) -> float:
    """100 |det Phibar| with phibar(x) = (sin q, qd / V) / sqrt(2), for two points."""
    (a, b), (c, d) = (
        (math.sin(p["q"]) / math.sqrt(2), p["qd"] / v_max / math.sqrt(2)) for p in points
    )
    return 100 * abs(a * d - b * c)


@dataclass(frozen=True)
class Enrolled:
    """A consenting participant, as their browser would hold them."""

    token: str
    participant_id: int
    group: str

    @property
    def headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"}


def enrol(
    client: TestClient, db: sessionmaker[Session], external_id: str | None = None
) -> Enrolled:
    """Enrol one participant through the API, without keeping their cookie in ``client``."""
    response = client.post("/api/participants", json={"external_id": external_id, "consent": True})
    assert response.status_code == 201, response.text
    client.cookies.clear()
    token = response.json()["token"]
    with db() as session:
        participant = session.query(Participant).filter_by(token_hash=hash_token(token)).one()
    return Enrolled(token=token, participant_id=participant.id, group=participant.group)


def enrol_in_group(client: TestClient, db: sessionmaker[Session], group: str) -> Enrolled:
    """Enrol participants until one lands in ``group`` (one block always holds every group)."""
    for _ in range(client.app.state.design.block_size):  # type: ignore[attr-defined]
        enrolled = enrol(client, db)
        if enrolled.group == group:
            return enrolled
    raise AssertionError(f"no participant assigned to {group!r} within one block")


def submit(
    client: TestClient, enrolled: Enrolled, phase: int, points: list[dict[str, float]]
) -> dict:
    response = client.post(
        "/api/participants/me/demonstrations",
        json={"phase": phase, "points": points},
        headers=enrolled.headers,
    )
    assert response.status_code == 201, response.text
    return response.json()


def enrol_directly(database_url: str, count: int, assignment_seed: int) -> list[int]:
    """Enrol ``count`` participants through the service, on a connection of our own.

    Run in several processes at once to show that no two arrivals share a slot.
    """
    from app.db import create_db_engine, utcnow
    from app.design import default_design
    from app.services.participants import create_participant

    engine = create_db_engine(database_url)
    ids = []
    try:
        for _ in range(count):
            with Session(engine, expire_on_commit=False) as session:
                enrolment = create_participant(
                    session,
                    default_design(),
                    assignment_seed=assignment_seed,
                    external_id=None,
                    recruiter_params={},
                    now=utcnow(),
                )
                ids.append(enrolment.participant.id)
    finally:
        engine.dispose()
    return ids


def page_scripts(client: TestClient, html: str, fetched: dict[str, str]) -> str:
    """The text of every module script a page loads, with the modules they import
    (``fetched`` keeps each script once over the pages of a test)."""
    loaded: set[str] = set()
    queue = re.findall(r'<script type="module" src="([^"]+)"', html)
    while queue:
        url = queue.pop()
        if url in loaded:
            continue
        loaded.add(url)
        if url not in fetched:
            fetched[url] = client.get(url).text
        queue += [urljoin(url, name) for name in re.findall(r'from "(\./[^"]+)"', fetched[url])]
    return "\n".join(fetched[url] for url in sorted(loaded))
