"""The quick tier's promise (scripts/test --quick): no test in it starts a process.

tests/conftest.py runs every test of the quick tier inside :func:`refusing_new_processes`,
so a test that starts a server, the CLI or a tool without the ``process`` mark fails at
once and names the mark, instead of making the inner loop slow unnoticed.
"""

from __future__ import annotations

import multiprocessing.process
import os
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from typing import NoReturn

import pytest


@contextmanager
def refusing_new_processes(nodeid: str) -> Iterator[None]:
    """While inside, starting a process raises a RuntimeError that names ``nodeid`` and the
    mark it lacks; the three doors to a new process are subprocess, multiprocessing and a
    bare fork."""

    def refuse(*args: object, **kwargs: object) -> NoReturn:
        raise RuntimeError(
            f"the quick tier starts no process, and {nodeid} starts one: "
            "mark it @pytest.mark.process (or its module, with pytestmark)"
        )

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(subprocess.Popen, "__init__", refuse)
        patch.setattr(multiprocessing.process.BaseProcess, "start", refuse)
        patch.setattr(os, "fork", refuse)
        yield
