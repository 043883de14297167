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

logPageActivity("replay", phase);

// Back from the next page by the browser's back button: the server says where they are.
window.addEventListener("pageshow", (event) => {
  if (event.persisted) window.location.reload();
});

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
    summary.textContent = movement.diverged ? t("replay.diverged") : "";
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
