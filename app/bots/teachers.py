"""Simulated teachers of the robot: the participants of a pilot study.

A teacher sees what a participant sees in a trial (the target behaviour as it is played
back, the slider box, whether the score may be checked) and picks the via points to submit.
In a guided trial the driver of the study asks the teacher for a :class:`ScoreSearch`, an
ask/tell loop: the teacher proposes points, the driver fetches their score (over HTTP or from
the science core) and tells it back. A teacher that does not learn from guidance returns a
search that never asks, so it never sees a score; no teacher asks outside a guided trial
because the driver only opens a search in one.

Every teacher draws from its own seeded generator, so a pilot is reproducible, and every
point it returns lies on the sliders' grid inside the box, as a browser would send it.

In a trial of actions (SPEC section 7) the teacher is shown given states instead and sets
an action at each (:meth:`Teacher.choose_action`), inside the trial's bound |a| <= u_max or
F_max; where the study shows the optimal action after each, the driver tells it
(:meth:`Teacher.see_optimal_action`), and it is told when the trial's actions are submitted
(:meth:`Teacher.finish_action_trial`). :func:`app.bots.session.give_actions` runs that loop.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import ClassVar, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.teaching import (
    Domain,
    Skill,
    clip_actions,
    machine_teacher_optimum,
    optimal_actions,
    optimal_demonstrations,
)

Points = NDArray[np.float64]
"""Via points as rows of the robot's coordinates: (q, qd) for the pendulum, shape (N, 2);
(px, py, pxd, pyd) for the arm, shape (N, 4)."""

Action = NDArray[np.float64]
"""One action, shape (m,): the pendulum's torque (u,), the arm's force (fx, fy)."""


@dataclass(frozen=True)
class SliderBox:
    """The sliders of a trial: the box q in ``q_range``, qd in ``qd_range`` and the step sizes.

    As on the participant page (``app.routes.pages.SliderRange``) a slider takes the whole
    multiples of its step that lie inside the box: whole degrees for the angle and 0.1 rad/s
    for the velocity by default. :meth:`snap` puts points there.
    """

    q_range: tuple[float, float] = (-math.pi, math.pi)
    qd_range: tuple[float, float] = (-5.0, 5.0)
    q_step: float = math.pi / 180
    qd_step: float = 0.1
    names: ClassVar[tuple[str, ...]] = ("q", "qd")
    n_coordinates: ClassVar[int] = 2

    def __post_init__(self) -> None:
        for name, (low, high) in (("q_range", self.q_range), ("qd_range", self.qd_range)):
            if not (math.isfinite(low) and math.isfinite(high) and low < high):
                raise ValueError(f"{name} must be finite with min < max, got {(low, high)}")
        if not (self.q_step > 0 and self.qd_step > 0):
            raise ValueError("slider steps must be > 0")
        if np.any(self._first_step > self._last_step):
            raise ValueError("the box is narrower than one slider step")

    @property
    def low(self) -> NDArray[np.float64]:
        return np.array([self.q_range[0], self.qd_range[0]])

    @property
    def high(self) -> NDArray[np.float64]:
        return np.array([self.q_range[1], self.qd_range[1]])

    @property
    def span(self) -> NDArray[np.float64]:
        return self.high - self.low

    @property
    def v_max(self) -> float:
        """The velocity bound V of the index's normalisation (the box is symmetric in qd)."""
        return max(abs(self.qd_range[0]), abs(self.qd_range[1]))

    @property
    def _steps(self) -> NDArray[np.float64]:
        return np.array([self.q_step, self.qd_step])

    @property
    def _first_step(self) -> NDArray[np.float64]:
        # A hair of tolerance so that a bound on the grid (pi = 180 degrees) counts as on it.
        return np.ceil(self.low / self._steps - 1e-9)

    @property
    def _last_step(self) -> NDArray[np.float64]:
        return np.floor(self.high / self._steps + 1e-9)

    def snap(self, points: ArrayLike) -> Points:
        """The nearest slider positions: whole multiples of the steps, inside the box."""
        arr = np.asarray(points, dtype=float).reshape(-1, 2)
        steps = np.clip(np.round(arr / self._steps), self._first_step, self._last_step)
        return np.clip(steps * self._steps, self.low, self.high)

    def uniform(self, rng: np.random.Generator, n_points: int) -> Points:
        """``n_points`` slider positions drawn uniformly from the box."""
        return self.snap(rng.uniform(self.low, self.high, size=(n_points, 2)))


