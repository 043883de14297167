"""Calibration of pilots: false-positive rate, detection rate, and the HTTP pilot's speed.

Runs many pilots through the in-process fast path (``app.bots.local``: the same bot loop and
``evaluate_demonstration`` as the server, without HTTP and the database) and the study's
own analysis, then prints:

- null: the same non-learning teacher in both groups; the share of pilots with p < 0.05
  on the guidance comparison should be near alpha = 0.05 (its binomial standard error is
  printed beside it);
- learner: the share of pilots that detect the guidance effect P1 -> P3 (p < 0.05, target
  improving more than control), and the sample size the pilots' median effect calls for;
- retention 0: learners who keep nothing; the share of pilots with p < 0.05 on the
  retention comparison P1 -> P5 should again be near 0.05;
- one full pilot over HTTP in-process (bots -> API -> SQLite -> export), timed.

    .venv/bin/python bench/pilot.py [--pilots 200] [--participants 32] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from app.analysis import analyse, plan_from_design
from app.bots.local import run_local_pilot
from app.bots.pilot import run_pilot
from app.bots.power import sample_size
from app.bots.teachers import TeacherFactory, teacher_factory
from app.design import default_design

MEASURE = "abs_det_phibar"


def contrast_results(
    teacher: TeacherFactory, comparison: str, pilots: int, participants: int, seed: int
) -> tuple[list[float], list[float]]:
    """p-values and Cohen's d of ``comparison`` (|det Phibar|) over ``pilots`` pilots."""
    design = default_design()
    plan = plan_from_design(design)
    p_values: list[float] = []
    effects: list[float] = []
    for pilot in range(pilots):
        records = run_local_pilot(teacher, participants, seed + pilot, design)
        analysis = analyse(records, plan, design.groups)
        contrast = next(
            c for c in analysis.comparisons if c.name == comparison and c.measure == MEASURE
        )
        test = contrast.test
        p_values.append(1.0 if test is None or test.p is None else test.p)
        effects.append(0.0 if test is None or test.cohens_d is None else test.cohens_d)
    return p_values, effects


def share_below(p_values: list[float], effects: list[float], alpha: float, positive: bool) -> float:
    hits = [p < alpha and (e > 0 or not positive) for p, e in zip(p_values, effects, strict=True)]
    return float(np.mean(hits))


def report_rate(label: str, rate: float, pilots: int, seconds: float) -> None:
    error = math.sqrt(max(rate * (1 - rate), 1e-12) / pilots)
    print(f"{label}: {rate:.3f} +- {error:.3f} (binomial SE) over {pilots} pilots, {seconds:.0f} s")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pilots", type=int, default=200)
    parser.add_argument("--participants", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--null-teacher", default="novice", help="non-learning teacher")
    args = parser.parse_args()
    n, k, seed = args.participants, args.pilots, args.seed
    print(f"pilots of {n} participants, {k} pilots per scenario, |det Phibar|, alpha 0.05")

    started = time.perf_counter()
    p, d = contrast_results(teacher_factory(args.null_teacher), "guidance", k, n, seed)
    report_rate(
        f"null ({args.null_teacher} in both groups), guidance P1 -> P3, share p < 0.05",
        share_below(p, d, 0.05, positive=False),
        k,
        time.perf_counter() - started,
    )

    started = time.perf_counter()
    learner = teacher_factory("learner", retention=0.3, transfer=0.5)
    p, d = contrast_results(learner, "guidance", k, n, seed + 10_000)
    report_rate(
        "learner (retention 0.3, transfer 0.5), guidance P1 -> P3 detected",
        share_below(p, d, 0.05, positive=True),
        k,
        time.perf_counter() - started,
    )
    median = statistics.median(d)
    plan = sample_size(median)
    print(
        f"  median Cohen's d {median:.2f} -> {plan.n_per_group} per group for power 0.8 "
        f"(achieved {plan.achieved_power:.3f})"
    )

    started = time.perf_counter()
    forgetful = teacher_factory("learner", retention=0.0, transfer=0.5)
    p, d = contrast_results(forgetful, "retention", k, n, seed + 20_000)
    report_rate(
        "learner with retention 0, retention P1 -> P5, share p < 0.05",
        share_below(p, d, 0.05, positive=False),
        k,
        time.perf_counter() - started,
    )

    with tempfile.TemporaryDirectory() as work_dir:
        started = time.perf_counter()
        data = run_pilot(learner, n, seed, work_dir=Path(work_dir), concurrency=8)
        total = time.perf_counter() - started
    print(
        f"HTTP pilot in-process: {n} learners, {len(data.records)} submissions, "
        f"{data.score_checks} score checks; bots {data.seconds:.1f} s, "
        f"with migration and export {total:.1f} s ({n / data.seconds:.1f} participants/s)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
