// An actions trial (SPEC 7): the movement to teach, then the study's given states one at a
// time ("State k of N", previous and next), the robot drawn at each with its velocity and
// the action the participant sets there. The actions are saved on the server as they change
// (a reload finds them again) and submitted together after an in-page confirmation. A trial
// whose feedback adds to this loads its own module too, which builds on `actionsTrial`
// below: a second action drawn beside the participant's at a state, fixing that state.

import { logEvent, logPageActivity, recheckStatus, showStatus } from "./api.js";
import { actionView } from "./action-views.js";
import { draftKeeper } from "./drafts.js";
import { formatNumber, t } from "./messages.js";
import { robotView } from "./robots.js";

const trial = document.getElementById("trial");
const phase = Number(trial.dataset.phase);
// The trial of a phase of several (data-trial); a phase of one has none and sends none.
const trialNumber = trial.dataset.trial ? Number(trial.dataset.trial) : null;
const data = JSON.parse(document.getElementById("actions-trial").textContent);
const givenStates = data.given_states;
const form = document.getElementById("action-inputs");
const fieldset = document.getElementById("action-fieldset");
const view = actionView(trial, form, { bound: data.bound });
const canvas = document.getElementById("state-canvas");
const heading = document.getElementById("state-title");
const description = document.getElementById("state-description");
const previousButton = document.getElementById("previous-state");
const nextButton = document.getElementById("next-state");
const submitButton = document.getElementById("submit");
const dialog = document.getElementById("confirm-dialog");
const submitLabel = submitButton.textContent;

// One entry per given state: the action set there, null until one is set (shown as 0).
const actions = givenStates.map((_, index) => data.actions[index] ?? null);
// The action shown beside the participant's at a state (by a feedback's module), which
// fixes that state's action; null where there is none.
const besideShown = givenStates.map(() => null);
// That module's words for the action beside, after the state's own.
let describeBeside = null;
let shown = 0;

logPageActivity("study", phase);

window.addEventListener("pageshow", (event) => {
  if (event.persisted) window.location.reload();
});

function goToCurrentStep() {
  window.location.assign(trial.dataset.nextUrl);
}

function withTrial(body) {
  return trialNumber === null ? body : { ...body, trial: trialNumber };
}


// --- the given state shown ------------------------------------------------------------------

const stateListeners = [];

function draw() {
  view.draw(canvas, givenStates[shown], view.value(), besideShown[shown]);
}

function describe() {
  const words = [
    t("actions.state_description", {
      index: shown + 1,
      total: givenStates.length,
      state: view.describeState(givenStates[shown]),
      action: view.describeAction(view.value()),
    }),
  ];
  if (besideShown[shown] !== null && describeBeside !== null) {
    words.push(describeBeside(view.describeAction(besideShown[shown])));
  }
  description.textContent = words.join(" ");
}

function show(index) {
  shown = index;
  view.set(actions[index]);
  heading.textContent = t("actions.state_of", { index: index + 1, total: givenStates.length });
  previousButton.disabled = index === 0;
  nextButton.disabled = index === givenStates.length - 1;
  for (const listener of stateListeners) listener(index);
  draw();
  describe();
}

previousButton.addEventListener("click", () => show(Math.max(0, shown - 1)));
nextButton.addEventListener("click", () => show(Math.min(givenStates.length - 1, shown + 1)));
window.addEventListener("resize", draw);

// --- the movement to teach ------------------------------------------------------------------

const clock = document.getElementById("target-clock");

robotView(trial)
  .playMovement(document.getElementById("target-canvas"), document.getElementById("replay"), {
    skill: trial.dataset.skill,
    onFrame: (time) => {
      clock.textContent = t("clock", { seconds: formatNumber(time, 2) });
    },
  })
  .then(
    () => logEvent("trial_shown", phase),
    () => {}, // already shown to the participant by playMovement
  );

// --- keeping the actions on the server ------------------------------------------------------

const drafts = draftKeeper({
  body: () => withTrial({ phase, actions: [...actions] }),
  what: "action.save_actions",
  onConflict: goToCurrentStep,
  near: submitButton,
  nextUrl: trial.dataset.nextUrl,
  doneUrl: trial.dataset.doneUrl,
});

let moved = false;

function changed(coordinate) {
  if (!moved) {
    moved = true;
    logEvent("slider_move", phase, { state: shown + 1, coordinate });
  }
  actions[shown] = view.value();
  draw();
  describe();
  recheckStatus();
  drafts.changed();
}

view.onInput(changed);
view.enableDrag(canvas, () => givenStates[shown], changed);

// --- what a feedback's module builds on -----------------------------------------------------

const submitGates = [];

export const actionsTrial = {
  phase,
  withTrial,
  // The state shown (0-based) and its action as the inputs hold it.
  get shown() {
    return shown;
  },
  currentAction: () => view.value(),
  // Keeps `action` at `index` and shows `beside` next to it, with the inputs fixed there.
  fix(index, action, beside) {
    actions[index] = action;
    besideShown[index] = beside;
    if (index === shown) show(index);
    recheckStatus();
  },
  // `words(action)` says the action beside, given in words (after the state's).
  set describeBeside(words) {
    describeBeside = words;
    describe();
  },
  isFixed: (index) => besideShown[index] !== null,
  // `listener(index)` runs whenever a state is shown.
  onShow(listener) {
    stateListeners.push(listener);
    listener(shown);
  },
  setLocked(locked) {
    fieldset.disabled = locked;
    view.locked = locked;
    draw();
  },
  // `gate()` returns null to let the submission go ahead, or the words that say why not.
  addSubmitGate(gate) {
    submitGates.push(gate);
  },
};

// --- submitting -----------------------------------------------------------------------------

const summary = document.getElementById("confirm-summary");

function submittedActions() {
  return actions.map((action) => (action === null ? zeroAction() : action));
}

function zeroAction() {
  return trial.dataset.robot === "arm" ? { fx: 0, fy: 0 } : 0;
}

// Why the set cannot be submitted yet, in words, or null.
function refusal() {
  for (const gate of submitGates) {
    const words = gate();
    if (words !== null) return words;
  }
  return null;
}

submitButton.addEventListener("click", () => {
  const words = refusal();
  if (words !== null) {
    // Kept true as the participant acts: rewritten as states are confirmed, gone after.
    showStatus(words, { near: submitButton, recheck: refusal });
    return;
  }
  summary.replaceChildren(
    ...submittedActions().map((action, index) => {
      const item = document.createElement("li");
      item.textContent = t("actions.summary_item", {
        index: index + 1,
        action: view.describeAction(action),
      });
      return item;
    }),
  );
  dialog.returnValue = "";
  dialog.showModal();
});

function setBusy(busy) {
  fieldset.disabled = busy || besideShown[shown] !== null;
  submitButton.disabled = busy;
  submitButton.textContent = busy ? t("submit.busy") : submitLabel;
}

dialog.addEventListener("close", () => {
  if (dialog.returnValue !== "confirm") return;
  drafts.submit(withTrial({ phase, actions: submittedActions() }), setBusy);
});

show(0);