@dataclass(frozen=True)
class WorkspaceBox:
    """The via points of a robot with a workspace (the arm): a box of named coordinates, cut
    by the reach of its position (the first two coordinates), each set on a grid of
    ``steps`` as the page's drag and number inputs do.

    Attributes
    ----------
    robot : str
        The robot's name (for the machine teacher's optimum).
    names : tuple of str
        The coordinates, e.g. ("px", "py", "pxd", "pyd").
    bounds : tuple of (float, float)
        Each coordinate's [min, max].
    max_reach : float or None
        The largest |position|; None for no workspace limit.
    steps : tuple of float
        The grid of each coordinate (default 0.01).
    setting_error : tuple of float
        A person's standard error in setting each coordinate (a novice's aim).
    """

    robot: str
    names: tuple[str, ...]
    bounds: tuple[tuple[float, float], ...]
    max_reach: float | None = None
    steps: tuple[float, ...] = ()
    setting_error: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if len(self.bounds) != len(self.names) or not self.names:
            raise ValueError("a box needs one (min, max) per coordinate")
        for name, (low, high) in zip(self.names, self.bounds, strict=True):
            if not (math.isfinite(low) and math.isfinite(high) and low < high):
                raise ValueError(f"{name} must be finite with min < max, got {(low, high)}")
        if not self.steps:
            object.__setattr__(self, "steps", (0.01,) * len(self.names))
        if not self.setting_error:
            # A dragged position is off by a few centimetres, a velocity arrow by 0.1 m/s.
            errors = (0.05,) * 2 + (0.1,) * (len(self.names) - 2)
            object.__setattr__(self, "setting_error", errors)

    @property
    def n_coordinates(self) -> int:
        return len(self.names)

    @property
    def low(self) -> NDArray[np.float64]:
        return np.array([low for low, _ in self.bounds])

    @property
    def high(self) -> NDArray[np.float64]:
        return np.array([high for _, high in self.bounds])

    @property
    def span(self) -> NDArray[np.float64]:
        return self.high - self.low

    @property
    def v_max(self) -> float:
        """The largest |velocity| (the coordinates after the position)."""
        return float(np.max(np.abs(np.concatenate((self.low[2:], self.high[2:])))))

    def domain(self) -> Domain:
        return Domain(
            names=self.names, low=tuple(self.low), high=tuple(self.high), max_reach=self.max_reach
        )

    def snap(self, points: ArrayLike) -> Points:
        """The nearest grid positions inside the box; a position beyond the reach is pulled
        back onto it along its ray, then rounded towards the origin, so it stays inside."""
        steps = np.asarray(self.steps)
        arr = np.asarray(points, dtype=float).reshape(-1, self.n_coordinates)
        snapped = np.clip(np.round(arr / steps) * steps, self.low, self.high)
        if self.max_reach is None:
            return snapped
        distance = np.hypot(snapped[:, 0], snapped[:, 1])
        beyond = distance > self.max_reach
        if np.any(beyond):
            pulled = snapped[beyond, :2] * (self.max_reach / distance[beyond])[:, None]
            snapped[beyond, :2] = np.trunc(pulled / steps[:2]) * steps[:2]
        return np.clip(snapped, self.low, self.high)

    def uniform(self, rng: np.random.Generator, n_points: int) -> Points:
        """``n_points`` grid positions drawn uniformly from the box within the reach."""
        accepted: list[Points] = []
        count = 0
        while count < n_points:
            batch = rng.uniform(self.low, self.high, size=(2 * n_points, self.n_coordinates))
            if self.max_reach is not None:
                batch = batch[np.hypot(batch[:, 0], batch[:, 1]) <= self.max_reach]
            accepted.append(batch)
            count += batch.shape[0]
        return self.snap(np.concatenate(accepted)[:n_points])


