"""Export speed and memory: a synthetic study of 1,000 and of 10,000 participants.

Fills a fresh SQLite database per size with the study's rows (every participant finished
all six phases: six submissions and twenty events each, inserted directly as model rows),
then streams every export the admin routes serve (each table as CSV and JSON, and the zip),
each in a fresh process, and prints per size and export the wall time, the bytes produced
and how much the process's resident memory grew at most while it ran. Streaming means that
growth stays about the same when the study is ten times larger; the last lines set the two
sizes side by side.

    .venv/bin/python bench/export.py [--sizes 1000 10000] [--seed 0]
"""

from __future__ import annotations

import argparse
import gc
import hashlib
import math
import tempfile
import time
from collections.abc import Iterable, Iterator
from datetime import UTC, datetime, timedelta
from multiprocessing import Queue, get_context
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import Engine, insert

from app.db import Base, create_db_engine
from app.design import StudyDesign, default_design
from app.models import Event, Participant, Submission
from app.services.export import TABLES, iter_table, iter_zip

INSERT_BATCH = 5000
START = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)


def _batches(rows: Iterable[dict[str, Any]], size: int = INSERT_BATCH) -> Iterator[list]:
    batch: list[dict[str, Any]] = []
    for row in rows:
        batch.append(row)
        if len(batch) == size:
            yield batch
            batch = []
    if batch:
        yield batch


