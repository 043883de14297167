"""Load: many participants at once against a real ``teachlab serve``, then the database.

Starts ``teachlab serve`` on loopback in a subprocess (a fresh SQLite file, or a fresh
database on a PostgreSQL server with ``--postgres``), runs ``--participants`` scripted
participants at the same time (``app.bots.scripted``: consent, a page view, all six
phases with playback, trial display, slider move, saved sliders, 10 score checks in a
guided trial, the submission), and prints requests per second and p50/p95/p99 latency per
endpoint. Then it stops the server and checks what was stored: every participant
completed with one submission per phase and no duplicate, the groups balanced
(|target - control| <= 2), every event the clients sent present, and ``teachlab
verify``'s integrity check passing. It prints whether each goal is met; it asserts
nothing about time.

    .venv/bin/python bench/load.py                       # SQLite, 1 worker
    .venv/bin/python bench/load.py --postgres URL --workers 2
    .venv/bin/python bench/load.py --think 0             # every request at once
    .venv/bin/python bench/load.py --synchronous NORMAL  # the cost of durable commits

``--think`` is the mean pause [s] before each action of a participant (exponential). The
default, 3 s, takes a participant through the whole study in about two minutes, several
times faster than a person who reads the instructions, watches each playback and weighs
where to put the via points; ``--think 1`` is a stress test at three times that pace and
0 sends every request at once. All 200 consent in the same second whatever the pace.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import secrets
import ssl
import sys
import tempfile
import time
import uuid
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import numpy as np
from sqlalchemy import create_engine, func, select, text
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session

from app.bots.live_server import LiveServer
from app.bots.scripted import ParticipantRecord, RequestLog, ScriptedParticipant
from app.db import create_db_engine
from app.models import Event, Participant, Submission
from app.services.integrity import verify_database

PHASES = 6
REQUEST_TIMEOUT_SECONDS = 120.0
ENDPOINTS = ("enrol", "me", "trajectory", "event", "draft", "score", "submit")
GOAL_P99_SCORE_MS = 50.0
GOAL_P99_SUBMIT_MS = 200.0


@contextmanager
def fresh_database(postgres_url: str | None, folder: Path) -> Iterator[str]:
    """A new empty database: a SQLite file in ``folder``, or one on the PostgreSQL server."""
    if postgres_url is None:
        yield f"sqlite:///{folder / 'load.db'}"
        return
    name = f"teachlab_load_{uuid.uuid4().hex[:12]}"
    server = create_engine(postgres_url, isolation_level="AUTOCOMMIT")
    with server.connect() as connection:
        connection.execute(text(f'CREATE DATABASE "{name}"'))
    try:
        yield make_url(postgres_url).set(database=name).render_as_string(hide_password=False)
    finally:
        with server.connect() as connection:
            connection.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        server.dispose()


async def run_participants(
    base_url: str, n: int, seed: int, think: float, run_id: str
) -> tuple[RequestLog, list[ParticipantRecord], list[BaseException], float]:
    """All ``n`` at once, each with its own connection; (log, records, failures, seconds)."""
    log = RequestLog()
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]
    # One TLS context for all: each client would otherwise load the CA bundle into one of
    # its own (88 ms of CPU a client here, 18 s for 200), though the server is plain HTTP.
    tls = ssl.create_default_context()
    clients = [
        httpx.AsyncClient(base_url=base_url, timeout=REQUEST_TIMEOUT_SECONDS, verify=tls)
        for _ in range(n)
    ]
    participants = [
        ScriptedParticipant(client, log, f"{run_id}-{k}", rng, think_seconds=think)
        for k, (client, rng) in enumerate(zip(clients, rngs, strict=True))
    ]
    started = time.perf_counter()
    try:
        outcomes = await asyncio.gather(*(p.run() for p in participants), return_exceptions=True)
    finally:
        await asyncio.gather(*(client.aclose() for client in clients))
    seconds = time.perf_counter() - started
    failures = [outcome for outcome in outcomes if isinstance(outcome, BaseException)]
    return log, [p.record for p in participants], failures, seconds


def process_group_cpu_seconds(group: int) -> float | None:
    """CPU seconds (user + system) used so far by the processes of ``group``; Linux only.

    The machine may be shared: latency then grows with the others' load, while the CPU
    the server spends per request is its own, so runs are compared by both.
    """
    proc = Path("/proc")
    if not proc.is_dir():
        return None
    ticks = os.sysconf("SC_CLK_TCK")
    total = 0
    for stat in proc.glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue  # the process ended meanwhile
        if int(fields[2]) == group:  # pgrp; then utime and stime, in clock ticks
            total += int(fields[11]) + int(fields[12])
    return total / ticks


def print_latencies(log: RequestLog, seconds: float) -> None:
    print(f"\n{log.requests} requests in {seconds:.1f} s: {log.requests / seconds:.0f} requests/s")
    print(f"{'endpoint':<12}{'requests':>10}{'p50 ms':>10}{'p95 ms':>10}{'p99 ms':>10}")
    for endpoint in ENDPOINTS:
        if log.seconds[endpoint]:
            p50, p95, p99 = log.percentiles(endpoint)
            count = len(log.seconds[endpoint])
            print(f"{endpoint:<12}{count:>10}{p50:>10.1f}{p95:>10.1f}{p99:>10.1f}")


def check_database(database_url: str, records: list[ParticipantRecord]) -> dict[str, bool]:
    """What the server stored against what the clients were told; one flag per check."""
    engine = create_db_engine(database_url)
    try:
        with Session(engine) as session:
            people = session.execute(
                select(
                    Participant.id,
                    Participant.external_id,
                    Participant.group,
                    Participant.completed_at,
                )
            ).all()
            by_external = {row.external_id: row for row in people}
            per_phase = Counter(
                session.execute(select(Submission.participant_id, Submission.phase)).all()
            )
            stored_events = {
                (participant_id, kind): count
                for participant_id, kind, count in session.execute(
                    select(Event.participant_id, Event.kind, func.count()).group_by(
                        Event.participant_id, Event.kind
                    )
                )
            }
        started = time.perf_counter()
        report = verify_database(engine)
        verify_seconds = time.perf_counter() - started
    finally:
        engine.dispose()
    groups = Counter(row.group for row in people)
    # (participant, kind, sent by the client, stored) wherever the two differ.
    missing_events = [
        (record.external_id, kind, sent, stored)
        for record in records
        if record.external_id in by_external
        for kind, sent in record.events.items()
        if (stored := stored_events.get((by_external[record.external_id].id, kind), 0)) != sent
    ]
    complete = [
        row
        for row in people
        if row.completed_at is not None
        and all(per_phase[(row.id, phase)] == 1 for phase in range(1, PHASES + 1))
    ]
    print(f"\nparticipants stored {len(people)}, completed with 6 submissions {len(complete)}")
    print(
        f"submissions stored {sum(per_phase.values())} (expected {len(records) * PHASES}), "
        f"duplicates {sum(1 for c in per_phase.values() if c > 1)}"
    )
    print(f"groups {dict(groups)}")
    print(
        f"event counts differing from what the clients sent: {len(missing_events)}"
        + (f" (first: {missing_events[0]})" if missing_events else "")
    )
    print(
        f"teachlab verify: {report.submissions} submissions recomputed, {report.events} "
        f"events checked in {verify_seconds:.1f} s: "
        + ("intact" if report.intact else f"{len(report.findings)} problems")
    )
    return {
        "every participant completed, 6 submissions each": len(complete)
        == len(records)
        == len(people),
        "no lost or duplicate submission": sum(per_phase.values()) == len(records) * PHASES
        and max(per_phase.values(), default=1) == 1,
        "groups balanced (|target - control| <= 2)": abs(groups["target"] - groups["control"]) <= 2,
        "every event present": not missing_events,
        "integrity check passes": report.intact,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--participants", type=int, default=200)
    parser.add_argument("--think", type=float, default=3.0, help="mean pause per action [s]")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--postgres",
        metavar="URL",
        default=None,
        help="a PostgreSQL server to create the database on (e.g. TEACHLAB_TEST_POSTGRES_URL)",
    )
    parser.add_argument("--workers", type=int, default=1, help="teachlab serve --workers")
    parser.add_argument(
        "--synchronous",
        choices=("FULL", "NORMAL"),
        default="FULL",
        help="SQLite's synchronous setting (TEACHLAB_SQLITE_SYNCHRONOUS); FULL is the "
        "server's (enrolments, submissions and questionnaires commit durably), NORMAL is "
        "there to measure what that costs",
    )
    args = parser.parse_args(argv)

    backend = "PostgreSQL" if args.postgres else f"SQLite synchronous={args.synchronous}"
    print(
        f"{args.participants} participants at once, think {args.think} s, {backend}, "
        f"{args.workers} worker(s), {os.cpu_count()} cores"
    )
    with (
        tempfile.TemporaryDirectory(prefix="teachlab-load-") as folder,
        fresh_database(args.postgres, Path(folder)) as database_url,
    ):
        server = LiveServer(
            database_url,
            Path(folder),
            workers=args.workers,
            env={
                "TEACHLAB_ADMIN_TOKEN": secrets.token_urlsafe(32),
                "TEACHLAB_ASSIGNMENT_SEED": str(args.seed),
                # Every participant consents from 127.0.0.1 in the same second: the enrolment
                # limit makes room for them; the other limits stay at their defaults.
                "TEACHLAB_ENROLMENTS_PER_MINUTE": str(2 * args.participants),
                "TEACHLAB_SQLITE_SYNCHRONOUS": args.synchronous,
            },
        )
        with server:
            assert server.pid is not None
            cpu_before = process_group_cpu_seconds(server.pid)
            load_before = os.getloadavg()[0]
            log, records, failures, seconds = asyncio.run(
                run_participants(
                    server.base_url, args.participants, args.seed, args.think, f"load-{args.seed}"
                )
            )
            cpu_after = process_group_cpu_seconds(server.pid)
        print_latencies(log, seconds)
        if cpu_before is not None and cpu_after is not None and log.requests:
            print(
                f"server CPU {cpu_after - cpu_before:.1f} s: "
                f"{1000 * (cpu_after - cpu_before) / log.requests:.2f} ms a request"
            )
        print(
            f"machine load (1-minute average) {load_before:.1f} at the start, "
            f"{os.getloadavg()[0]:.1f} at the end, on {os.cpu_count()} cores"
        )
        print(f"errors: {len(log.errors)}" + (f" (first: {log.errors[0]})" if log.errors else ""))
        if log.errors:
            print(f"the server's log ends:\n{server.log_tail()}")
        goals = {"no error at all": not log.errors and not failures}
        goals |= check_database(database_url, records)
        if not args.postgres and args.workers == 1:
            for endpoint, goal_ms in (("score", GOAL_P99_SCORE_MS), ("submit", GOAL_P99_SUBMIT_MS)):
                answered = bool(log.seconds[endpoint])
                goals[f"p99 {endpoint} < {goal_ms:g} ms"] = (
                    answered and log.percentiles(endpoint)[2] < goal_ms
                )
    print("\ngoals:")
    for goal, met in goals.items():
        print(f"  [{'met' if met else 'NOT MET'}] {goal}")
    return 0 if all(goals.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
