"""Benchmark: the server CPU of the replay's learnt movement (issue 11, SPEC section 7).

``GET /api/participants/me/trials/{phase}/{trial}/learnt?fps=`` rolls the submission's
Theta~ out from the skill's start and writes it and the target at ``fps``. This measures,
per robot (the pendulum's S1, the arm's A1), with time.process_time (median over batches):
- the learnt rollout alone (``learnt_rollout`` uncached: what a first request pays);
- the JSON of both movements at 60, 120 and 240 fps from a cached rollout (what each
  further request pays: another fps, a reload);
so that the cache of the rollout per submission (``LEARNT_ROLLOUTS_KEPT``) is judged by
what it saves against what a request costs anyway.

Run: .venv/bin/python bench/replay.py [--count 50]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from functools import partial

import numpy as np

from app.routes.api import learnt_json
from app.services.replay import LearntMovement, learnt_rollout
from app.teaching import Skill, get_skill, target_rollout

FPS = (60, 120, 240)


def _cpu_ms(work: Callable[[], object], count: int) -> float:
    """The median CPU milliseconds of ``work()`` over ``count`` runs."""
    samples = []
    for _ in range(count):
        started = time.process_time()
        work()
        samples.append((time.process_time() - started) * 1000)
    return statistics.median(samples)


def _theta(skill: Skill) -> tuple[tuple[float, ...], ...]:
    """Theta* a little off, as a participant's learnt controller is."""
    rng = np.random.default_rng(1)
    theta = skill.theta_star_matrix * (
        1 + 0.05 * rng.standard_normal(skill.theta_star_matrix.shape)
    )
    return tuple(tuple(float(v) for v in row) for row in theta)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=50)
    count = parser.parse_args().count
    print(f"CPU ms per request part, median of {count}")
    for name in ("S1", "A1"):
        skill = get_skill(name)
        theta = _theta(skill)
        target_rollout(skill)
        learnt_rollout.__wrapped__(skill, theta)  # compiled once before timing
        rollout_ms = _cpu_ms(partial(learnt_rollout.__wrapped__, skill, theta), count)
        movement = LearntMovement(
            phase=1, trial=1, skill=skill, learnt=learnt_rollout(skill, theta), diverged=False
        )
        json_ms = {fps: _cpu_ms(partial(learnt_json, movement, fps), count) for fps in FPS}
        sizes = {fps: len(learnt_json(movement, fps)) // 1024 for fps in FPS}
        steps = movement.learnt.times.size
        print(f"{skill.robot:8} {name}: learnt rollout ({steps} states) {rollout_ms:6.2f} ms")
        for fps in FPS:
            print(
                f"{'':8}     JSON of both at {fps:3} fps {json_ms[fps]:6.2f} ms ({sizes[fps]} kB)"
            )


if __name__ == "__main__":
    main()
