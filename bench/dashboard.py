"""Dashboard speed: what one poll of the experimenter's dashboard costs as a study grows.

Builds a synthetic study per size with ``bench/export.py``'s ``build_study`` (every
participant finished all six phases) and times, per size, the services behind each admin
endpoint the dashboard and the analysis page call: progress (``/api/admin/progress``,
polled every few seconds), results (``/api/admin/results``, polled too), one participant's
detail and the live analysis (``/api/admin/analysis``, on opening the analysis page).
Prints the median and the worst of several repeats, in milliseconds.

    .venv/bin/python bench/dashboard.py [--sizes 100 1000 10000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from export import build_study
from sqlalchemy import Engine
from sqlalchemy.orm import Session

from app.design import StudyDesign, default_design
from app.services import dashboard


def _services(design: StudyDesign, n: int) -> dict[str, Callable[[Session], object]]:
    return {
        "progress": lambda s: dashboard.progress(s, design),
        "results": lambda s: dashboard.results(s, design),
        "participant detail": lambda s: dashboard.participant_detail(s, design, n // 2),
        "live analysis": lambda s: dashboard.live_analysis(s, design),
    }


def _time(engine: Engine, call: Callable[[Session], object], repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        with Session(engine) as session:
            started = time.perf_counter()
            call(session)
            times.append((time.perf_counter() - started) * 1000)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    design = default_design()
    print(f"{'participants':>12} {'service':<20} {'median ms':>10} {'worst ms':>10}")
    with tempfile.TemporaryDirectory() as folder:
        for n in args.sizes:
            engine = build_study(Path(folder) / f"study-{n}.db", n, design, args.seed)
            for name, call in _services(design, n).items():
                times = _time(engine, call, args.repeats)
                print(f"{n:>12} {name:<20} {statistics.median(times):10.1f} {max(times):10.1f}")
            engine.dispose()


if __name__ == "__main__":
    main()