Box = SliderBox | WorkspaceBox
"""The via points' controls of a trial: the pendulum's sliders or a workspace."""


@dataclass(frozen=True)
class Trial:
    """What a participant is shown in one phase.

    Attributes
    ----------
    phase : int
        The 1-based phase number.
    skill : str
        The name of the skill being taught.
    guided : bool
        Whether the score may be checked in this trial.
    n_points : int
        How many via points to submit.
    box : SliderBox or WorkspaceBox
        The via points' controls.
    times : ndarray, shape (M,)
        Frame times of the target behaviour's playback [s].
    states : ndarray, shape (M, n)
        The target state in each frame, in the box's coordinates ((q, qd) for the pendulum).
    trial : int
        The 1-based trial of the phase (1 in a phase of one trial).
    """

    phase: int
    skill: str
    guided: bool
    n_points: int
    box: Box
    times: NDArray[np.float64] = field(compare=False, repr=False)
    states: NDArray[np.float64] = field(compare=False, repr=False)
    trial: int = 1


@dataclass(frozen=True)
class ActionTrial:
    """What a participant is shown in one trial of an actions phase.

    Attributes
    ----------
    phase, trial : int
        The 1-based phase and trial numbers.
    skill : Skill
        The skill being taught (a machine teacher knows its Theta*; a simulated person
        aims at it).
    given_states : ndarray, shape (N, n)
        The study's given states, in the robot's coordinates.
    bound : float
        The largest |a| the page lets the participant set: u_max or F_max.
    shows_optimal_action : bool
        Whether the optimal action is shown after each confirmed action (feedback
        ``optimal_action``).
    """

    phase: int
    trial: int
    skill: Skill
    given_states: NDArray[np.float64] = field(compare=False, repr=False)
    bound: float
    shows_optimal_action: bool

    def __post_init__(self) -> None:
        if not (math.isfinite(self.bound) and self.bound > 0):
            raise ValueError(f"the action bound must be a finite number > 0, got {self.bound}")

    @property
    def n_outputs(self) -> int:
        """m, the components of an action: 1 for a torque, 2 for a planar force."""
        return self.skill.robot_model.n_outputs

    @property
    def n_states(self) -> int:
        return int(self.given_states.shape[0])

    def optimal_action(self, index: int) -> Action:
        """Theta* phi(x) at given state ``index`` (0-based), not clipped to the bound."""
        return optimal_actions(self.skill, self.given_states[index : index + 1])[0]

    def within_bound(self, action: ArrayLike) -> Action:
        """``action`` pulled back onto |a| <= bound along its ray (as the page's arrow or
        slider stops at its end)."""
        return clip_actions(np.reshape(action, (1, self.n_outputs)), self.bound)[0]


class ScoreSearch(Protocol):
    """An ask/tell search for high-scoring points in a guided trial.

    The driver calls :meth:`ask`; while it returns points it fetches their score and passes
    it to :meth:`tell`. When :meth:`ask` returns None the teacher submits ``best_points``.
    """

    def ask(self) -> Points | None: ...

    def tell(self, score: float) -> None: ...

    @property
    def best_points(self) -> Points: ...


class KeepPoints:
    """The search of a teacher that ignores guidance: it asks nothing and keeps its points."""

    def __init__(self, points: Points) -> None:
        self._points = points

    def ask(self) -> Points | None:
        return None

    def tell(self, score: float) -> None:
        raise RuntimeError("tell() without a pending ask()")

    @property
    def best_points(self) -> Points:
        return self._points


