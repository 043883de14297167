"""How long this disk takes to make a SQLite commit durable: the suite's and the server's wait.

    python bench/fsync.py [--commits 300] [--dir /tmp]

Interleaves durable commits (WAL, ``synchronous=FULL``: each waits for its fsync, as an
enrolment, a submission or an answer does) and routine ones (``NORMAL``: no fsync of their
own, as an event or a draft), one 200-byte row each, and prints the mean, median and p99 of
each kind with the machine's load average. Every test starts on a fresh database and writes
durably, so a slow disk shows here before it shows as a slow suite (README, "Tests").
"""

from __future__ import annotations

import argparse
import os
import sqlite3
import statistics
import tempfile
import time
from pathlib import Path


def commit_latencies(folder: Path, commits: int) -> dict[str, list[float]]:
    """Milliseconds of each durable and routine commit, ``commits`` of each, interleaved."""
    connection = sqlite3.connect(folder / "fsync.db", isolation_level=None)
    connection.execute("PRAGMA journal_mode=WAL")
    connection.execute("CREATE TABLE event (payload TEXT)")
    latencies: dict[str, list[float]] = {"durable": [], "routine": []}
    for index in range(2 * commits):
        kind, mode = ("durable", "FULL") if index % 2 == 0 else ("routine", "NORMAL")
        connection.execute(f"PRAGMA synchronous={mode}")
        start = time.perf_counter()
        connection.execute("BEGIN")
        connection.execute("INSERT INTO event VALUES (?)", ("x" * 200,))
        connection.execute("COMMIT")
        latencies[kind].append((time.perf_counter() - start) * 1000)
    connection.close()
    return latencies


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--commits", type=int, default=300, help="commits of each kind")
    parser.add_argument("--dir", type=Path, default=None, help="a folder on the disk to test")
    arguments = parser.parse_args()
    if arguments.commits < 1:
        parser.error("--commits must be at least 1")
    if arguments.dir is not None and not arguments.dir.is_dir():
        parser.error(f"--dir {arguments.dir} is not a folder")
    print(f"load average {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory(dir=arguments.dir) as folder:
        for kind, values in commit_latencies(Path(folder), arguments.commits).items():
            values.sort()
            p99 = values[min(len(values) - 1, int(len(values) * 0.99))]
            print(
                f"{kind} commit: mean {statistics.mean(values):.2f} ms, "
                f"median {statistics.median(values):.2f} ms, p99 {p99:.2f} ms"
            )


if __name__ == "__main__":
    main()
