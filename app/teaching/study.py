"""The paper's simulation study (section "Role of Demonstration Optimality", SPEC section 3).

Two demonstrated states x1 = phi^-1((1, 0)) = (pi/2, 0) and x2 = phi^-1((cos w, sin w)) =
(arcsin(cos w), sin w) put the raw feature columns at the angle w of eq. Phi2d, so
|det Phi| = |sin w|. For each skill, noise level sigma and w = k pi/36 (k = 1..18) the
learner is taught ``trials`` times with fresh noise and its E_RMSE and E_l2 are recorded.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from app.teaching.demonstration import teacher_actions
from app.teaching.features import PendulumFeatures
from app.teaching.learner import RidgeLearner
from app.teaching.metrics import l2_error
from app.teaching.pendulum import batch_rmse, target_rollout
from app.teaching.skills import S1, S2, Skill

N_ANGLES = 18
"""The grid w = k pi/36, k = 1..18, runs from pi/36 to pi/2."""

QUANTILES = (0.05, 0.25, 0.75, 0.95)

Progress = Callable[[int], None]


@dataclass(frozen=True)
class StudyConfig:
    """What to simulate; the defaults are the paper's study (54,000 learnt rollouts).

    Parameters
    ----------
    skills : tuple of Skill
    sigmas : tuple of float
        Noise standard deviations of the teacher's actions.
    trials : int
        Teaching repetitions per (skill, sigma, w).
    seed : int
        Root of the noise draws; each cell (skill, sigma, k) has its own stream.
    lam : float
        The learner's ridge parameter.
    """

    skills: tuple[Skill, ...] = (S1, S2)
    sigmas: tuple[float, ...] = (0.05, 0.1, 0.15)
    trials: int = 500
    seed: int = 0
    lam: float = 1e-6

    def __post_init__(self) -> None:
        names = [skill.name for skill in self.skills]
        if not names or len(set(names)) != len(names):
            raise ValueError(f"skills must be given once each and not be empty, got {names}")
        if not self.sigmas or len(set(self.sigmas)) != len(self.sigmas):
            raise ValueError(f"sigmas must be given once each, got {list(self.sigmas)}")
        if not all(math.isfinite(s) and s >= 0 for s in self.sigmas):
            raise ValueError(f"sigmas must be finite and >= 0, got {list(self.sigmas)}")
        if self.trials < 1:
            raise ValueError(f"trials must be at least 1, got {self.trials}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")

    @property
    def angles(self) -> NDArray[np.float64]:
        """The angles w = k pi/36, k = 1..18."""
        return np.arange(1, N_ANGLES + 1) * math.pi / 36

    @property
    def n_rollouts(self) -> int:
        """Learnt rollouts the study runs."""
        return len(self.skills) * len(self.sigmas) * N_ANGLES * self.trials


@dataclass(frozen=True)
class CellResult:
    """The trials of one (skill, sigma, k); arrays have one entry per trial."""

    skill: str
    sigma: float
    k: int
    w: float
    abs_det_phi: float
    e_rmse: NDArray[np.float64]
    e_l2: NDArray[np.float64]
    diverged: NDArray[np.bool_]


@dataclass(frozen=True)
class StudyResult:
    config: StudyConfig
    cells: tuple[CellResult, ...]


def demonstration_states(w: float) -> NDArray[np.float64]:
    """x1 = (pi/2, 0) and x2 = (arcsin(cos w), sin w), whose raw features are eq. Phi2d."""
    return np.array([[math.pi / 2, 0.0], [math.asin(math.cos(w)), math.sin(w)]])


def cell_rng(seed: int, skill: Skill, sigma: float, k: int) -> np.random.Generator:
    """The noise stream of one cell, keyed by the skill's name and sigma's exact value, so
    adding or dropping skills or noise levels leaves every other cell's draws unchanged."""
    name_key = int.from_bytes(skill.name.encode("utf-8"), "little")
    sigma_key = int(np.float64(sigma).view(np.uint64))
    return np.random.default_rng(np.random.SeedSequence([seed, name_key, sigma_key, k]))


def run_cell(config: StudyConfig, skill: Skill, sigma: float, k: int) -> CellResult:
    """Teach ``skill`` ``config.trials`` times at w = k pi/36 with noise ``sigma``."""
    w = k * math.pi / 36
    features = PendulumFeatures().transform(demonstration_states(w))
    rng = cell_rng(config.seed, skill, sigma, k)
    actions, _ = teacher_actions(skill.theta_star, features, sigma, rng, n_draws=config.trials)
    thetas = RidgeLearner(lam=config.lam).fit(features, actions).coef_
    e_rmse, diverged = batch_rmse(thetas, target_rollout(skill))
    return CellResult(
        skill=skill.name,
        sigma=sigma,
        k=k,
        w=w,
        abs_det_phi=abs(float(np.linalg.det(features))),
        e_rmse=e_rmse,
        e_l2=np.array([l2_error(theta, skill.theta_star) for theta in thetas]),
        diverged=diverged,
    )


