"""Per endpoint: the server's CPU and how long it holds SQLite's write lock, in-process.

``bench/load.py`` gives latencies, which on a shared machine follow the others' load as
much as teachlab's. What the server itself spends does not: this runs the same
scripted participants (``app.bots.scripted``, no pauses) one after the other against the
app in this process (httpx's ASGI transport, a fresh SQLite file), and prints for each
endpoint the CPU a request costs (``time.process_time`` around the app; nothing else
runs meanwhile), the SQL statements it sends and how long it holds the write lock (from
BEGIN IMMEDIATE to its COMMIT or ROLLBACK). With one writer at a time the write lock is
what requests queue for: under load a request waits about the queue's length times the
hold, so a change that shortens the hold shortens the tail of every write.

    .venv/bin/python bench/endpoints.py                  # 20 participants
    .venv/bin/python bench/endpoints.py --participants 50

The first fifth of each endpoint's requests is left out of the CPU mean (caches warming).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import secrets
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from contextvars import ContextVar
from pathlib import Path
from typing import Any

import httpx
import numpy as np
from fastapi import FastAPI
from pydantic import SecretStr
from sqlalchemy import Engine, event
from starlette.types import ASGIApp, Receive, Scope, Send

from app.bots.scripted import RequestLog, ScriptedParticipant
from app.config import Settings
from app.db import migrate_to_head
from app.main import create_app

ENDPOINTS = ("enrol", "me", "trajectory", "event", "draft", "score", "submit")
_ROUTES = {
    ("POST", "/api/participants"): "enrol",
    ("GET", "/api/participants/me"): "me",
    ("POST", "/api/participants/me/events"): "event",
    ("PUT", "/api/participants/me/draft"): "draft",
    ("POST", "/api/participants/me/score"): "score",
    ("POST", "/api/participants/me/demonstrations"): "submit",
}
_endpoint: ContextVar[str] = ContextVar("endpoint", default="other")


def endpoint_of(method: str, path: str) -> str:
    if path.startswith("/api/skills/"):
        return "trajectory"
    return _ROUTES.get((method, path), "other")


class Measurements:
    """CPU seconds, statements and write-lock holds [s], by endpoint."""

    def __init__(self) -> None:
        self.cpu: dict[str, list[float]] = defaultdict(list)
        self.statements: dict[str, int] = defaultdict(int)
        self.holds: dict[str, list[float]] = defaultdict(list)

    def watch(self, engine: Engine) -> None:
        """Note each statement and each writing transaction's hold on ``engine``.

        The writer's BEGIN runs on the sqlite3 connection itself (app.db), so statements
        counted here are those sent through SQLAlchemy.
        """

        @event.listens_for(engine, "begin")
        def _begun(connection: Any) -> None:
            if connection.get_execution_options().get("teachlab_sqlite_begin") is None:
                connection.info["bench_begun"] = time.perf_counter()  # IMMEDIATE

        def _ended(connection: Any) -> None:
            begun = connection.info.pop("bench_begun", None)
            if begun is not None:
                self.holds[_endpoint.get()].append(time.perf_counter() - begun)

        event.listen(engine, "commit", _ended)
        event.listen(engine, "rollback", _ended)

        @event.listens_for(engine, "before_cursor_execute")
        def _statement(*_args: Any) -> None:
            self.statements[_endpoint.get()] += 1

    def around(self, app: ASGIApp) -> ASGIApp:
        """``app`` with each request's CPU noted under its endpoint."""

        async def measured(scope: Scope, receive: Receive, send: Send) -> None:
            if scope["type"] != "http":
                await app(scope, receive, send)
                return
            name = endpoint_of(scope["method"], scope["path"])
            _endpoint.set(name)
            started = time.process_time()
            await app(scope, receive, send)
            self.cpu[name].append(time.process_time() - started)

        return measured

    def print(self) -> None:
        print(f"{'endpoint':<12}{'requests':>9}{'CPU ms':>9}{'SQL/req':>9}{'lock ms':>9}")
        for name in ENDPOINTS:
            cpu = self.cpu.get(name)
            if not cpu:
                continue
            warm = cpu[len(cpu) // 5 :]
            holds = self.holds.get(name, [])
            hold = f"{1000 * statistics.mean(holds):9.2f}" if holds else f"{'-':>9}"
            print(
                f"{name:<12}{len(cpu):>9}{1000 * statistics.mean(warm):>9.2f}"
                f"{self.statements[name] / len(cpu):>9.1f}{hold}"
            )
        requests = sum(len(values) for values in self.cpu.values())
        total = sum(sum(values) for values in self.cpu.values())
        print(f"all {requests} requests: {1000 * total / requests:.2f} ms of CPU a request")


async def run_participants(
    app: FastAPI, measurements: Measurements, n: int, seed: int
) -> RequestLog:
    """``n`` scripted participants through the whole study, one after the other."""
    log = RequestLog()
    transport = httpx.ASGITransport(app=measurements.around(app))
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]

    async def one(k: int) -> None:
        async with httpx.AsyncClient(transport=transport, base_url="http://bench") as client:
            await ScriptedParticipant(client, log, f"bench-{k}", rngs[k]).run()

    async with app.router.lifespan_context(app):
        for k in range(n):
            await one(k)
    return log


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--participants", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="teachlab-requests-") as folder:
        url = f"sqlite:///{Path(folder) / 'bench.db'}"
        migrate_to_head(url)
        settings = Settings(
            database_url=url,
            admin_token=SecretStr(secrets.token_urlsafe(32)),
            enrolments_per_minute=10 * args.participants,
        )
        app = create_app(settings)
        measurements = Measurements()
        measurements.watch(app.state.engine)
        log = asyncio.run(run_participants(app, measurements, args.participants, args.seed))
        app.state.engine.dispose()
    print(
        f"{args.participants} participants one after the other, in-process, SQLite; "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    measurements.print()
    if log.errors:
        print(f"errors: {len(log.errors)} (first: {log.errors[0]})")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
