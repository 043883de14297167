"""A pilot of the study: bots take part through the real HTTP API, then the analysis runs.

Against a fresh temporary database by default (the app in-process behind httpx's
ASGITransport, migrated to head first, its assignment seeded by the pilot's seed), or
against a running server by URL. Bots consent one after another, so the permuted-block
assignment sees them in the same order on every run; then they work through their phases
concurrently. What the server stored is read back through the experimenter's export
(``/api/admin/export/...``), the path a lab's own data takes, and analysed.
"""

from __future__ import annotations

import asyncio
import csv
import io
import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
from pydantic import SecretStr

from app.analysis import SubmissionRecord, parse_submissions_csv
from app.bots.http import HttpSession, Playbacks, checked, send
from app.bots.session import bot_seeds, take_part
from app.bots.teachers import TeacherFactory
from app.teaching import Skill, get_skill

IN_PROCESS_BASE_URL = "http://pilot.invalid"
REQUEST_TIMEOUT_SECONDS = 120.0
"""A submission runs two 30,000-step rollouts; many at once on a small machine take a while."""


@dataclass(frozen=True)
class PilotData:
    """What a pilot's bots did and what the server stored for them.

    Attributes
    ----------
    records : list of SubmissionRecord
        The bots' submissions as exported by the server.
    external_ids : list of str
        The bots' recruiter ids, in order of consent.
    score_checks : int
        The score requests all bots made.
    seconds : float
        Wall time of the bots' part.
    """

    records: list[SubmissionRecord]
    external_ids: list[str]
    score_checks: int
    seconds: float


async def drive_bots(
    client: httpx.AsyncClient,
    teacher: TeacherFactory,
    n_participants: int,
    seed: int,
    run_id: str,
    concurrency: int = 8,
    progress: Callable[[int], None] | None = None,
    skills: Callable[[str], Skill] = get_skill,
) -> tuple[list[str], int]:
    """Take ``n_participants`` bots through the study behind ``client``.

    Returns the bots' external ids (``{run_id}-{k}``) and the number of score checks made.
    At most ``concurrency`` bots are between consent and completion at once. ``skills``
    finds the study's skills by name (for the actions the bots aim at).
    """
    playbacks = Playbacks(client)
    seeds = bot_seeds(seed, n_participants)
    external_ids = [f"{run_id}-{index + 1}" for index in range(n_participants)]
    # The server draws the teachers' noise over HTTP, so each bot's own noise stream is free
    # to answer the study's questionnaires.
    sessions = [
        await HttpSession.join(client, eid, playbacks, np.random.default_rng(noise_seed), skills)
        for eid, (_, noise_seed) in zip(external_ids, seeds, strict=True)
    ]
    limit = asyncio.Semaphore(concurrency)

    async def one(session: HttpSession, teacher_seed: np.random.SeedSequence) -> int:
        async with limit:
            checks = await take_part(teacher(teacher_seed), session)
        if progress is not None:
            progress(1)
        return checks

    teacher_seeds = [teacher_seed for teacher_seed, _ in seeds]
    checks = await asyncio.gather(
        *(one(session, s) for session, s in zip(sessions, teacher_seeds, strict=True))
    )
    return external_ids, sum(checks)


async def exported_records(
    client: httpx.AsyncClient, admin_token: str, external_ids: list[str]
) -> list[SubmissionRecord]:
    """The stored submissions of the participants ``external_ids``, via the admin export."""
    auth = {"Authorization": f"Bearer {admin_token}"}
    participants = checked(
        await send(client, "GET", "/api/admin/export/participants.csv", headers=auth), 200
    )
    wanted = set(external_ids)
    ids = {
        row["participant_id"]
        for row in csv.DictReader(io.StringIO(participants.text))
        if row.get("external_id") in wanted
    }
    submissions = checked(
        await send(client, "GET", "/api/admin/export/submissions.csv", headers=auth), 200
    )
    records = parse_submissions_csv(io.StringIO(submissions.text), "submissions.csv")
    return [record for record in records if record.participant_id in ids]


