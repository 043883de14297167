"""The server keeps what lives as long as it out of the garbage collector's full passes
(app.main.freeze_long_lived_objects): a full pass over the modules and caches paused every
request under load for 150 ms and more."""

from __future__ import annotations

import gc
import weakref
from collections.abc import Iterator

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from study_client import BASE_URL

from app.main import freeze_long_lived_objects


class Node:
    def __init__(self) -> None:
        self.me = self  # a reference cycle: only the collector frees it


@pytest.fixture
def unfrozen() -> Iterator[None]:
    """The process as before any app started (another test's app may have frozen it)."""
    gc.unfreeze()
    yield
    freeze_long_lived_objects()  # as the process was: the next apps find it frozen


@pytest.mark.usefixtures("unfrozen")
def test_an_app_freezes_the_objects_alive_once_it_has_started(web_app: FastAPI) -> None:
    assert gc.get_freeze_count() == 0
    with TestClient(web_app, base_url=BASE_URL) as client:
        frozen = gc.get_freeze_count()
        assert frozen > 10_000  # the modules and the warmed-up caches, at least
        assert client.get("/healthz").status_code == 200
    with TestClient(web_app, base_url=BASE_URL):
        # A second app of the process (tests start many) finds them frozen: no new pass
        # (which would freeze the objects made since; frozen ones that die leave the count).
        assert gc.get_freeze_count() <= frozen


@pytest.mark.usefixtures("unfrozen")
def test_garbage_is_collected_before_the_rest_is_frozen() -> None:
    gc.disable()  # only the pass before the freeze may free the cycle
    try:
        garbage = Node()
        alive = Node()
        gone = weakref.ref(garbage)
        del garbage
        freeze_long_lived_objects()
    finally:
        gc.enable()
    assert gone() is None  # not kept for good in the frozen generation
    assert alive.me is alive
    assert gc.get_freeze_count() > 0