def run_study(config: StudyConfig, progress: Progress | None = None) -> StudyResult:
    """Run every cell; ``progress`` is called with the number of rollouts just done.

    Memory stays O(trials) per cell: the learnt rollouts' states are never stored.
    """
    cells = []
    for skill in config.skills:
        for sigma in config.sigmas:
            for k in range(1, N_ANGLES + 1):
                cells.append(run_cell(config, skill, sigma, k))
                if progress is not None:
                    progress(config.trials)
    return StudyResult(config=config, cells=tuple(cells))


def _sd(values: NDArray[np.float64]) -> float:
    return float(np.std(values, ddof=1)) if values.size > 1 else 0.0


def _series_stem(skill: str, sigma: float) -> str:
    """The paper's table names: S1 with sigma 0.15 -> ``s1_015``; 0.125 -> ``s1_0125``."""
    slug = re.sub(r"[^a-z0-9]+", "_", skill.lower()).strip("_") or "skill"
    text = f"{sigma:.2f}" if float(f"{sigma:.2f}") == sigma else repr(float(sigma))
    return f"{slug}_{text.replace('.', '')}"


def _write_dat(path: Path, cells: list[CellResult], metric: str) -> None:
    lines = ["x y high low"]
    for cell in cells:
        values = getattr(cell, metric)
        mean, sd = float(np.mean(values)), _sd(values)
        lines.append(f"{cell.w:.10g} {mean:.10g} {mean + 0.1 * sd:.10g} {mean - 0.1 * sd:.10g}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _write_csv(path: Path, result: StudyResult) -> None:
    stats = ["mean", "sd", "median", *(f"q{round(100 * q):02d}" for q in QUANTILES)]
    header = ["skill", "sigma", "k", "w", "abs_det_phi", "trials"]
    header += [f"{metric}_{stat}" for metric in ("e_rmse", "e_l2") for stat in stats]
    header.append("diverged")
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(header)
        for cell in result.cells:
            row: list[object] = [cell.skill, cell.sigma, cell.k, f"{cell.w:.10g}"]
            row += [f"{cell.abs_det_phi:.10g}", cell.e_rmse.size]
            for values in (cell.e_rmse, cell.e_l2):
                summary = [float(np.mean(values)), _sd(values), float(np.median(values))]
                summary += [float(v) for v in np.quantile(values, QUANTILES)]
                row += [f"{v:.10g}" for v in summary]
            row.append(int(cell.diverged.sum()))
            writer.writerow(row)


def _write_figure(path: Path, series: dict[str, list[CellResult]]) -> None:
    figure = Figure(figsize=(10, 4), layout="constrained")
    panels = figure.subplots(1, 2)
    for (metric, label), axis in zip(
        (("e_rmse", "$E_{RMSE}$"), ("e_l2", "$E_{l2}$")), panels, strict=True
    ):
        for cells in series.values():
            w = np.array([cell.w for cell in cells])
            mean = np.array([np.mean(getattr(cell, metric)) for cell in cells])
            sd = np.array([_sd(getattr(cell, metric)) for cell in cells])
            (line,) = axis.plot(w, mean, label=f"{cells[0].skill}, σ = {cells[0].sigma:g}")
            axis.fill_between(
                w, mean - 0.1 * sd, mean + 0.1 * sd, color=line.get_color(), alpha=0.3
            )
        axis.set_xlabel("w (rad)")
        axis.set_ylabel(label)
        axis.set_xlim(0, 1.58)
    panels[0].set_yscale("log")
    panels[1].set_ylim(bottom=0)
    panels[1].legend()
    figure.suptitle("Error in behaviour reproduced by the learner and learnt model (mean ± 0.1 sd)")
    # No software version or date in the file, so the same seed gives the same bytes.
    figure.savefig(path, format="png", dpi=120, metadata={"Software": None})


def write_study_outputs(result: StudyResult, out_dir: Path) -> list[Path]:
    """Write the paper's .dat tables, ``study.csv`` and ``study.png`` directly into ``out_dir``.

    Per (skill, sigma): ``<skill>_<sigma>.dat`` (E_RMSE) and ``<skill>_<sigma>_l2.dat``
    (E_l2) with the columns ``x y high low``: x = w, y = the mean over trials and
    high/low = mean +- 0.1 sd (sample sd), as the paper's figure plots them. The CSV holds
    mean, sd, median and quantiles of both errors and the number of diverged rollouts.

    Returns
    -------
    list of Path
        The files written, tables first.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    series: dict[str, list[CellResult]] = {}
    for cell in result.cells:
        series.setdefault(_series_stem(cell.skill, cell.sigma), []).append(cell)
    written = []
    for stem, cells in series.items():
        for suffix, metric in (("", "e_rmse"), ("_l2", "e_l2")):
            path = out_dir / f"{stem}{suffix}.dat"
            _write_dat(path, cells, metric)
            written.append(path)
    csv_path = out_dir / "study.csv"
    _write_csv(csv_path, result)
    png_path = out_dir / "study.png"
    _write_figure(png_path, series)
    return [*written, csv_path, png_path]