async def pilot_over_http(
    client: httpx.AsyncClient,
    admin_token: str,
    teacher: TeacherFactory,
    n_participants: int,
    seed: int,
    concurrency: int = 8,
    progress: Callable[[int], None] | None = None,
    skills: Callable[[str], Skill] = get_skill,
) -> PilotData:
    """Run the bots against ``client``'s server and read back what it stored."""
    run_id = f"pilot-{seed}-{secrets.token_hex(4)}"
    started = time.perf_counter()
    external_ids, checks = await drive_bots(
        client, teacher, n_participants, seed, run_id, concurrency, progress, skills
    )
    seconds = time.perf_counter() - started
    records = await exported_records(client, admin_token, external_ids)
    return PilotData(records, external_ids, checks, seconds)


def run_pilot(
    teacher: TeacherFactory,
    n_participants: int,
    seed: int,
    *,
    url: str | None = None,
    admin_token: str | None = None,
    work_dir: Path | None = None,
    concurrency: int = 8,
    progress: Callable[[int], None] | None = None,
    day_seconds: float | None = None,
) -> PilotData:
    """Run a pilot in-process on a fresh database in ``work_dir``, or against ``url``.

    ``admin_token`` is needed with ``url`` to read the results back; in-process the pilot
    makes its own. ``day_seconds`` (in-process only) makes each day of the study's
    return-visit delays last that many seconds, so that the bots' breaks between sessions
    are waited out in moments.

    Raises
    ------
    ValueError
        When ``url`` is given without ``admin_token``, or neither ``url`` nor ``work_dir``,
        or ``day_seconds`` with ``url``.
    """
    if url is not None:
        if day_seconds is not None:
            raise ValueError("day_seconds shortens an in-process pilot's delays, not a server's")
        if not admin_token:
            raise ValueError("a pilot against a server needs its admin token to read results")
        return asyncio.run(
            _against_url(url, admin_token, teacher, n_participants, seed, concurrency, progress)
        )
    if work_dir is None:
        raise ValueError("an in-process pilot needs a folder for its database")
    return asyncio.run(
        _in_process(work_dir, teacher, n_participants, seed, concurrency, progress, day_seconds)
    )


async def _against_url(
    url: str,
    admin_token: str,
    teacher: TeacherFactory,
    n_participants: int,
    seed: int,
    concurrency: int,
    progress: Callable[[int], None] | None,
) -> PilotData:
    limits = httpx.Limits(max_connections=concurrency + 2)
    async with httpx.AsyncClient(
        base_url=url, timeout=REQUEST_TIMEOUT_SECONDS, limits=limits
    ) as client:
        return await pilot_over_http(
            client, admin_token, teacher, n_participants, seed, concurrency, progress
        )


async def _in_process(
    work_dir: Path,
    teacher: TeacherFactory,
    n_participants: int,
    seed: int,
    concurrency: int,
    progress: Callable[[int], None] | None,
    day_seconds: float | None = None,
) -> PilotData:
    from app.config import get_settings
    from app.db import migrate_to_head
    from app.design import design_from_settings
    from app.main import create_app
    from app.session_design import with_day_seconds

    work_dir.mkdir(parents=True, exist_ok=True)
    database_url = f"sqlite:///{work_dir / 'pilot.db'}"
    admin_token = secrets.token_urlsafe(32)
    settings = get_settings().model_copy(
        update={
            "database_url": database_url,
            "admin_token": SecretStr(admin_token),
            "assignment_seed": seed,
        }
    )
    migrate_to_head(database_url)
    design = design_from_settings(settings.study_file)
    if day_seconds is not None:
        design = with_day_seconds(design, day_seconds)
    app = create_app(settings, design)
    try:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(
            transport=transport, base_url=IN_PROCESS_BASE_URL, timeout=REQUEST_TIMEOUT_SECONDS
        ) as client:
            return await pilot_over_http(
                client,
                admin_token,
                teacher,
                n_participants,
                seed,
                concurrency,
                progress,
                skills=design.skill,
            )
    finally:
        app.state.engine.dispose()
