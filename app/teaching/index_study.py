"""Does a higher index mean a lower learning error? The study of random demonstration sets
(SPEC section 6, ``teachlab study --robot arm``).

The paper's w sweep is specific to the pendulum. For any robot this study draws
``n_sets`` random sets of N via points uniformly from the domain (seeded), and for each
skill and noise level sigma teaches the learner once per set (U = Theta* phi + eps,
eps ~ N(0, sigma^2 I)), rolls it out and records the set's index and E_RMSE. It reports
Spearman's rho between the two, the median and quartiles of E_RMSE in index bins, and
the machine teacher's optimal set (index 100) taught ``optimum_draws`` times for the same
skill and sigma, so a figure can mark it.
"""

from __future__ import annotations

import csv
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from app.teaching.learner import ridge_stack
from app.teaching.pendulum import target_rollout
from app.teaching.quality import _log_abs_det, d_efficiency, machine_teacher_optimum
from app.teaching.robots.base import Domain, Robot
from app.teaching.skills import A1, A2, Skill
from app.teaching.study import cell_rng

BIN_EDGES = tuple(float(v) for v in np.linspace(0.0, 100.0, 11))
"""Index bins of width 10 for the medians and quartiles of E_RMSE."""

Progress = Callable[[int], None]


@dataclass(frozen=True)
class IndexStudyConfig:
    """What to simulate; the defaults are SPEC section 6's study of the arm.

    Parameters
    ----------
    skills : tuple of Skill
        All of one robot.
    sigmas : tuple of float
    n_sets : int
        Random demonstration sets (the same sets for every skill and sigma).
    n_points : int
        Via points per set, N >= s.
    seed : int
    lam : float
    optimum_draws : int
        Noise draws the machine teacher's set is taught with, per skill and sigma.
    domain : Domain, optional
        Where the via points lie; the robot's default domain when None.
    """

    skills: tuple[Skill, ...] = (A1, A2)
    sigmas: tuple[float, ...] = (0.05, 0.1, 0.15)
    n_sets: int = 10_000
    n_points: int = 5
    seed: int = 0
    lam: float = 1e-6
    optimum_draws: int = 100
    domain: Domain | None = field(default=None)

    def __post_init__(self) -> None:
        names = [skill.name for skill in self.skills]
        if not names or len(set(names)) != len(names):
            raise ValueError(f"skills must be given once each and not be empty, got {names}")
        robots = sorted({skill.robot for skill in self.skills})
        if len(robots) != 1:
            raise ValueError(f"the skills must all be of one robot, got {', '.join(robots)}")
        if not self.sigmas or len(set(self.sigmas)) != len(self.sigmas):
            raise ValueError(f"sigmas must be given once each, got {list(self.sigmas)}")
        if not all(math.isfinite(s) and s >= 0 for s in self.sigmas):
            raise ValueError(f"sigmas must be finite and >= 0, got {list(self.sigmas)}")
        if self.n_sets < 2:
            raise ValueError(f"n_sets must be at least 2 (to rank), got {self.n_sets}")
        if self.optimum_draws < 1:
            raise ValueError(f"optimum_draws must be at least 1, got {self.optimum_draws}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if self.n_points < self.robot.n_features:
            raise ValueError(
                f"the {self.robot.name} needs N >= s = {self.robot.n_features} via points, "
                f"got {self.n_points}"
            )

    @property
    def robot(self) -> Robot:
        return self.skills[0].robot_model

    @property
    def study_domain(self) -> Domain:
        return self.robot.domain() if self.domain is None else self.domain

    @property
    def n_rollouts(self) -> int:
        """Learnt rollouts the study runs (random sets and the machine teacher's draws)."""
        return len(self.skills) * len(self.sigmas) * (self.n_sets + self.optimum_draws)


@dataclass(frozen=True)
class IndexCell:
    """One (skill, sigma): arrays with one entry per random set, then the optimum's draws."""

    skill: str
    sigma: float
    e_rmse: NDArray[np.float64]
    e_l2: NDArray[np.float64]
    diverged: NDArray[np.bool_]
    optimum_e_rmse: NDArray[np.float64]
    spearman_rho: float | None
    spearman_p: float | None


@dataclass(frozen=True)
class IndexStudyResult:
    config: IndexStudyConfig
    points: NDArray[np.float64]
    """The random sets, shape (n_sets, N, n)."""
    index: NDArray[np.float64]
    """The index of every set, shape (n_sets,)."""
    optimum_points: NDArray[np.float64]
    cells: tuple[IndexCell, ...]


def _name_key(name: str) -> int:
    return int.from_bytes(name.encode("utf-8"), "little")


def draw_sets(config: IndexStudyConfig) -> NDArray[np.float64]:
    """The random demonstration sets, (n_sets, N, n), uniform in the domain; seeded."""
    robot = config.robot
    rng = np.random.default_rng(
        np.random.SeedSequence([config.seed, _name_key(robot.name), config.n_points])
    )
    flat = robot.sample_domain(rng, config.n_sets * config.n_points, config.study_domain)
    return flat.reshape(config.n_sets, config.n_points, len(robot.coordinates))


def set_indices(config: IndexStudyConfig, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The index (SPEC section 6) of every set in ``points`` (M, N, n), in [0, 100]."""
    robot, domain = config.robot, config.study_domain
    phibar = robot.normalised_features(points.reshape(-1, points.shape[-1]), domain)
    log_volume = _log_abs_det(phibar.reshape(points.shape[0], points.shape[1], -1))
    optimum = machine_teacher_optimum(robot.name, domain, config.n_points)
    return d_efficiency(np.exp(log_volume), optimum.volume, robot.n_features)


def _teach(
    config: IndexStudyConfig, skill: Skill, features: NDArray[np.float64], eps: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    theta_star = skill.theta_star_matrix
    actions = features @ theta_star.T + eps
    thetas = ridge_stack(features, actions, config.lam)
    e_rmse, diverged = config.robot.batch_rmse(thetas, target_rollout(skill))
    e_l2 = np.sqrt(np.sum((thetas - theta_star) ** 2, axis=(1, 2)))
    return e_rmse, e_l2, diverged


def run_index_study(config: IndexStudyConfig, progress: Progress | None = None) -> IndexStudyResult:
    """Run every (skill, sigma); ``progress`` is called with the rollouts just done."""
    # Imported here: scipy.stats is slow to import and only the summary needs it.
    # scipy ships no type hints (unless scipy-stubs is installed).
    from scipy.stats import spearmanr  # type: ignore[import-untyped, unused-ignore]

    robot = config.robot
    points = draw_sets(config)
    index = set_indices(config, points)
    n_coordinates = len(robot.coordinates)
    features = robot.features(points.reshape(-1, n_coordinates)).reshape(
        config.n_sets, config.n_points, robot.n_features
    )
    optimum = machine_teacher_optimum(robot.name, config.study_domain, config.n_points)
    optimum_features = np.broadcast_to(
        robot.features(optimum.points), (config.optimum_draws, config.n_points, robot.n_features)
    )
    cells = []
    for skill in config.skills:
        for sigma in config.sigmas:
            rng = cell_rng(config.seed, skill, sigma, 0)
            eps = rng.normal(0.0, sigma, size=(config.n_sets, config.n_points, robot.n_outputs))
            optimum_eps = rng.normal(
                0.0, sigma, size=(config.optimum_draws, config.n_points, robot.n_outputs)
            )
            e_rmse, e_l2, diverged = _teach(config, skill, features, eps)
            optimum_e_rmse, _, _ = _teach(config, skill, np.array(optimum_features), optimum_eps)
            rho = spearmanr(index, e_rmse)
            statistic, p_value = float(rho.statistic), float(rho.pvalue)
            finite = math.isfinite(statistic) and math.isfinite(p_value)
            cells.append(
                IndexCell(
                    skill=skill.name,
                    sigma=sigma,
                    e_rmse=e_rmse,
                    e_l2=e_l2,
                    diverged=diverged,
                    optimum_e_rmse=optimum_e_rmse,
                    spearman_rho=statistic if finite else None,
                    spearman_p=p_value if finite else None,
                )
            )
            if progress is not None:
                progress(config.n_sets + config.optimum_draws)
    return IndexStudyResult(
        config=config,
        points=points,
        index=index,
        optimum_points=np.array(optimum.points),
        cells=tuple(cells),
    )


def index_bins(
    index: NDArray[np.float64], e_rmse: NDArray[np.float64]
) -> list[tuple[float, float, int, float, float, float]]:
    """(low, high, sets, median, q25, q75) of E_RMSE for every non-empty index bin of
    :data:`BIN_EDGES` (the last bin holds 100)."""
    rows = []
    for number, (low, high) in enumerate(itertools.pairwise(BIN_EDGES)):
        last = number == len(BIN_EDGES) - 2
        inside = (index >= low) & ((index <= high) if last else (index < high))
        values = e_rmse[inside]
        if values.size:
            q25, median, q75 = (float(v) for v in np.quantile(values, (0.25, 0.5, 0.75)))
            rows.append((low, high, int(values.size), median, q25, q75))
    return rows


def _number(value: float | None) -> str:
    return "" if value is None else f"{value:.10g}"


def _write_rows(path: Path, header: list[str], rows: list[list[object]]) -> None:
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(header)
        writer.writerows(rows)


def _write_figure(path: Path, result: IndexStudyResult) -> None:
    skills = list(dict.fromkeys(cell.skill for cell in result.cells))
    figure = Figure(figsize=(5 * len(skills), 4), layout="constrained")
    panels = np.atleast_1d(figure.subplots(1, len(skills)))
    for axis, skill in zip(panels, skills, strict=True):
        for cell in (c for c in result.cells if c.skill == skill):
            rows = index_bins(result.index, cell.e_rmse)
            centre = np.array([(r[0] + r[1]) / 2 for r in rows])
            median = np.array([r[3] for r in rows])
            (line,) = axis.plot(centre, median, marker="o", label=f"σ = {cell.sigma:g}")
            axis.fill_between(
                centre,
                [r[4] for r in rows],
                [r[5] for r in rows],
                color=line.get_color(),
                alpha=0.2,
            )
            axis.scatter(result.index, cell.e_rmse, s=1, color=line.get_color(), alpha=0.05)
            q25, m, q75 = np.quantile(cell.optimum_e_rmse, (0.25, 0.5, 0.75))
            axis.errorbar(
                [100.0],
                [m],
                yerr=[[m - q25], [q75 - m]],
                marker="*",
                markersize=12,
                color=line.get_color(),
                markeredgecolor="black",
                capsize=3,
            )
        axis.set_title(f"{skill} (★ the machine teacher's set)")
        axis.set_xlabel("index (100 = machine teacher's optimum)")
        axis.set_ylabel("$E_{RMSE}$")
        axis.set_yscale("log")
        axis.set_xlim(0, 102)
        axis.legend()
    figure.suptitle("E_RMSE against the index: median and quartiles per index bin")
    # No software version or date in the file, so the same seed gives the same bytes.
    figure.savefig(path, format="png", dpi=120, metadata={"Software": None})


def write_index_study_outputs(result: IndexStudyResult, out_dir: Path) -> list[Path]:
    """Write ``<robot>_sets.csv`` (index, E_RMSE, E_l2, diverged of every set per skill and
    sigma), ``<robot>_bins.csv`` (median and quartiles of E_RMSE per index bin),
    ``<robot>_summary.csv`` (Spearman's rho, diverged, the machine teacher's E_RMSE),
    ``<robot>_optimum.csv`` (its via points) and ``<robot>_study.png``.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    robot = result.config.robot
    stem = robot.name
    sets_rows: list[list[object]] = []
    bins_rows: list[list[object]] = []
    summary_rows: list[list[object]] = []
    for cell in result.cells:
        for number in range(result.index.size):
            sets_rows.append(
                [
                    cell.skill,
                    cell.sigma,
                    number + 1,
                    f"{result.index[number]:.10g}",
                    f"{cell.e_rmse[number]:.10g}",
                    f"{cell.e_l2[number]:.10g}",
                    int(cell.diverged[number]),
                ]
            )
        for low, high, count, median, q25, q75 in index_bins(result.index, cell.e_rmse):
            bins_rows.append(
                [
                    cell.skill,
                    cell.sigma,
                    f"{low:g}",
                    f"{high:g}",
                    count,
                    f"{median:.10g}",
                    f"{q25:.10g}",
                    f"{q75:.10g}",
                ]
            )
        q25, median, q75 = np.quantile(cell.optimum_e_rmse, (0.25, 0.5, 0.75))
        summary_rows.append(
            [
                cell.skill,
                cell.sigma,
                result.index.size,
                _number(cell.spearman_rho),
                _number(cell.spearman_p),
                int(cell.diverged.sum()),
                f"{np.median(cell.e_rmse):.10g}",
                f"{median:.10g}",
                f"{q25:.10g}",
                f"{q75:.10g}",
            ]
        )
    paths = [out_dir / f"{stem}_{name}" for name in ("sets.csv", "bins.csv", "summary.csv")]
    _write_rows(
        paths[0], ["skill", "sigma", "set", "index", "e_rmse", "e_l2", "diverged"], sets_rows
    )
    _write_rows(
        paths[1],
        [
            "skill",
            "sigma",
            "index_low",
            "index_high",
            "sets",
            "e_rmse_median",
            "e_rmse_q25",
            "e_rmse_q75",
        ],
        bins_rows,
    )
    _write_rows(
        paths[2],
        [
            "skill",
            "sigma",
            "sets",
            "spearman_rho",
            "spearman_p",
            "diverged",
            "e_rmse_median",
            "optimum_e_rmse_median",
            "optimum_e_rmse_q25",
            "optimum_e_rmse_q75",
        ],
        summary_rows,
    )
    optimum_path = out_dir / f"{stem}_optimum.csv"
    _write_rows(
        optimum_path,
        ["point", *robot.coordinate_names],
        [[i + 1, *(f"{v:.10g}" for v in row)] for i, row in enumerate(result.optimum_points)],
    )
    png_path = out_dir / f"{stem}_study.png"
    _write_figure(png_path, result)
    return [*paths, optimum_path, png_path]
