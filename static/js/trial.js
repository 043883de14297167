// One trial: play the movement to teach, let the participant set the via points, keep the
// sliders saved on the server as they move, and submit after an in-page confirmation.

import { logEvent, logPageActivity } from "./api.js";
import { draftKeeper } from "./drafts.js";
import { formatNumber, t } from "./messages.js";
import { robotView } from "./robots.js";

const trial = document.getElementById("trial");
const phase = Number(trial.dataset.phase);
// The trial of a phase of several (data-trial); a phase of one has none and sends none.
export const trialNumber = trial.dataset.trial ? Number(trial.dataset.trial) : null;
const robot = robotView(trial);
const form = document.getElementById("via-points");
export const controls = robot.controls(form);
const drawing = robot.drawing(document.getElementById("points-canvas"), controls);
const submitButton = document.getElementById("submit");
const dialog = document.getElementById("confirm-dialog");
// The button's own words, from the page, for when it is no longer busy.
const submitLabel = submitButton.textContent;

logPageActivity("study", phase);

// A page brought back by the browser's back button shows a phase that may be over.
window.addEventListener("pageshow", (event) => {
  if (event.persisted) window.location.reload();
});

function goToCurrentPhase() {
  window.location.assign(trial.dataset.nextUrl);
}

// --- the drawing of the chosen points -----------------------------------------------------

function drawPoints() {
  drawing.draw();
}

drawPoints();
window.addEventListener("resize", drawPoints);

// --- the movement to teach ------------------------------------------------------------------

const clock = document.getElementById("target-clock");

robot.playMovement(document.getElementById("target-canvas"), document.getElementById("replay"), {
  skill: trial.dataset.skill,
  onFrame: (time) => {
    clock.textContent = t("clock", { seconds: formatNumber(time, 2) });
  },
}).then(
  () => logEvent("trial_shown", phase),
  () => {}, // already shown to the participant by playMovement
);

// --- keeping the sliders on the server ------------------------------------------------------

const drafts = draftKeeper({
  body: draftBody,
  what: "action.save_sliders",
  onConflict: goToCurrentPhase,
  near: submitButton,
  nextUrl: trial.dataset.nextUrl,
  doneUrl: trial.dataset.doneUrl,
});

function draftBody() {
  const body = { phase, points: controls.points() };
  if (trialNumber !== null) body.trial = trialNumber;
  return body;
}

let moved = false;

controls.onInput((index, coordinate) => {
  if (!moved) {
    moved = true;
    logEvent("slider_move", phase, { point: index + 1, coordinate });
  }
  drawPoints();
  drafts.changed();
});

// --- submitting -----------------------------------------------------------------------------

const summary = document.getElementById("confirm-summary");

submitButton.addEventListener("click", () => {
  summary.replaceChildren(
    ...controls.points().map((point, index) => {
      const item = document.createElement("li");
      item.textContent = t("summary.item", { index: index + 1, point: robot.describePoint(point) });
      return item;
    }),
  );
  dialog.returnValue = "";
  dialog.showModal();
});

function setBusy(busy) {
  form.querySelectorAll("fieldset").forEach((fieldset) => {
    fieldset.disabled = busy;
  });
  submitButton.disabled = busy;
  submitButton.textContent = busy ? t("submit.busy") : submitLabel;
}

dialog.addEventListener("close", () => {
  if (dialog.returnValue === "confirm") drafts.submit(draftBody(), setBusy);
});
