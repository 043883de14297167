"""What a browser test must not leave behind: console errors and warnings, uncaught script
errors and failed requests on the site's own pages.

:class:`PageWatch` listens to a whole browser context (every page of it, second tabs too)
and collects each problem as a line of text; the browser fixtures fail the test at teardown
with the list. A test that provokes a failure on purpose (a wrong sign-in token, an answer
cut off by the test) names that exact request with the ``expected_failure`` marker:

    @pytest.mark.expected_failure("POST", "/admin/login", 401)

It is then not a problem, and its not happening is one (the test no longer shows what it
claims to). The browser's own console line about a failed request ("Failed to load
resource: ...") belongs to the request and is covered by the same marker. A console line
provoked on purpose is named the same way, by its type and a part of its text:

    @pytest.mark.expected_console("error", "violates the following Content Security Policy")

A request the browser cancels because its page was left (a navigation, a reload, the page
closed) while it was under way is not the page's failure: Chromium reports it as
``net::ERR_ABORTED``, and it counts as a problem only if its page is still the one that
sent it when the test ends (nothing in the site's scripts cancels a request itself).

Used by the fixtures of tests/browser/conftest.py and the browser tests of tests/security.
"""

from __future__ import annotations

from dataclasses import dataclass
from urllib.parse import urlsplit

import pytest
from playwright.sync_api import (
    BrowserContext,
    ConsoleMessage,
    Frame,
    Page,
    Request,
    Response,
    WebError,
)

# The loopback address every test server listens on: requests there are the site's own.
OWN_HOST = "127.0.0.1"
CONSOLE_PROBLEMS = {"error", "warning"}
RESOURCE_FAILED = "Failed to load resource"
CANCELLED = "net::ERR_ABORTED"
FAILURE_MARKER = "expected_failure"
CONSOLE_MARKER = "expected_console"


@dataclass(frozen=True)
class ExpectedFailure:
    """A request a test makes fail on purpose: its method, path and HTTP status, or the
    browser's network error (``net::ERR_CONNECTION_RESET``) for a request cut off."""

    method: str
    path: str
    outcome: int | str

    def matches(self, request: Request, outcome: int | str) -> bool:
        return (
            request.method == self.method
            and urlsplit(request.url).path == self.path
            and outcome == self.outcome
        )

    def explains(self, message: ConsoleMessage) -> bool:
        """Whether ``message`` is the browser's own line about this failed request."""
        where = message.location.get("url", "")
        if not message.text.startswith(RESOURCE_FAILED) or urlsplit(where).path != self.path:
            return False
        if isinstance(self.outcome, int):
            return f"status of {self.outcome} " in message.text
        return self.outcome in message.text

    def __str__(self) -> str:
        return f"{self.method} {self.path} -> {self.outcome}"


@dataclass(frozen=True)
class ExpectedConsole:
    """A console line a test provokes on purpose: its type and a part of its text."""

    type: str
    fragment: str

    def matches(self, message: ConsoleMessage) -> bool:
        return message.type == self.type and self.fragment in message.text

    def __str__(self) -> str:
        return f"console {self.type}: ...{self.fragment}..."


Expected = ExpectedFailure | ExpectedConsole


def _is_own(url: str) -> bool:
    return urlsplit(url).hostname == OWN_HOST


class PageWatch:
    """Records the problems of every page of the contexts it watches."""

    def __init__(self, node: pytest.Item) -> None:
        """Watch for the test ``node``, allowing what its markers name."""
        self.failures = [ExpectedFailure(*m.args) for m in node.iter_markers(FAILURE_MARKER)]
        self.consoles = [ExpectedConsole(*m.args) for m in node.iter_markers(CONSOLE_MARKER)]
        self.seen: set[Expected] = set()
        self.problems: list[str] = []
        # Documents each page has shown so far, and cancelled requests with the number
        # their page had shown when they were sent: judged when the test ends.
        self.documents: dict[Page, int] = {}
        self.sent_on: dict[Request, int] = {}
        self.cancelled: list[Request] = []

    def watch(self, context: BrowserContext) -> BrowserContext:
        context.on("page", self._on_page)
        context.on("request", self._on_request)
        context.on("console", self._on_console)
        context.on("weberror", self._on_script_error)
        context.on("requestfailed", self._on_request_failed)
        context.on("response", self._on_response)
        return context

    def _expected(self, request: Request, outcome: int | str) -> bool:
        for failure in self.failures:
            if failure.matches(request, outcome):
                self.seen.add(failure)
                return True
        return False

    def _on_page(self, page: Page) -> None:
        self.documents[page] = 0
        page.on("framenavigated", lambda frame: self._on_navigated(page, frame))

    def _on_navigated(self, page: Page, frame: Frame) -> None:
        if frame == page.main_frame:
            self.documents[page] += 1

    def _on_request(self, request: Request) -> None:
        self.sent_on[request] = self.documents.get(request.frame.page, 0)

    def _left_before_answer(self, request: Request) -> bool:
        page = request.frame.page
        return page.is_closed() or self.documents.get(page, 0) > self.sent_on.get(request, 0)

    def _on_console(self, message: ConsoleMessage) -> None:
        if message.type not in CONSOLE_PROBLEMS:
            return
        if any(failure.explains(message) for failure in self.failures):
            return
        for console in self.consoles:
            if console.matches(message):
                self.seen.add(console)
                return
        where = message.location.get("url", "")
        self.problems.append(f"console {message.type}: {message.text} ({where})")

    def _on_script_error(self, error: WebError) -> None:
        self.problems.append(f"uncaught script error: {error.error}")

    def _on_request_failed(self, request: Request) -> None:
        failure = request.failure or "failed"
        if not _is_own(request.url) or self._expected(request, failure):
            return
        if failure == CANCELLED:
            self.cancelled.append(request)
        else:
            self.problems.append(f"request failed: {request.method} {request.url}: {failure}")

    def _on_response(self, response: Response) -> None:
        if response.status < 400 or not _is_own(response.url):
            return
        if not self._expected(response.request, response.status):
            request = response.request
            self.problems.append(f"HTTP {response.status}: {request.method} {request.url}")

    def report(self) -> list[str]:
        """Every problem, and every expected failure or console line that did not happen."""
        expected: list[Expected] = [*self.failures, *self.consoles]
        missing = [f"expected, but did not happen: {e}" for e in expected if e not in self.seen]
        cancelled = [
            f"request cancelled by its own page: {request.method} {request.url}"
            for request in self.cancelled
            if not self._left_before_answer(request)
        ]
        return self.problems + cancelled + missing

    def check(self) -> None:
        """Fail the test with every problem seen."""
        problems = self.report()
        assert not problems, "the pages were not clean:\n" + "\n".join(problems)