class HillClimb:
    """Stochastic hill climbing on the sliders, one score check at a time.

    The first check scores the starting points; each later one moves a single slider of the
    best points so far (as a person moves one slider at a time) by a normal step with
    standard deviation ``step`` times that slider's range, snapped to the slider grid, and
    keeps the move when its score is higher. The search ends after ``budget`` checks or once
    the best score reaches ``satisfied``.

    Parameters
    ----------
    start : ndarray, shape (N, n)
        The points chosen before the first check.
    box : SliderBox or WorkspaceBox
    budget : int
        The largest number of score checks, >= 1.
    step : float
        Step size as a share of the slider's range, > 0.
    satisfied : float
        A score at which the teacher stops checking, in (0, 100].
    rng : numpy.random.Generator
    """

    def __init__(
        self,
        start: Points,
        box: Box,
        *,
        budget: int,
        step: float,
        satisfied: float,
        rng: np.random.Generator,
    ) -> None:
        if budget < 1:
            raise ValueError(f"budget must be >= 1 score check, got {budget}")
        self._box = box
        self._budget = budget
        self._step = step
        self._satisfied = satisfied
        self._rng = rng
        self._best = box.snap(start)
        self._best_score = -math.inf
        self._pending: Points | None = None
        self.checks = 0

    def ask(self) -> Points | None:
        if self._pending is not None:
            raise RuntimeError("ask() twice without tell()")
        if self.checks >= self._budget or self._best_score >= self._satisfied:
            return None
        candidate = self._best if self.checks == 0 else self._move_one_slider()
        self._pending = candidate
        return candidate

    def tell(self, score: float) -> None:
        if self._pending is None:
            raise RuntimeError("tell() without a pending ask()")
        self.checks += 1
        if score > self._best_score:
            self._best, self._best_score = self._pending, score
        self._pending = None

    @property
    def best_points(self) -> Points:
        return self._best

    @property
    def best_score(self) -> float:
        """The highest score seen, -inf before the first check."""
        return self._best_score

    def _move_one_slider(self) -> Points:
        moved = self._best.copy()
        row = self._rng.integers(moved.shape[0])
        column = self._rng.integers(self._box.n_coordinates)
        moved[row, column] += self._rng.normal(0.0, self._step * self._box.span[column])
        return self._box.snap(moved)


class Teacher(ABC):
    """A simulated participant; subclasses say how the points are chosen.

    Parameters
    ----------
    seed : int, numpy.random.SeedSequence or None
        Seed of the teacher's own generator.
    """

    name: ClassVar[str]

    def __init__(self, seed: int | np.random.SeedSequence | None = None) -> None:
        self.seed = seed
        self._rng = np.random.default_rng(seed)

    @abstractmethod
    def choose_points(self, trial: Trial) -> Points:
        """The points picked before any score check: the submission of an unguided trial."""

    def refine(self, trial: Trial, points: Points) -> ScoreSearch:
        """The score search of a guided trial, starting from ``points``; by default none."""
        return KeepPoints(points)

    @abstractmethod
    def choose_action(self, trial: ActionTrial, index: int) -> Action:
        """The action set at given state ``index`` (0-based) of ``trial``, with
        |a| <= ``trial.bound``."""

    def see_optimal_action(self, trial: ActionTrial, index: int, optimal: ArrayLike) -> None:
        """Shown the optimal action at given state ``index`` after confirming its own
        there (feedback ``optimal_action``); by default the teacher takes no notice."""
        return None

    def finish_action_trial(self, trial: ActionTrial) -> None:
        """Told that ``trial``'s actions are submitted; by default nothing changes."""
        return None


class RandomTeacher(Teacher):
    """Points drawn uniformly from the slider box, whatever the skill; actions drawn
    uniformly from the disc |a| <= bound (an interval for a torque)."""

    name = "random"

    def choose_points(self, trial: Trial) -> Points:
        return trial.box.uniform(self._rng, trial.n_points)

    def choose_action(self, trial: ActionTrial, index: int) -> Action:
        # A uniform direction and radius bound U^(1/m), U ~ U(0, 1): uniform on the ball.
        direction = self._rng.normal(size=trial.n_outputs)
        direction /= np.linalg.norm(direction)
        radius = trial.bound * self._rng.uniform() ** (1.0 / trial.n_outputs)
        return trial.within_bound(radius * direction)


