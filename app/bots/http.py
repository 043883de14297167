"""A bot's session over the participant API, as the participant's browser runs it.

The bot consents (``POST /api/participants``), answers the questionnaires that come before
a trial with random valid answers, reads its trial (``GET /api/participants/me`` and the
skill's playback), reports the trial display and its first slider move as the page
does (so the submission's timings are recorded), asks for the score in a guided trial and
submits its points (or, in an actions trial, sets an action at each given state, confirming
each through the optimal-action endpoint where the trial shows it, and submits them), with
the trial /me gives, waiting out a 429 as a person would. A 409 from the server is a
:class:`~app.bots.session.ProtocolError`; any other failure is a :class:`PilotError` naming
the request and the server's message.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from datetime import UTC, datetime
from typing import Any

import httpx
import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.bots.answers import random_answers
from app.bots.session import ProtocolError
from app.bots.teachers import Action, ActionTrial, Box, Points, SliderBox, Trial, WorkspaceBox
from app.teaching import Skill, get_skill

PLAYBACK_FPS = 60
"""Frames per second of the playback the bot asks for, as the participant page does."""

RATE_LIMIT_RETRIES = 5
"""How often a bot waits out a 429 (Retry-After) before it gives up."""


#: Steps a bot passes on its way to the next trial: a questionnaire, the wait for a session,
#: the replay of the learnt movement after a trial that gives it.
WAYPOINTS = ("questionnaire", "wait", "replay")


class PilotError(RuntimeError):
    """The study server answered a bot with an error it cannot carry on from."""


def _detail(response: httpx.Response) -> str:
    try:
        body = response.json()
    except ValueError:
        return response.text[:200]
    return str(body.get("detail", body)) if isinstance(body, dict) else str(body)


def checked(response: httpx.Response, *expected: int) -> httpx.Response:
    """``response`` if its status is one of ``expected``; otherwise the matching error."""
    if response.status_code in expected:
        return response
    request = response.request
    message = f"{request.method} {request.url.path}: {response.status_code} {_detail(response)}"
    if response.status_code == httpx.codes.CONFLICT:
        raise ProtocolError(message)
    raise PilotError(message)


async def send(client: httpx.AsyncClient, method: str, path: str, **kwargs: Any) -> httpx.Response:
    """``client.request(...)``, waiting out a 429 for its Retry-After as a browser would."""
    response = await client.request(method, path, **kwargs)
    for _ in range(RATE_LIMIT_RETRIES):
        if response.status_code != httpx.codes.TOO_MANY_REQUESTS:
            break
        await asyncio.sleep(float(response.headers.get("Retry-After", "1")))
        response = await client.request(method, path, **kwargs)
    return response


class Playbacks:
    """The target behaviour of each skill, fetched once per pilot and shared by its bots."""

    def __init__(self, client: httpx.AsyncClient, fps: int = PLAYBACK_FPS) -> None:
        self._client = client
        self._fps = fps
        self._loaded: dict[str, asyncio.Task[tuple[np.ndarray, np.ndarray]]] = {}
        self._robot: asyncio.Future[dict[str, Any]] | None = None

    async def get(self, skill: str) -> tuple[np.ndarray, np.ndarray]:
        if skill not in self._loaded:
            self._loaded[skill] = asyncio.ensure_future(self._fetch(skill))
        return await self._loaded[skill]

    async def _fetch(self, skill: str) -> tuple[np.ndarray, np.ndarray]:
        response = checked(
            await send(
                self._client, "GET", f"/api/skills/{skill}/trajectory", params={"fps": self._fps}
            ),
            200,
        )
        body = response.json()
        names = [name for name in body if name not in {"skill", "fps", "times"}]
        robot = await self.robot()
        columns = [c["name"] for c in robot["coordinates"]] if robot else names
        states = np.column_stack([np.asarray(body[name], float) for name in columns])
        return np.asarray(body["times"], dtype=float), states

    async def robot(self) -> dict[str, Any]:
        """The study's robot (``GET /api/robot``), fetched once."""
        if self._robot is None:
            self._robot = asyncio.ensure_future(self._fetch_robot())
        return await self._robot

    async def _fetch_robot(self) -> dict[str, Any]:
        response = checked(await send(self._client, "GET", "/api/robot"), 200)
        robot: dict[str, Any] = response.json()
        return robot


