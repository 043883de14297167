"""A pilot's outputs: the analysis report of what was stored, and the sample-size plan.

The folder gets the analysis's own report (``report.md``, ``report.html``,
``analysis.json`` and the figure, from ``app.analysis.report.write_report``), plus
``pilot.md`` (how the pilot ran and the sample size each comparison calls for) and
``power.json`` (the same plan for programs).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from app.analysis import analyse, plan_from_design
from app.analysis.report import analysis_json, write_report
from app.bots.pilot import PilotData
from app.bots.power import contrast_powers, power_table_markdown
from app.design import StudyDesign


@dataclass(frozen=True)
class PilotDescription:
    """How a pilot was run, for its report."""

    teacher: str
    participants: int
    seed: int
    server: str
    retention: float | None = None
    transfer: float | None = None
    max_checks: int | None = None


def write_pilot_report(
    data: PilotData,
    design: StudyDesign,
    description: PilotDescription,
    out_dir: Path,
    *,
    alpha: float = 0.05,
    power: float = 0.8,
) -> list[Path]:
    """Analyse ``data`` by ``design``'s plan and write every output into ``out_dir``.

    Returns the written paths.

    Raises
    ------
    ValueError
        When the pilot stored no submissions.
    OSError
        When ``out_dir`` cannot be written.
    """
    analysis = analyse(data.records, plan_from_design(design), design.groups)
    written = write_report(analysis, out_dir, design.robot_model.decade_measures)
    document = analysis_json(analysis)
    powers = contrast_powers(document, alpha, power)
    pilot_md = out_dir / "pilot.md"
    pilot_md.write_text(
        _pilot_markdown(data, description, document)
        + "\n\n"
        + power_table_markdown(powers, alpha, power)
        + "\n",
        encoding="utf-8",
    )
    power_json = out_dir / "power.json"
    plan = {"alpha": alpha, "power": power, "comparisons": [asdict(row) for row in powers]}
    power_json.write_text(json.dumps(plan, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return [*written, pilot_md, power_json]


def _pilot_markdown(
    data: PilotData, description: PilotDescription, document: dict[str, Any]
) -> str:
    groups = ", ".join(f"{n} {group}" for group, n in document["n_participants"].items())
    lines = [
        "# Pilot with simulated teachers",
        "",
        f"- teacher: `{description.teacher}`",
    ]
    if description.retention is not None:
        lines.append(
            f"- retention {description.retention:g}, transfer {description.transfer:g}, "
            f"at most {description.max_checks} score checks per guided trial"
        )
    lines += [
        f"- participants: {description.participants} ({groups}), seed {description.seed}",
        f"- server: {description.server}",
        f"- submissions stored: {len(data.records)}, score checks: {data.score_checks}, "
        f"diverged rollouts: {document['n_diverged']}",
        f"- the bots took {data.seconds:.1f} s",
        "",
        "The analysis of what the server stored is in `report.md` (and `report.html`).",
    ]
    return "\n".join(lines)
