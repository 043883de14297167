"""The participant requests a participant waits for go in first when the server is busy."""

from __future__ import annotations

import asyncio
import threading
from datetime import UTC, datetime

import pytest
from fastapi import FastAPI, Request
from starlette.types import Receive, Scope, Send

from app.config import Settings
from app.main import create_app
from app.request_order import (
    AWAITED_READ,
    AWAITED_WRITE,
    BACKGROUND_WRITE,
    SCORE_CHECK,
    WAITED_SECONDS,
    RequestOrder,
    default_at_once,
    rank_of,
)
from app.routes.api import request_time


@pytest.mark.parametrize(
    ("method", "path", "rank"),
    [
        ("POST", "/api/participants/me/score", SCORE_CHECK),
        ("POST", "/api/participants", AWAITED_WRITE),
        ("POST", "/api/participants/me/demonstrations", AWAITED_WRITE),
        ("POST", "/api/participants/me/questionnaires/tlx", AWAITED_WRITE),
        ("POST", "/api/participants/me/trials/3/1/continue", AWAITED_WRITE),
        ("GET", "/api/participants/me", AWAITED_READ),
        ("GET", "/api/skills/swing_up/trajectory", AWAITED_READ),
        ("GET", "/api/participants/me/trials/3/1/learnt", AWAITED_READ),
        ("POST", "/api/participants/me/events", BACKGROUND_WRITE),
        ("PUT", "/api/participants/me/draft", BACKGROUND_WRITE),
        ("PUT", "/api/participants/me/answers/tlx", BACKGROUND_WRITE),
        ("GET", "/api/admin/participants", None),
        ("GET", "/study", None),
        ("GET", "/static/js/api.js", None),
        ("GET", "/healthz", None),
    ],
)
def test_each_request_has_the_rank_of_what_the_participant_waits_for(
    method: str, path: str, rank: int | None
) -> None:
    assert rank_of(method, path) == rank


def test_sqlite_lets_one_request_in_and_postgresql_several() -> None:
    assert default_at_once("sqlite:///teachlab.db") == 1
    assert default_at_once("postgresql+psycopg://u:p@db/teachlab") > 1


class HeldApp:
    """An app whose requests note their entry, then wait until the test releases them."""

    def __init__(self) -> None:
        self.entered: list[str] = []
        self.waited: dict[str, float | None] = {}
        self.release: dict[str, asyncio.Event] = {}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        name = f"{scope['method']} {scope['path']}"
        self.entered.append(name)
        self.waited[name] = scope.get("state", {}).get(WAITED_SECONDS)
        await self.release.setdefault(name, asyncio.Event()).wait()

    def let_go(self, name: str) -> None:
        self.release.setdefault(name, asyncio.Event()).set()


def _request(method: str, path: str) -> Scope:
    return {"type": "http", "method": method, "path": path}


async def _nothing() -> dict[str, object]:
    return {"type": "http.disconnect"}


async def _ignore(_message: object) -> None:
    return None


def _call(order: RequestOrder, method: str, path: str) -> asyncio.Task[None]:
    return asyncio.ensure_future(order(_request(method, path), _nothing, _ignore))


async def _settle() -> None:
    for _ in range(5):
        await asyncio.sleep(0)


def test_while_one_runs_the_waiting_go_in_by_rank_then_by_arrival() -> None:
    async def scenario() -> None:
        app = HeldApp()
        order = RequestOrder(app, at_once=1)
        first = _call(order, "GET", "/api/participants/me")
        await _settle()
        waiting = [
            ("POST", "/api/participants/me/events"),
            ("GET", "/api/skills/swing_up/trajectory"),
            ("PUT", "/api/participants/me/draft"),
            ("POST", "/api/participants/me/demonstrations"),
            ("POST", "/api/participants/me/score"),
        ]
        tasks = [_call(order, method, path) for method, path in waiting]
        await _settle()
        assert app.entered == ["GET /api/participants/me"]  # the others wait at the door
        for name in [
            "GET /api/participants/me",
            "POST /api/participants/me/score",
            "POST /api/participants/me/demonstrations",
            "GET /api/skills/swing_up/trajectory",
            "POST /api/participants/me/events",
        ]:
            app.let_go(name)
            await _settle()
        app.let_go("PUT /api/participants/me/draft")
        await asyncio.gather(first, *tasks)
        assert app.entered == [
            "GET /api/participants/me",
            "POST /api/participants/me/score",
            "POST /api/participants/me/demonstrations",
            "GET /api/skills/swing_up/trajectory",
            "POST /api/participants/me/events",
            "PUT /api/participants/me/draft",
        ]
        assert order.running == 0
        # Each is stamped as of its arrival: the first went in at once, the others waited.
        assert app.waited.pop("GET /api/participants/me") is None
        assert all(seconds is not None and seconds > 0 for seconds in app.waited.values())

    asyncio.run(scenario())


