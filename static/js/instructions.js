// The walk-through: the robot moving, then a via point set by the participant (the step is
// done when the sliders show what it asks), then the task of each phase.

import { logPageActivity } from "./api.js";
import { t } from "./messages.js";
import { playMovement } from "./pendulum.js";
import { ViaPointControls, drawViaPoints } from "./viapoints.js";

const TARGET_ANGLE = 90;
const TARGET_VELOCITY = -2;

const root = document.getElementById("instructions");
const vMax = Number(root.dataset.vMax);
const steps = [...root.querySelectorAll("[data-step]")];

logPageActivity("instructions");

// --- moving between steps -------------------------------------------------------------------

function showStep(index) {
  steps.forEach((step, i) => {
    step.hidden = i !== index;
  });
  // Keyboard and screen-reader users continue at the new step's title.
  const title = steps[index].querySelector("h1");
  title.tabIndex = -1;
  title.focus();
  // A canvas in a hidden step has no size, so a step draws itself when it is shown.
  if (steps[index].contains(practiceCanvas)) drawPractice();
}

steps.forEach((step, index) => {
  step.querySelector("[data-next]")?.addEventListener("click", () => showStep(index + 1));
  step.querySelector("[data-back]")?.addEventListener("click", () => showStep(index - 1));
});

// --- step 1: the robot moving ---------------------------------------------------------------

playMovement(document.getElementById("intro-canvas"), root.querySelector("[data-replay]"), {
  skill: root.dataset.skill,
  vMax,
}).catch(() => {}); // already shown to the participant by playMovement

// --- step 2: a via point --------------------------------------------------------------------

const practiceCanvas = document.getElementById("practice-canvas");
const controls = new ViaPointControls(document.getElementById("practice-points"));
const angleTask = document.getElementById("task-angle");
const velocityTask = document.getElementById("task-velocity");
const practiceNext = practiceCanvas.closest("[data-step]").querySelector("[data-next]");

function drawPractice() {
  drawViaPoints(practiceCanvas, controls.points(), controls.colours(), vMax);
}

// The tick is drawn by the style sheet; screen readers hear the same news.
function showTask(task, done) {
  task.classList.toggle("is-done", done);
  task.querySelector("[data-task-state]").textContent = done ? t("task.done") : "";
}

function checkTasks() {
  const [point] = controls.points();
  const angleDone = Math.round((point.q * 180) / Math.PI) === TARGET_ANGLE;
  const velocityDone = point.qd <= TARGET_VELOCITY;
  showTask(angleTask, angleDone);
  showTask(velocityTask, velocityDone);
  practiceNext.disabled = !(angleDone && velocityDone);
}

controls.onInput(() => {
  drawPractice();
  checkTasks();
});
window.addEventListener("resize", drawPractice);
checkTasks();
