// The replay after a trial's submission: what the robot learned from the participant, played
// over the movement to teach at their true speed, as often as wanted; "Continue" tells the
// server the participant goes on (it records the time spent here) and leads to what comes
// next. Loaded only by the replay page, which the server renders only where the study gives
// the replay: no trial's page loads this script or fetches the learnt movement.

import { ApiError, apiRequest, logPageActivity, showError, untilAnswered } from "./api.js";
import { formatNumber, t } from "./messages.js";
import { robotView } from "./robots.js";

// As the trial's playback (api.js): smooth on any screen.
const PLAYBACK_FPS = 60;
// The learnt movement in the study's first point colour, over the target in slate grey:
// both at least 3:1 on white (WCAG 1.4.11), and told apart by the legend's words as well.
const COLOURS = {
  first: "#c9420e",
  second: "#64748b",
  trail: (colour) => `${colour}59`,
};

const page = document.getElementById("replay");
const phase = Number(page.dataset.phase);
const trial = Number(page.dataset.trial);
const trialPath = `/api/participants/me/trials/${phase}/${trial}`;
const robot = robotView(page);
const canvas = document.getElementById("replay-canvas");
const replayButton = document.getElementById("replay-again");
const continueButton = document.getElementById("continue");
const clock = document.getElementById("replay-clock");
const summary = document.getElementById("replay-summary");
// Present where the phase's replay_measure gives one (templates/replay.html).
const measure = document.getElementById("replay-measure");

logPageActivity("replay", phase);

// Back from the next page by the browser's back button: the server says where they are.
window.addEventListener("pageshow", (event) => {
  if (event.persisted) window.location.reload();
});

// Whether the learnt movement goes outside the range of the target's, coordinate by
// coordinate of `positions` (beyond a margin of a tenth of the target's span, at least
// `least`).
function leavesRange(learnt, target, positions, least) {
  return positions.some((name) => {
    const low = Math.min(...target[name]);
    const high = Math.max(...target[name]);
    const margin = Math.max(least, 0.1 * (high - low));
    return learnt[name].some((value) => value < low - margin || value > high + margin);
  });
}

// How far each robot's learnt movement strays: whether it leaves the target's range of
// positions, and the pendulum's full turns (its angle is not wrapped: a spin keeps counting).
const RANGES = {
  pendulum: (learnt, target) => ({
    leaves: leavesRange(learnt, target, ["q"], 0.1),
    turns: Math.floor((Math.max(...learnt.q) - Math.min(...learnt.q)) / (2 * Math.PI)),
  }),
  arm: (learnt, target) => ({ leaves: leavesRange(learnt, target, ["px", "py"], 0.1), turns: 0 }),
};

// In words, what the drawing may not make plain: that the learnt movement became unstable,
// or leaves the range of the movement to teach (and spins, where the robot can).
function describeLearnt(movement) {
  const sentences = [];
  if (movement.diverged) sentences.push(t("replay.diverged"));
  const range = RANGES[page.dataset.robot ?? "pendulum"](movement.learnt, movement.target);
  if (range.turns > 0) sentences.push(t("replay.turns", { turns: formatNumber(range.turns) }));
  else if (range.leaves) sentences.push(t("replay.leaves_range"));
  return sentences.join(" ");
}

// The measure the study file chose for the replay (replay_measure): E_RMSE or a summary.
function describeMeasure(chosen) {
  if (chosen === null) return "";
  if (chosen.kind === "e_rmse") {
    const digits = chosen.e_rmse >= 10 ? 1 : 3;
    return t("replay.e_rmse", { value: formatNumber(chosen.e_rmse, digits) });
  }
  return t(`replay.summary.${chosen.verdict}`);
}

function goOn() {
  window.location.assign(page.dataset.nextUrl);
}

replayButton.disabled = true;
untilAnswered(
  () => apiRequest("GET", `${trialPath}/learnt?fps=${PLAYBACK_FPS}`),
  t("action.load_learnt"),
  { near: replayButton },
).then(
  (movement) => {
    const player = robot.pairPlayer(canvas, movement.learnt, movement.target, {
      colours: COLOURS,
      onFrame: (time) => {
        clock.textContent = t("clock", { seconds: formatNumber(time, 2) });
      },
    });
    summary.textContent = describeLearnt(movement);
    if (measure !== null) measure.textContent = describeMeasure(movement.measure);
    replayButton.addEventListener("click", () => player.play());
    replayButton.disabled = false;
    player.play();
  },
  (error) => {
    // 409: the replay is not this participant's step any more (another tab went on).
    if (error instanceof ApiError && error.status === 409) goOn();
    else showError(error, { what: t("action.load_learnt"), near: replayButton });
  },
);

continueButton.addEventListener("click", () => {
  continueButton.disabled = true;
  const near = { near: continueButton };
  untilAnswered(() => apiRequest("POST", `${trialPath}/continue`), t("action.continue"), near).then(
    goOn,
    (error) => {
      if (error instanceof ApiError && error.status === 409) {
        goOn();
        return;
      }
      continueButton.disabled = false;
      showError(error, { what: t("action.continue"), ...near });
    },
  );
});
