"""The quick tier refuses a new process by any of its doors, and names the mark to add."""

from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys

import pytest
from quick_tier import refusing_new_processes

MESSAGE = r"tests/x\.py::test_y starts one: mark it @pytest\.mark\.process"


def test_a_subprocess_is_refused_with_the_mark_to_add() -> None:
    with refusing_new_processes("tests/x.py::test_y"), pytest.raises(RuntimeError, match=MESSAGE):
        subprocess.run([sys.executable, "-c", "pass"], check=True)


def test_a_multiprocessing_process_and_a_fork_are_refused() -> None:
    with refusing_new_processes("tests/x.py::test_y"):
        with pytest.raises(RuntimeError, match=MESSAGE):
            multiprocessing.get_context("spawn").Process(target=print).start()
        with pytest.raises(RuntimeError, match=MESSAGE):
            os.fork()


@pytest.mark.process
def test_processes_start_again_outside() -> None:
    with refusing_new_processes("tests/x.py::test_y"):
        pass
    assert subprocess.run([sys.executable, "-c", "pass"], check=True).returncode == 0