def _participants(n: int, design: StudyDesign) -> Iterator[dict[str, Any]]:
    for i in range(1, n + 1):
        start = START + timedelta(minutes=i)
        yield {
            "id": i,
            "token_hash": hashlib.sha256(f"token-{i}".encode()).hexdigest(),
            "external_id": f"PID-{i:06d}",
            "recruiter_params": {"STUDY_ID": "bench", "SESSION_ID": f"S{i}"},
            "group": design.groups[(i // 2) % len(design.groups)],
            "assigned_at": start,
            "noise_seed": i * 7919,
            "current_phase": design.phases_total,
            "created_at": start,
            "consented_at": start,
            "last_seen_at": start + timedelta(minutes=20),
            "completed_at": start + timedelta(minutes=20),
            "completion_code": f"C{i:08d}",
        }


def _submissions(n: int, design: StudyDesign, rng: np.random.Generator) -> Iterator[dict]:
    v = design.v_max
    for i in range(1, n + 1):
        for phase in range(1, design.phases_total + 1):
            q = rng.uniform(-math.pi, math.pi, 2)
            qd = rng.uniform(-v, v, 2)
            phi = [np.sin(q).tolist(), qd.tolist()]
            phibar = [(np.sin(q) / math.sqrt(2)).tolist(), (qd / v / math.sqrt(2)).tolist()]
            det = abs(phibar[0][0] * phibar[1][1] - phibar[0][1] * phibar[1][0])
            submitted = START + timedelta(minutes=i, seconds=60 * phase)
            yield {
                "participant_id": i,
                "phase": phase,
                "skill": design.phases[phase - 1].skill,
                "guided": phase == 3 and i % 2 == 0,
                "points": [[float(a), float(b)] for a, b in zip(q, qd, strict=True)],
                "noise": rng.normal(0, design.sigma, 2).tolist(),
                "sigma": design.sigma,
                "v_max": v,
                "lam": 1e-6,
                "phi": phi,
                "phibar": phibar,
                "abs_det_phibar": det,
                "score": 100 * det,
                "theta_k": float(rng.normal(9.81, 1)),
                "theta_d": float(rng.normal(3, 1)),
                "e_rmse": float(rng.gamma(2, 0.5)),
                "e_l2": float(rng.gamma(2, 0.5)),
                "diverged": False,
                "shown_at": submitted - timedelta(seconds=40),
                "first_move_at": submitted - timedelta(seconds=30),
                "submitted_at": submitted,
                "seconds_from_display": 40.0,
                "seconds_from_first_move": 30.0,
            }


def _events(n: int, design: StudyDesign) -> Iterator[dict[str, Any]]:
    number = 0
    previous = "0" * 64
    kinds = ("trial_shown", "slider_move", "submission")
    for i in range(1, n + 1):
        at = START + timedelta(minutes=i)
        rows = [("consent", None, {"slot": i})]
        rows += [(k, p, {"phase": p}) for p in range(1, design.phases_total + 1) for k in kinds]
        rows.append(("completed", design.phases_total, None))
        for kind, phase, payload in rows:
            number += 1
            digest = hashlib.sha256(f"{previous}{number}".encode()).hexdigest()
            yield {
                "participant_id": i,
                "kind": kind,
                "phase": phase,
                "payload": payload,
                "created_at": at + timedelta(seconds=number % 60),
                "prev_hash": previous,
                "hash": digest,
            }
            previous = digest


def build_study(path: Path, n: int, design: StudyDesign, seed: int) -> Engine:
    engine = create_db_engine(f"sqlite:///{path}")
    Base.metadata.create_all(engine)
    rng = np.random.default_rng(seed)
    with engine.begin() as connection:
        for model, rows in (
            (Participant, _participants(n, design)),
            (Submission, _submissions(n, design, rng)),
            (Event, _events(n, design)),
        ):
            for batch in _batches(rows):
                connection.execute(insert(model), batch)
    return engine


#: What the admin routes serve: every table as CSV and JSON, and the zip.
EXPORTS: tuple[str, ...] = (
    *(f"{table}.{fmt}" for table in TABLES for fmt in ("csv", "json")),
    "export.zip",
)


def _export_chunks(engine: Engine, design: StudyDesign, name: str) -> Iterable[str | bytes]:
    if name == "export.zip":
        return iter_zip(engine, design)
    table, fmt = name.rsplit(".", 1)
    return iter_table(engine, table, fmt, design)


def _rss_bytes() -> int:
    """The process's resident memory now (Linux: VmRSS in /proc/self/status)."""
    with open("/proc/self/status", encoding="ascii") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def _measure_in_child(database: str, name: str, results: Queue) -> None:
    """Run one export in a fresh process: (seconds, bytes out, peak RSS growth in bytes).

    The growth is the largest resident memory seen after any chunk minus the resident
    memory just before the export (interpreter, imports, engine), sampled at every chunk.
    """
    design = default_design()
    engine = create_db_engine(f"sqlite:///{database}")
    gc.collect()
    baseline = _rss_bytes()
    peak = baseline
    started = time.perf_counter()
    size = 0
    for chunk in _export_chunks(engine, design, name):
        size += len(chunk.encode() if isinstance(chunk, str) else chunk)
        peak = max(peak, _rss_bytes())
    seconds = time.perf_counter() - started
    results.put((seconds, size, peak - baseline))
    engine.dispose()


def measure(database: Path, name: str) -> tuple[float, int, int]:
    """:func:`_measure_in_child` in a spawned process, so no export inherits another's peak."""
    context = get_context("spawn")
    results = context.Queue()
    child = context.Process(target=_measure_in_child, args=(str(database), name, results))
    child.start()
    outcome = results.get()
    child.join()
    return outcome


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    design = default_design()
    peaks: dict[int, dict[str, int]] = {}
    print(f"{'participants':>12} {'export':<18} {'seconds':>8} {'MB out':>8} {'peak MB':>8}")
    with tempfile.TemporaryDirectory() as folder:
        for n in args.sizes:
            started = time.perf_counter()
            database = Path(folder) / f"study-{n}.db"
            build_study(database, n, design, args.seed).dispose()
            print(f"{n:>12} {'(build database)':<18} {time.perf_counter() - started:8.2f}")
            peaks[n] = {}
            for name in EXPORTS:
                seconds, size, peak = measure(database, name)
                peaks[n][name] = peak
                print(
                    f"{n:>12} {name:<18} {seconds:8.2f} {size / 1e6:8.2f} {peak / 1e6:8.2f}",
                    flush=True,
                )
    if len(args.sizes) >= 2:
        small, large = min(args.sizes), max(args.sizes)
        print(f"\npeak memory growth, {large} vs {small} participants (MB):")
        for name in peaks[small]:
            print(f"  {name:<18} {peaks[small][name] / 1e6:8.2f} {peaks[large][name] / 1e6:8.2f}")


if __name__ == "__main__":
    main()
