"""A participant that follows the study's whole script over HTTP, timing every request.

What a browser does, in order: consent, a page view, and for each phase the state, the
target's playback, the trial display and first slider move, the saved sliders, the score
checks of a guided trial and the submission, and after a trial with the replay the learnt
movement and going on from it; then the completion state. Every request is
timed under the name of its endpoint (:class:`RequestLog`) and checked against the
statuses the API promises; anything else is recorded as an error.

A participant can be told to ride out a server that goes away (``retry_seconds``): a
request that fails in transport (refused, reset, cut off mid-response) or that the
server answers 503 (its database is failing) is sent again, unchanged, until the server
is back, as a browser's retry would (after the 503's ``Retry-After``). Whether its first copy
reached the database is unknown to the client, which is what the server's idempotent
submission is for; :class:`ParticipantRecord` keeps what the client was told, to check
the database against.
"""

from __future__ import annotations

import asyncio
import secrets
import time
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import httpx
import numpy as np

PLAYBACK_FPS = 60
#: Score checks in a guided trial (issue 6's load).
SCORE_CHECKS = 10
RETRY_PAUSE_SECONDS = 0.2
#: Decimals the scripted participant sends, as a slider's resolution would give them.
Q_DECIMALS = 4
QD_DECIMALS = 2


def rounded_into(value: float, decimals: int, low: float, high: float) -> float:
    """``value`` rounded to ``decimals``, then clipped to [low, high].

    Rounding alone can leave the box: a draw near pi becomes 3.1416 > pi, which the server
    rightly refuses; the clip brings it back to the bound itself.
    """
    return min(max(round(value, decimals), low), high)


class ScriptError(RuntimeError):
    """A request answered with a status the API does not promise for it."""


@dataclass
class RequestLog:
    """Latencies [s] by endpoint, the unexpected answers, and the transport retries."""

    seconds: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    errors: list[str] = field(default_factory=list)
    retries: int = 0
    #: 503 answers that were retried (the database was failing).
    unavailable: int = 0

    @property
    def requests(self) -> int:
        return sum(len(values) for values in self.seconds.values())

    def percentiles(self, endpoint: str) -> tuple[float, float, float]:
        """p50, p95, p99 of ``endpoint`` in milliseconds."""
        values = np.asarray(self.seconds[endpoint]) * 1000.0
        p50, p95, p99 = np.percentile(values, [50, 95, 99])
        return float(p50), float(p95), float(p99)


@dataclass
class ParticipantRecord:
    """What the server told one participant, to compare with what it stored.

    ``acknowledged`` maps a phase to the wall-clock time (``time.time()``) its 201 or 200
    arrived; ``events`` counts the events the client sent, by kind (with retries, a copy
    may have been stored before the response was lost, so the database holds at least
    these).
    """

    external_id: str
    token: str | None = None
    acknowledged: dict[int, float] = field(default_factory=dict)
    events: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    score_checks: int = 0
    completed: bool = False


