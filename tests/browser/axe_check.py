"""axe-core's WCAG 2 A and AA rules on a page, as every browser test runs them.

A module of its own, not conftest: ``from conftest import ...`` would find whichever
conftest.py pytest put on the path first.
"""

from __future__ import annotations

from axe_playwright_python.base import AXE_SCRIPT, AxeResults
from playwright.sync_api import Page

WCAG_TAGS = ["wcag2a", "wcag2aa", "wcag21a", "wcag21aa"]
AXE_OPTIONS = {"runOnly": {"type": "tag", "values": WCAG_TAGS}, "resultTypes": ["violations"]}


def run_axe(page: Page) -> AxeResults:
    """axe-core's verdict on the page as it is now. The script is added once per document
    (the package's own runner adds its half megabyte again on every run)."""
    if not page.evaluate("typeof window.axe === 'object'"):
        page.evaluate(AXE_SCRIPT)
    return AxeResults(page.evaluate("options => axe.run(document, options)", AXE_OPTIONS))


def assert_no_violation(page: Page) -> None:
    """Fail with axe's report if the page as it is now breaks any of the rules."""
    results = run_axe(page)
    assert not results.violations_count, results.generate_report()