class NoviceTeacher(Teacher):
    """What people do without help: a few nearby states of the target behaviour.

    The first point is a frame of the playback drawn uniformly from the time the pendulum
    visibly moves (until it stays within ``settle`` of its final state, as a share of its
    initial distance from it); each further point is the frame a uniform ``gap`` seconds
    later. Each slider is then set with normal error of standard deviation
    ``angle_error`` [rad] and ``velocity_error`` [rad/s]. Neighbouring states have nearly
    parallel feature vectors, so |det Phibar| is low (about 0.2 for S1, below 0.05 for S2,
    whose states all lie close to one line through the origin of the feature plane).

    At a given state of an actions trial it aims at the optimal action and misses: it sets
    a = a* + e, e ~ Normal(0, (``action_noise`` bound)^2 I_m), pulled back onto the bound,
    a fresh draw every time (the teacher model of SPEC section 1 with a noise in the
    bound's units, so one share fits the pendulum's torque and the arm's force).

    Parameters
    ----------
    seed : int, SeedSequence or None
    gap : (float, float)
        Range of the time between consecutive points [s].
    angle_error, velocity_error : float
        Standard deviation of the slider setting error.
    settle : float
        Share of the initial distance from the final state below which the motion counts as
        over.
    action_noise : float
        Standard deviation of an action's error in each component, as a share of the
        trial's bound, >= 0.
    """

    name = "novice"

    def __init__(
        self,
        seed: int | np.random.SeedSequence | None = None,
        *,
        gap: tuple[float, float] = (0.05, 0.3),
        angle_error: float = math.radians(5.0),
        velocity_error: float = 0.2,
        settle: float = 0.05,
        action_noise: float = 0.2,
    ) -> None:
        super().__init__(seed)
        if not 0 <= gap[0] <= gap[1]:
            raise ValueError(f"gap must be (min, max) with 0 <= min <= max, got {gap}")
        if not (math.isfinite(action_noise) and action_noise >= 0):
            raise ValueError(f"action_noise must be a finite share >= 0, got {action_noise}")
        self.gap = gap
        self.angle_error = angle_error
        self.velocity_error = velocity_error
        self.settle = settle
        self.action_noise = action_noise

    def choose_action(self, trial: ActionTrial, index: int) -> Action:
        return self._aim_at_optimal(trial, index)

    def _aim_at_optimal(self, trial: ActionTrial, index: int) -> Action:
        """a* + e, e ~ Normal(0, (action_noise bound)^2 I), within the bound."""
        error = self._rng.normal(0.0, self.action_noise * trial.bound, trial.n_outputs)
        return trial.within_bound(trial.optimal_action(index) + error)

    def choose_points(self, trial: Trial) -> Points:
        times, states = trial.times, trial.states
        distance = np.linalg.norm(states - states[-1], axis=1)
        moving = np.flatnonzero(distance > self.settle * distance[0])
        end = times[moving[-1]] if moving.size else times[-1]
        picks = [self._rng.uniform(times[0], end)]
        scale = self._gap_scale(trial)
        for _ in range(trial.n_points - 1):
            picks.append(picks[-1] + scale * self._rng.uniform(*self.gap))
        frames = np.minimum(np.searchsorted(times, picks), len(times) - 1)
        return self._set_sliders(states[frames], trial.box)

    def _gap_scale(self, trial: Trial) -> float:
        """The gap's seconds are the pendulum's 3 s movement's; a longer one (the arm's
        10 s reach) stretches them in proportion, as a person's picks spread with it."""
        return 1.0 if isinstance(trial.box, SliderBox) else float(trial.times[-1]) / 3.0

    def _set_sliders(self, aim: Points, box: Box) -> Points:
        """The slider positions a person reaches when aiming at the states ``aim``."""
        errors = (
            [self.angle_error, self.velocity_error]
            if isinstance(box, SliderBox)
            else list(box.setting_error)
        )
        error = self._rng.normal(0.0, errors, aim.shape)
        return box.snap(aim + error)