class ScriptedParticipant:
    """One participant's run through the study behind ``client``.

    Parameters
    ----------
    client : httpx.AsyncClient
        With the server's base URL; one per participant, like one browser each.
    log : RequestLog
        Shared by all participants of a run.
    external_id : str
        The recruiter id to consent with.
    rng : numpy.random.Generator
        Draws the via points and the pauses.
    think_seconds : float, default 0
        Mean pause before each action (exponentially distributed), as a person reads,
        watches and moves sliders; 0 sends every request at once.
    retry_seconds : float, default 0
        How long to keep resending a request that failed in transport.
    """

    def __init__(
        self,
        client: httpx.AsyncClient,
        log: RequestLog,
        external_id: str,
        rng: np.random.Generator,
        *,
        think_seconds: float = 0.0,
        retry_seconds: float = 0.0,
    ) -> None:
        self.client = client
        self.log = log
        self.rng = rng
        self.think_seconds = think_seconds
        self.retry_seconds = retry_seconds
        self.record = ParticipantRecord(external_id)
        # As the consent page does: one key per consent, so a retry finds the participant.
        self.enrolment_key = secrets.token_urlsafe(16)

    async def run(self) -> ParticipantRecord:
        """Consent if not yet done, then take every remaining phase to completion."""
        if self.record.token is None:
            await self.enrol()
        await self.event("page_view", None)
        while True:
            state = await self._call("me", "GET", "/api/participants/me", {200})
            body = state.json()
            step = body.get("step")
            if step is not None and step["kind"] == "replay":
                await self._replay(step)
                continue
            if body["completed"]:
                self.record.completed = True
                return self.record
            await self._trial(body)

    async def enrol(self) -> None:
        response = await self._call(
            "enrol",
            "POST",
            "/api/participants",
            {200, 201},
            json={
                "external_id": self.record.external_id,
                "enrolment_key": self.enrolment_key,
                "consent": True,
            },
        )
        self.record.token = response.json()["token"]
        self.record.events["consent"] += 1
        if response.status_code == 200:  # the consent of a lost answer, found again
            self.record.events["consent_repeated"] += 1

    async def event(self, kind: str, phase: int | None) -> None:
        await self._call(
            "event",
            "POST",
            "/api/participants/me/events",
            {204},
            json={"kind": kind, "phase": phase, "detail": None},
        )
        self.record.events[kind] += 1

    async def _trial(self, state: dict[str, Any]) -> None:
        phase = state["phase"]
        await self._call(
            "trajectory",
            "GET",
            f"/api/skills/{state['skill']}/trajectory",
            {200},
            params={"fps": PLAYBACK_FPS},
        )
        await self.event("trial_shown", phase)
        await self._think()
        await self.event("slider_move", phase)
        points = self._points(state)
        await self._call(
            "draft", "PUT", "/api/participants/me/draft", {204}, json=self._body(phase, points)
        )
        if state["guided"]:
            for _ in range(SCORE_CHECKS):
                await self._think()
                await self._call(
                    "score",
                    "POST",
                    "/api/participants/me/score",
                    {200},
                    json={"points": self._points_json(self._points(state))},
                )
                self.record.score_checks += 1
                self.record.events["score_check"] += 1
        await self._think()
        await self._call(
            "submit",
            "POST",
            "/api/participants/me/demonstrations",
            {200, 201},
            json=self._body(phase, points),
        )
        self.record.acknowledged[phase] = time.time()
        self.record.events["submission"] += 1
        if phase == state["phases_total"]:
            self.record.events["completed"] += 1

    async def _replay(self, step: dict[str, Any]) -> None:
        """The replay page after a trial that gives it: the learnt movement, then go on."""
        trial_path = f"/api/participants/me/trials/{step['phase']}/{step['trial']}"
        await self._call(
            "learnt", "GET", f"{trial_path}/learnt", {200}, params={"fps": PLAYBACK_FPS}
        )
        await self._think()
        await self._call("continue", "POST", f"{trial_path}/continue", {200, 201})
        self.record.events["replay_continued"] += 1

    def _points(self, state: dict[str, Any]) -> list[tuple[float, float]]:
        (q_low, q_high), (qd_low, qd_high) = state["domain"]["q"], state["domain"]["qd"]
        q = self.rng.uniform(q_low, q_high, state["points_per_trial"])
        qd = self.rng.uniform(qd_low, qd_high, state["points_per_trial"])
        return [
            (
                rounded_into(float(a), Q_DECIMALS, q_low, q_high),
                rounded_into(float(b), QD_DECIMALS, qd_low, qd_high),
            )
            for a, b in zip(q, qd, strict=True)
        ]

    @staticmethod
    def _points_json(points: list[tuple[float, float]]) -> list[dict[str, float]]:
        return [{"q": q, "qd": qd} for q, qd in points]

    def _body(self, phase: int, points: list[tuple[float, float]]) -> dict[str, Any]:
        return {"phase": phase, "points": self._points_json(points)}

    async def _think(self) -> None:
        if self.think_seconds > 0:
            await asyncio.sleep(float(self.rng.exponential(self.think_seconds)))

    async def _call(
        self, endpoint: str, method: str, path: str, expected: set[int], **kwargs: Any
    ) -> httpx.Response:
        headers = {"Authorization": f"Bearer {self.record.token}"} if self.record.token else {}
        deadline = time.monotonic() + self.retry_seconds
        while True:
            started = time.perf_counter()
            try:
                response = await self.client.request(method, path, headers=headers, **kwargs)
            except httpx.TransportError as exc:
                if time.monotonic() >= deadline:
                    self.log.errors.append(f"{method} {path}: {type(exc).__name__}: {exc}")
                    raise
                self.log.retries += 1
                await asyncio.sleep(RETRY_PAUSE_SECONDS)
                continue
            self.log.seconds[endpoint].append(time.perf_counter() - started)
            if response.status_code == 503 and time.monotonic() < deadline:
                self.log.unavailable += 1
                await asyncio.sleep(float(response.headers.get("Retry-After", RETRY_PAUSE_SECONDS)))
                continue
            if response.status_code not in expected:
                message = f"{method} {path}: {response.status_code} {response.text[:200]}"
                self.log.errors.append(message)
                raise ScriptError(message)
            return response
