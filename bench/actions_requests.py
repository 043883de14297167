"""Benchmark: the server CPU of a submission request in actions mode against one in states
mode, end to end (issue 11: "A submission in actions mode costs no more server CPU than one
in states mode"); bench/actions.py times the science alone.

A pendulum study whose phases alternate between chosen states and actions at given states
(N = 3 each, the same states), several trials each, on a fresh SQLite database. Control
participants (no feedback) walk it through the real app in this process (FastAPI's
TestClient, so the routes, validation, services and database all run here), and each
``POST /api/participants/me/demonstrations`` is timed with time.process_time (the whole
process, its threads included). States and actions requests alternate phase by phase, so
the load of the shared machine falls on both alike; the figures are medians.

Run: .venv/bin/python bench/actions_requests.py [--participants 4]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from fastapi.testclient import TestClient

from app.config import Settings
from app.db import migrate_to_head
from app.design import parse_design
from app.main import create_app

GIVEN = [(0.5, -1.0), (-1.0, 2.0), (2.0, 0.0)]
PHASE_PAIRS = 4
TRIALS = 5


def study_text() -> str:
    """PHASE_PAIRS pairs of a states phase and an actions phase, TRIALS trials each."""
    given = ", ".join(f"{{q = {q}, qd = {qd}}}" for q, qd in GIVEN)
    phases = []
    for _ in range(PHASE_PAIRS):
        phases.append(f'[[phases]]\nskill = "S1"\ntrials = {TRIALS}\n')
        phases.append(
            f'[[phases]]\nskill = "S1"\ntrials = {TRIALS}\ndemonstration = "actions"\n'
            f"given_states = [{given}]\nu_max = 20.0\n"
        )
    comparison = (
        '[[comparisons]]\nname = "block"\nmeasure = ["e_l2"]\n'
        "earlier = {phase = 1}\nlater = {phase = 2}\n"
    )
    return 'skills = ["S1", "S2"]\npoints_per_trial = 3\n\n' + "\n".join(phases) + comparison


def run(participants: int) -> dict[str, list[float]]:
    design = parse_design(study_text())
    rng = np.random.default_rng(3)
    seconds: dict[str, list[float]] = {"states": [], "actions": []}
    with tempfile.TemporaryDirectory() as folder:
        url = f"sqlite:///{Path(folder) / 'bench.db'}"
        migrate_to_head(url)
        app = create_app(
            Settings(database_url=url, admin_token="bench-admin-token-0123456789"), design
        )
        with TestClient(app) as client:
            for _ in range(participants):
                token = client.post("/api/participants", json={"consent": True}).json()["token"]
                client.cookies.clear()
                headers = {"Authorization": f"Bearer {token}"}
                for phase in range(1, design.phases_total + 1):
                    mode = design.phase(phase).demonstration
                    for trial in range(1, TRIALS + 1):
                        body: dict[str, object] = {"phase": phase, "trial": trial}
                        if mode == "states":
                            body["points"] = [{"q": q, "qd": qd} for q, qd in GIVEN]
                        else:
                            body["actions"] = [float(u) for u in rng.uniform(-5, 5, len(GIVEN))]
                        start = time.process_time()
                        response = client.post(
                            "/api/participants/me/demonstrations", json=body, headers=headers
                        )
                        seconds[mode].append(time.process_time() - start)
                        assert response.status_code == 201, response.text
        app.state.engine.dispose()
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=4)
    args = parser.parse_args()
    seconds = run(args.participants)
    states, actions = (float(np.median(seconds[m])) for m in ("states", "actions"))
    print(
        f"pendulum, 3 states, per submission request (median of {len(seconds['states'])} "
        f"each, process CPU): states mode {states * 1e3:.2f} ms, actions mode "
        f"{actions * 1e3:.2f} ms, ratio {actions / states:.2f} (goal <= 1)"
    )


if __name__ == "__main__":
    main()