@dataclass(frozen=True)
class _Lesson:
    skill: str
    search: HillClimb


@dataclass
class _ActionMemory:
    """What a learner knows at one given state of one skill: its first guess (the prior),
    the action it would set now, and the one it set last."""

    prior: Action
    knowledge: Action
    last_set: Action


class LearnerTeacher(NoviceTeacher):
    """A novice who learns from guidance.

    In a guided trial it climbs the score (:class:`HillClimb`, at most ``max_checks``
    checks) and remembers the best points as its lesson. In every later trial it recalls the
    lesson with probability ``r`` and sets the sliders to the remembered points (with a
    novice's setting error), and otherwise chooses as a novice; ``r = retention`` for the
    skill it was guided on and ``r = transfer`` for another skill. So on average it keeps the
    share ``r`` of what guidance added to |det Phibar|: E[det] = (1 - r) det_novice +
    r det_lesson.

    In actions trials it keeps, for every (skill, given state) it has met, a prior p (its
    first guess, a novice's a* + e, drawn once) and its knowledge k (first k = p). It sets
    a = k (within the bound). Shown the optimal action a* after setting a there, it learns
    k = a + ``learning_rate`` (a* - a); when a trial's actions are submitted, all it knows
    decays toward its priors, k = p + ``action_retention`` (k - p). With the optimal action
    shown every trial and no decay its error at a state shrinks as (1 - rate)^t.

    Parameters
    ----------
    seed : int, SeedSequence or None
    retention, transfer : float
        Shares in [0, 1]; 0 is a novice again, 1 always repeats the lesson.
    max_checks : int
        Score checks per guided trial, >= 1.
    step : float
        Hill-climbing step as a share of a slider's range.
    satisfied : float
        Score at which the learner stops checking.
    action_noise : float
        The novice's action error (its priors), as a share of the bound.
    learning_rate : float
        Share in [0, 1] of the way from its action to the optimal one it moves when shown it.
    action_retention : float
        Share in [0, 1] of what it learnt about actions that it keeps from one trial to the
        next; 1 forgets nothing, 0 is back at its priors.
    """

    name = "learner"

    def __init__(
        self,
        seed: int | np.random.SeedSequence | None = None,
        *,
        retention: float = 0.3,
        transfer: float = 0.5,
        max_checks: int = 30,
        step: float = 0.15,
        satisfied: float = 95.0,
        action_noise: float = 0.2,
        learning_rate: float = 0.5,
        action_retention: float = 0.9,
    ) -> None:
        super().__init__(seed, action_noise=action_noise)
        shares = (
            ("retention", retention),
            ("transfer", transfer),
            ("learning_rate", learning_rate),
            ("action_retention", action_retention),
        )
        for name, share in shares:
            if not 0.0 <= share <= 1.0:
                raise ValueError(f"{name} must be a share between 0 and 1, got {share}")
        if max_checks < 1:
            raise ValueError(f"max_checks must be >= 1, got {max_checks}")
        self.retention = retention
        self.transfer = transfer
        self.max_checks = max_checks
        self.step = step
        self.satisfied = satisfied
        self.learning_rate = learning_rate
        self.action_retention = action_retention
        self._lesson: _Lesson | None = None
        self._memory: dict[tuple[str, tuple[float, ...]], _ActionMemory] = {}

    def choose_points(self, trial: Trial) -> Points:
        fresh = super().choose_points(trial)
        if self._lesson is None:
            return fresh
        share = self.retention if trial.skill == self._lesson.skill else self.transfer
        if self._rng.random() < share:
            return self._set_sliders(self._lesson.search.best_points, trial.box)
        return fresh

    def refine(self, trial: Trial, points: Points) -> ScoreSearch:
        search = HillClimb(
            points,
            trial.box,
            budget=self.max_checks,
            step=self.step,
            satisfied=self.satisfied,
            rng=self._rng,
        )
        self._lesson = _Lesson(trial.skill, search)
        return search

    def choose_action(self, trial: ActionTrial, index: int) -> Action:
        key = self._memory_key(trial, index)
        memory = self._memory.get(key)
        if memory is None:
            prior = self._aim_at_optimal(trial, index)
            memory = self._memory[key] = _ActionMemory(prior, prior.copy(), prior)
        memory.last_set = trial.within_bound(memory.knowledge)
        return memory.last_set.copy()

    def see_optimal_action(self, trial: ActionTrial, index: int, optimal: ArrayLike) -> None:
        memory = self._memory.get(self._memory_key(trial, index))
        if memory is None:
            raise RuntimeError(f"shown the optimal action at given state {index} before acting")
        shown = np.reshape(np.asarray(optimal, dtype=float), memory.last_set.shape)
        memory.knowledge = memory.last_set + self.learning_rate * (shown - memory.last_set)

    def finish_action_trial(self, trial: ActionTrial) -> None:
        for memory in self._memory.values():
            memory.knowledge = memory.prior + self.action_retention * (
                memory.knowledge - memory.prior
            )

    def action_knowledge(self, skill: str, state: ArrayLike) -> Action | None:
        """The action it would set now at ``state`` when teaching ``skill`` (before the
        bound), or None at a state it has not met."""
        memory = self._memory.get((skill, tuple(float(v) for v in np.ravel(state))))
        return None if memory is None else memory.knowledge.copy()

    @staticmethod
    def _memory_key(trial: ActionTrial, index: int) -> tuple[str, tuple[float, ...]]:
        # The same given state in a later trial of the block is the same place to it.
        return trial.skill.name, tuple(float(v) for v in trial.given_states[index])