class HttpSession:
    """A participant's session on the server behind ``client``; see the module doc."""

    def __init__(
        self,
        client: httpx.AsyncClient,
        token: str,
        playbacks: Playbacks,
        answer_rng: np.random.Generator | None = None,
        skills: Callable[[str], Skill] = get_skill,
    ) -> None:
        self._client = client
        self._auth = {"Authorization": f"Bearer {token}"}
        self._playbacks = playbacks
        self._answer_rng = answer_rng if answer_rng is not None else np.random.default_rng()
        self._skills = skills
        self._box: Box = SliderBox()
        self._trial = 1  # of the current phase, as /me gave it

    @classmethod
    async def join(
        cls,
        client: httpx.AsyncClient,
        external_id: str,
        playbacks: Playbacks,
        answer_rng: np.random.Generator | None = None,
        skills: Callable[[str], Skill] = get_skill,
    ) -> HttpSession:
        """Consent as participant ``external_id`` and start the session. ``skills`` finds a
        skill by name (its Theta* is what a simulated person's actions aim at): the
        built-in skills by default, the study's own when the pilot has its design."""
        response = checked(
            await send(
                client,
                "POST",
                "/api/participants",
                json={"external_id": external_id, "consent": True},
            ),
            201,
        )
        # The bots of a pilot share ``client`` and each signs in with its Bearer token. The
        # cookie the consent set would make the next bot's consent one from a browser that
        # takes part already, which the server refuses (409).
        client.cookies.clear()
        return cls(client, response.json()["token"], playbacks, answer_rng, skills)

    async def next_trial(self) -> Trial | ActionTrial | None:
        """The current trial, after answering every questionnaire that comes before it and
        waiting out the break before a return visit; None once the study is over."""
        state = checked(await self._send("GET", "/api/participants/me"), 200).json()
        while (step := state.get("step")) is not None and step["kind"] in WAYPOINTS:
            if step["kind"] == "questionnaire":
                await self._answer(step)
            elif step["kind"] == "replay":
                await self._watch_replay(step)
            else:
                await self._come_back(step)
            state = checked(await self._send("GET", "/api/participants/me"), 200).json()
        if state["completed"] or (step is not None and step["kind"] == "closed"):
            return None
        self._trial = state["trial"]
        if state["demonstration"] == "actions":
            return await self._action_trial(state)
        times, states = await self._playbacks.get(state["skill"])
        domain = state["domain"]
        if state.get("robot", "pendulum") == "pendulum":
            box: Box = SliderBox(q_range=tuple(domain["q"]), qd_range=tuple(domain["qd"]))
        else:
            robot = await self._playbacks.robot()
            names = tuple(c["name"] for c in robot["coordinates"])
            box = WorkspaceBox(
                robot=state["robot"],
                names=names,
                bounds=tuple((float(domain[n][0]), float(domain[n][1])) for n in names),
                max_reach=robot["max_reach"],
            )
        self._box = box
        trial = Trial(
            phase=state["phase"],
            skill=state["skill"],
            guided=state["guided"],
            n_points=state["points_per_trial"],
            box=box,
            times=times,
            states=states,
            trial=state["trial"],
        )
        await self._event("trial_shown", trial.phase)
        return trial

    async def _action_trial(self, state: dict[str, Any]) -> ActionTrial:
        """The actions trial /me describes: its given states in the robot's coordinates."""
        skill = self._skills(state["skill"])
        names = skill.robot_model.coordinate_names
        trial = ActionTrial(
            phase=state["phase"],
            trial=state["trial"],
            skill=skill,
            given_states=np.array(
                [[float(given[name]) for name in names] for given in state["given_states"]]
            ),
            bound=float(state["action_bound"]),
            shows_optimal_action="optimal_action" in state["feedback"],
        )
        await self._event("trial_shown", trial.phase)
        return trial

    async def score(self, points: Points) -> float:
        response = await self._send(
            "POST",
            "/api/participants/me/score",
            json={"points": self._as_json(points), "trial": self._trial},
        )
        return float(checked(response, 200).json()["score"])

    async def submit(self, trial: Trial, points: Points) -> None:
        await self._event("slider_move", trial.phase)
        response = await self._send(
            "POST",
            "/api/participants/me/demonstrations",
            json={"phase": trial.phase, "trial": trial.trial, "points": self._as_json(points)},
        )
        checked(response, 201)

    async def reveal(self, trial: ActionTrial, index: int, action: Action) -> ArrayLike:
        body = {
            "phase": trial.phase,
            "trial": trial.trial,
            "index": index,
            "action": trial.skill.robot_model.named_action(action),
        }
        response = await self._send("POST", "/api/participants/me/optimal-action", json=body)
        optimal = checked(response, 200).json()["optimal"]
        names = trial.skill.robot_model.action_names
        return np.array([optimal[name] for name in names] if len(names) > 1 else [optimal])

    async def submit_actions(self, trial: ActionTrial, actions: NDArray[np.float64]) -> None:
        await self._event("slider_move", trial.phase)
        body = {
            "phase": trial.phase,
            "trial": trial.trial,
            "actions": [trial.skill.robot_model.named_action(action) for action in actions],
        }
        checked(await self._send("POST", "/api/participants/me/demonstrations", json=body), 201)

    async def _come_back(self, step: dict[str, Any]) -> None:
        """Come back a quarter into the next session's window (a shortened window leaves the
        rest for a busy server), through the return link, as from another browser (the
        link's key gives a new token)."""
        opens_at, closes_at = (
            datetime.fromisoformat(step[key]) for key in ("opens_at", "closes_at")
        )
        back_at = opens_at + (closes_at - opens_at) / 4
        await asyncio.sleep(max(0.0, (back_at - datetime.now(UTC)).total_seconds()))
        key = step["return_path"].removeprefix("/return/")
        response = await send(self._client, "POST", "/api/participants/return", json={"key": key})
        self._auth = {"Authorization": f"Bearer {checked(response, 200).json()['token']}"}

    async def _watch_replay(self, step: dict[str, Any]) -> None:
        """Fetch the learnt movement of the trial just submitted, as the replay page does,
        and go on from it."""
        trial_path = f"/api/participants/me/trials/{step['phase']}/{step['trial']}"
        params = {"fps": PLAYBACK_FPS}
        checked(await self._send("GET", f"{trial_path}/learnt", params=params), 200)
        checked(await self._send("POST", f"{trial_path}/continue"), 200, 201)

    async def _answer(self, step: dict[str, Any]) -> None:
        """Random valid answers to the questionnaire ``step``, saved once as a draft (as the
        page does while they are given), then submitted."""
        path = step["name"]
        answers = random_answers(step["items"], self._answer_rng)
        body = {"answers": answers}
        checked(await self._send("PUT", f"/api/participants/me/answers/{path}", json=body), 204)
        response = await self._send(
            "POST", f"/api/participants/me/questionnaires/{path}", json=body
        )
        checked(response, 201)

    async def _event(self, kind: str, phase: int) -> None:
        response = await self._send(
            "POST",
            "/api/participants/me/events",
            json={"kind": kind, "phase": phase, "detail": None},
        )
        checked(response, 204)

    def _as_json(self, points: Points) -> list[dict[str, Any]]:
        """The points by the coordinate names of the current trial's box."""
        names = self._box.names
        return [dict(zip(names, map(float, point), strict=True)) for point in points]

    async def _send(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        return await send(self._client, method, path, headers=self._auth, **kwargs)
