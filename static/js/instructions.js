// The walk-through: the study's video if it has one, the robot moving, then a via point set
// by the participant (the step is done when the sliders show what it asks) or, in a study of
// actions, an action set at a state of the robot (done when it is strong enough), then the
// task of each phase.

import { actionView } from "./action-views.js";
import { logEvent, logPageActivity } from "./api.js";
import { t } from "./messages.js";
import { robotView } from "./robots.js";

// The practice via point's two tasks for each robot: the element that states each, and
// whether the point shows what it asks.
const TASKS = {
  pendulum: [
    ["task-angle", (point) => Math.round((point.q * 180) / Math.PI) === 90],
    ["task-velocity", (point) => point.qd <= -2],
  ],
  arm: [
    ["task-position", (point) => point.px >= 1.5],
    ["task-velocity", (point) => point.pyd >= 1],
  ],
};

const root = document.getElementById("instructions");
const robot = robotView(root);
const steps = [...root.querySelectorAll("[data-step]")];

logPageActivity("instructions");

// --- moving between steps -------------------------------------------------------------------

function showStep(index) {
  steps.forEach((step, i) => {
    step.hidden = i !== index;
  });
  // A video left playing in a hidden step would go on talking.
  if (video && !steps[index].contains(video)) video.pause();
  // Keyboard and screen-reader users continue at the new step's title.
  const title = steps[index].querySelector("h1");
  title.tabIndex = -1;
  title.focus();
  // A canvas in a hidden step has no size, so a step draws itself when it is shown.
  if (practiceCanvas && steps[index].contains(practiceCanvas)) drawPractice();
  if (actionCanvas && steps[index].contains(actionCanvas)) drawAction();
  if (steps[index].contains(introCanvas)) startIntro();
}

steps.forEach((step, index) => {
  step.querySelector("[data-next]")?.addEventListener("click", () => showStep(index + 1));
  step.querySelector("[data-back]")?.addEventListener("click", () => showStep(index - 1));
});

// --- the video (when the study has one) ----------------------------------------------------

const video = document.getElementById("instruction-video");

// Seconds of the video played (each part counted once, however often it was replayed).
function secondsWatched() {
  let seconds = 0;
  for (let i = 0; i < video.played.length; i += 1) seconds += video.played.end(i) - video.played.start(i);
  return seconds;
}

// How much was played is logged whenever playing stops, and when the page is hidden while
// it plays (a participant may close the tab there).
function logVideoProgress(reason) {
  if (video.played.length === 0) return;
  logEvent("video_progress", null, {
    reason,
    watched_seconds: Number(secondsWatched().toFixed(2)),
    position_seconds: Number(video.currentTime.toFixed(2)),
    duration_seconds: Number.isFinite(video.duration) ? Number(video.duration.toFixed(2)) : null,
  });
}

if (video) {
  video.addEventListener("pause", () => {
    if (!video.ended) logVideoProgress("pause");
  });
  video.addEventListener("ended", () => logVideoProgress("ended"));
  document.addEventListener("visibilitychange", () => {
    if (document.visibilityState === "hidden" && !video.paused) logVideoProgress("hidden");
  });
}

// --- the robot moving -----------------------------------------------------------------------

const introCanvas = document.getElementById("intro-canvas");
let introStarted = false;

// Started when its step is first shown: behind the video it would play unseen.
function startIntro() {
  if (introStarted) return;
  introStarted = true;
  robot.playMovement(introCanvas, root.querySelector("[data-replay]"), {
    skill: root.dataset.skill,
  }).catch(() => {}); // already shown to the participant by playMovement
}

if (!introCanvas.closest("[data-step]").hidden) startIntro();

// --- the practice tasks ---------------------------------------------------------------------

// The tick is drawn by the style sheet; screen readers hear the same news.
function showTask(task, done) {
  task.classList.toggle("is-done", done);
  task.querySelector("[data-task-state]").textContent = done ? t("task.done") : "";
}

// Ticks each of `tasks` ([element, done(value)]) that `value` fulfils; the step's Next
// waits for all of them.
function checkTasks(tasks, value, next) {
  let allDone = true;
  for (const [task, done] of tasks) {
    const isDone = done(value);
    showTask(task, isDone);
    allDone &&= isDone;
  }
  next.disabled = !allDone;
}

// --- a via point ----------------------------------------------------------------------------

const practiceCanvas = document.getElementById("practice-canvas");
const practicePoints = document.getElementById("practice-points");
let drawPractice = () => {};

if (practicePoints) {
  const controls = robot.controls(practicePoints);
  const drawing = robot.drawing(practiceCanvas, controls);
  const tasks = TASKS[root.dataset.robot ?? "pendulum"].map(([id, done]) => [
    document.getElementById(id),
    done,
  ]);
  const next = practiceCanvas.closest("[data-step]").querySelector("[data-next]");
  const check = () => checkTasks(tasks, controls.points()[0], next);
  drawPractice = () => drawing.draw();
  controls.onInput(() => {
    drawPractice();
    check();
  });
  window.addEventListener("resize", drawPractice);
  check();
}

// --- an action ------------------------------------------------------------------------------

// The practice action's task for each robot: the pendulum's torque anticlockwise, the arm's
// force upwards, at least the task's `data-at-least`.
const ACTION_TASKS = {
  pendulum: (action, least) => action >= least,
  arm: (action, least) => action.fy >= least,
};

const actionCanvas = document.getElementById("practice-action-canvas");
const practiceAction = document.getElementById("practice-action");
let drawAction = () => {};

if (practiceAction) {
  const view = actionView(root, practiceAction, { bound: Number(root.dataset.actionBound) });
  const state = JSON.parse(root.dataset.practiceState);
  const task = document.getElementById("task-action");
  const least = Number(task.dataset.atLeast);
  const done = ACTION_TASKS[root.dataset.robot ?? "pendulum"];
  const tasks = [[task, (action) => done(action, least)]];
  const next = actionCanvas.closest("[data-step]").querySelector("[data-next]");
  const check = () => checkTasks(tasks, view.value(), next);
  view.set(null);
  drawAction = () => view.draw(actionCanvas, state, view.value(), null);
  view.onInput(() => {
    drawAction();
    check();
  });
  view.enableDrag(actionCanvas, () => state, () => {
    drawAction();
    check();
  });
  window.addEventListener("resize", drawAction);
  check();
}
