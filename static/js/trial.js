// One trial: play the movement to teach, let the participant set the via points, keep the
// sliders saved on the server as they move, and submit after an in-page confirmation.

import {
  ApiError,
  DEMONSTRATIONS_URL,
  DRAFT_URL,
  apiRequest,
  logEvent,
  logPageActivity,
  showStatus,
  untilAnswered,
} from "./api.js";
import { formatNumber, t } from "./messages.js";
import { robotView } from "./robots.js";

// Long enough to send one request per slider gesture, short enough that a reload a moment
// later still finds the sliders where they were.
const DRAFT_DELAY_MS = 400;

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

let draftTimer = null;
// One save at a time: moves made while one is under way (or waiting for the server to come
// back) are saved by one more request when it ends, not by a queue of retrying copies.
let draftSaving = false;
let draftMovedSince = false;
// The save's request on the wire, if any (settled, never rejected). A submission confirmed
// meanwhile is sent once it is answered: sent at once, it could reach the server first and
// make the save a 409 of a trial already submitted. A save waiting to retry is not waited
// for; it sends nothing more once the submission is under way.
let draftOnItsWay = Promise.resolve();
let submitting = false;

function sendDraft() {
  if (submitting) return Promise.resolve(); // the submission carries them
  const sent = apiRequest("PUT", DRAFT_URL, draftBody());
  draftOnItsWay = sent.then(
    () => {},
    () => {},
  );
  return sent;
}

function draftBody() {
  const body = { phase, points: controls.points() };
  if (trialNumber !== null) body.trial = trialNumber;
  return body;
}

function saveDraft() {
  draftTimer = null;
  if (submitting) return;
  if (draftSaving) {
    draftMovedSince = true;
    return;
  }
  draftSaving = true;
  draftMovedSince = false;
  // The retry reads the sliders again, so it saves what they show when it runs.
  untilAnswered(sendDraft, t("action.save_sliders"))
    .catch((error) => {
      if (error instanceof ApiError && error.status === 409) goToCurrentPhase();
      else showStatus(error.message);
    })
    .finally(() => {
      draftSaving = false;
      if (draftMovedSince) saveDraft();
    });
}

// Leaving the page within the delay still saves the last move.
window.addEventListener("pagehide", () => {
  if (draftTimer === null) return;
  clearTimeout(draftTimer);
  draftTimer = null;
  apiRequest("PUT", DRAFT_URL, draftBody(), { keepalive: true }).catch(() => {});
});

let moved = false;

controls.onInput((index, coordinate) => {
  if (!moved) {
    moved = true;
    logEvent("slider_move", phase, { point: index + 1, coordinate });
  }
  drawPoints();
  clearTimeout(draftTimer);
  draftTimer = setTimeout(saveDraft, DRAFT_DELAY_MS);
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
  if (dialog.returnValue !== "confirm") return;
  clearTimeout(draftTimer);
  draftTimer = null;
  submitting = true;
  setBusy(true);
  // The body is fixed at confirmation; a retry after a lost answer sends it unchanged and
  // the server answers with the first result.
  const body = draftBody();
  draftOnItsWay
    .then(() => untilAnswered(() => apiRequest("POST", DEMONSTRATIONS_URL, body), t("action.submit")))
    .then(
      (result) => {
        window.location.assign(result.completed ? trial.dataset.doneUrl : trial.dataset.nextUrl);
      },
      (error) => {
        if (error instanceof ApiError && error.status === 409) {
          goToCurrentPhase();
          return;
        }
        submitting = false;
        setBusy(false);
        showStatus(error.message);
      },
    );
});
