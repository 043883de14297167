"""A running teachlab server as the browser tests see it (imported by tests and conftest).

A module of its own, not conftest: ``from conftest import ...`` would find whichever
conftest.py pytest put on the path first.
"""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class LiveServer:
    """A running server: where to reach it, the environment it runs with, its database."""

    base_url: str
    env: dict[str, str]
    database_path: Path
    admin_token: str

    def url(self, path: str) -> str:
        return self.base_url + path

    def query(self, sql: str, *params: object) -> list[sqlite3.Row]:
        """Rows of a read-only query on the server's database (what the study stored)."""
        with sqlite3.connect(f"file:{self.database_path}?mode=ro", uri=True) as connection:
            connection.row_factory = sqlite3.Row
            return connection.execute(sql, params).fetchall()