def test_the_participant_api_stamps_a_request_that_waited_with_its_arrival() -> None:
    app = FastAPI()
    app.state.clock = lambda: datetime(2026, 12, 16, 12, 0, tzinfo=UTC)

    def now_of(state: dict[str, float]) -> datetime:
        request = Request({"type": "http", "app": app, "state": state, "headers": []})
        return asyncio.run(request_time(request))

    assert now_of({}) == datetime(2026, 12, 16, 12, 0, tzinfo=UTC)
    assert now_of({WAITED_SECONDS: 2.5}) == datetime(2026, 12, 16, 11, 59, 57, 500000, tzinfo=UTC)


def test_pages_and_the_experimenter_are_never_held() -> None:
    async def scenario() -> None:
        app = HeldApp()
        order = RequestOrder(app, at_once=1)
        held = _call(order, "GET", "/api/participants/me")
        free = [_call(order, "GET", "/study"), _call(order, "GET", "/api/admin/participants")]
        await _settle()
        assert app.entered == [
            "GET /api/participants/me",
            "GET /study",
            "GET /api/admin/participants",
        ]
        for name in app.entered:
            app.let_go(name)
        await asyncio.gather(held, *free)

    asyncio.run(scenario())


def test_a_request_stuck_on_the_database_does_not_hold_the_others() -> None:
    async def scenario() -> None:
        app = HeldApp()
        order = RequestOrder(app, at_once=1, stall_seconds=0.05)
        stuck = _call(order, "POST", "/api/participants/me/demonstrations")
        await _settle()
        others = [
            _call(order, "GET", "/api/participants/me"),
            _call(order, "POST", "/api/participants/me/events"),
        ]
        await _settle()
        assert len(app.entered) == 1
        await asyncio.sleep(0.2)
        assert sorted(app.entered[1:]) == [
            "GET /api/participants/me",
            "POST /api/participants/me/events",
        ]
        for name in app.entered:
            app.let_go(name)
        await asyncio.gather(stuck, *others)
        # Once the stuck one is answered the door closes again: one at a time.
        assert (order.running, order.stalled) == (0, 0)
        second = [
            _call(order, "GET", "/api/participants/me/x"),
            _call(order, "GET", "/api/participants/me/y"),
        ]
        await _settle()
        assert app.entered[-1] == "GET /api/participants/me/x"
        app.let_go("GET /api/participants/me/x")
        app.let_go("GET /api/participants/me/y")
        await asyncio.gather(*second)

    asyncio.run(scenario())


def test_a_request_cancelled_while_waiting_or_after_going_in_frees_its_place() -> None:
    async def scenario() -> None:
        app = HeldApp()
        order = RequestOrder(app, at_once=1)
        first = _call(order, "GET", "/api/participants/me")
        await _settle()
        given_up = _call(order, "POST", "/api/participants/me/score")
        after = _call(order, "PUT", "/api/participants/me/draft")
        await _settle()
        given_up.cancel()
        await _settle()
        app.let_go("GET /api/participants/me")
        await _settle()
        assert app.entered == ["GET /api/participants/me", "PUT /api/participants/me/draft"]
        after.cancel()  # cancelled inside the app
        await _settle()
        last = _call(order, "GET", "/api/participants/me/again")
        await _settle()
        assert app.entered[-1] == "GET /api/participants/me/again"
        app.let_go("GET /api/participants/me/again")
        await asyncio.gather(first, last)
        assert order.running == 0

    asyncio.run(scenario())


def test_the_server_lets_in_as_many_as_its_setting_says() -> None:
    app = create_app(Settings(database_url="sqlite://", participant_requests_at_once=3))
    orders = [m for m in app.user_middleware if m.cls is RequestOrder]
    assert [m.kwargs["at_once"] for m in orders] == [3]
    default = create_app(Settings(database_url="sqlite://"))
    assert [m.kwargs["at_once"] for m in default.user_middleware if m.cls is RequestOrder] == [1]


def test_a_request_waiting_on_another_event_loop_is_woken_there() -> None:
    """Test clients may each run the app on an event loop of their own, in their thread."""
    app = HeldApp()
    order = RequestOrder(app, at_once=1, stall_seconds=60)
    first_in = threading.Event()
    finished: list[str] = []

    async def first() -> None:
        task = _call(order, "GET", "/api/participants/me")
        await _settle()
        first_in.set()
        await asyncio.sleep(0.1)  # the other loop's request is waiting meanwhile
        app.let_go("GET /api/participants/me")
        await task
        finished.append("first")

    async def second() -> None:
        app.let_go("POST /api/participants/me/score")
        await asyncio.wait_for(_call(order, "POST", "/api/participants/me/score"), timeout=5)
        finished.append("second")

    thread = threading.Thread(target=asyncio.run, args=(first(),))
    thread.start()
    assert first_in.wait(timeout=5)
    asyncio.run(second())
    thread.join(timeout=5)
    assert finished == ["first", "second"]
    assert order.running == 0