class OptimalTeacher(Teacher):
    """The machine teacher's optimum (``app.teaching.optimal_demonstrations``) on the sliders."""

    name = "optimal"

    def choose_points(self, trial: Trial) -> Points:
        if isinstance(trial.box, WorkspaceBox):
            box = trial.box
            return box.snap(machine_teacher_optimum(box.robot, box.domain(), trial.n_points).points)
        best = optimal_demonstrations(
            n_points=trial.n_points,
            v_max=trial.box.v_max,
            q_range=trial.box.q_range,
            rng=self._rng,
        )
        return trial.box.snap(best.points)

    def choose_action(self, trial: ActionTrial, index: int) -> Action:
        """Theta* phi(x) at the given state, pulled back onto the bound where beyond it."""
        return trial.within_bound(trial.optimal_action(index))


TeacherFactory = Callable[[np.random.SeedSequence], Teacher]

TEACHERS: dict[str, type[Teacher]] = {
    cls.name: cls for cls in (RandomTeacher, NoviceTeacher, LearnerTeacher, OptimalTeacher)
}
"""The teachers by the names the ``pilot`` command takes."""


def teacher_factory(
    name: str,
    *,
    retention: float = 0.3,
    transfer: float = 0.5,
    max_checks: int = 30,
    action_noise: float = 0.2,
    learning_rate: float = 0.5,
    action_retention: float = 0.9,
) -> TeacherFactory:
    """A function from a seed to a new teacher called ``name``.

    ``retention``, ``transfer``, ``max_checks``, ``learning_rate`` and ``action_retention``
    apply to the learner only; ``action_noise`` to the novice and the learner.

    Raises
    ------
    KeyError
        For an unknown name; the message lists the known teachers.
    ValueError
        For a share outside [0, 1], ``max_checks`` < 1 or a negative ``action_noise``.
    """
    if name not in TEACHERS:
        raise KeyError(f"unknown teacher {name!r}; known teachers: {', '.join(TEACHERS)}")
    if name == LearnerTeacher.name:
        learner = partial(
            LearnerTeacher,
            retention=retention,
            transfer=transfer,
            max_checks=max_checks,
            action_noise=action_noise,
            learning_rate=learning_rate,
            action_retention=action_retention,
        )
        learner(0)  # build one now, so that bad values fail here, not in the middle of a pilot
        return learner
    if name == NoviceTeacher.name:
        novice = partial(NoviceTeacher, action_noise=action_noise)
        novice(0)
        return novice
    return TEACHERS[name]
