// Loaded only in an actions trial that shows the optimal action (SPEC 7): "Confirm this
// action" sends the action at the state shown to the server, which records it and answers
// with the optimal action there; that is drawn beside the participant's, for that state
// only, and the action can no longer be changed. The page's data carries the actions
// confirmed before a reload, with theirs. Every state must be confirmed before submitting.

import { ApiError, apiRequest, showError, untilAnswered } from "./api.js";
import { t } from "./messages.js";
import { actionsTrial } from "./actions.js";

const OPTIMAL_ACTION_URL = "/api/participants/me/optimal-action";

const data = JSON.parse(document.getElementById("actions-trial").textContent);
const statesTotal = data.given_states.length;
const button = document.getElementById("confirm-action");
const buttonLabel = button.textContent;

actionsTrial.describeBeside = (action) => t("optimal.description", { action });
for (const { index, action, optimal } of data.confirmed) actionsTrial.fix(index, action, optimal);

actionsTrial.onShow((index) => {
  const fixed = actionsTrial.isFixed(index);
  actionsTrial.setLocked(fixed);
  button.disabled = fixed;
  button.textContent = fixed ? t("optimal.confirmed") : buttonLabel;
});

actionsTrial.addSubmitGate(() => {
  const open = [];
  for (let index = 0; index < statesTotal; index += 1) {
    if (!actionsTrial.isFixed(index)) open.push(index + 1);
  }
  return open.length === 0 ? null : t("optimal.confirm_all", { states: open.join(", ") });
});

button.addEventListener("click", () => {
  const index = actionsTrial.shown;
  const action = actionsTrial.currentAction();
  button.disabled = true;
  actionsTrial.setLocked(true);
  untilAnswered(
    () =>
      apiRequest(
        "POST",
        OPTIMAL_ACTION_URL,
        actionsTrial.withTrial({ phase: actionsTrial.phase, index, action }),
      ),
    t("action.confirm"),
    { near: button },
  ).then(
    // The server's answer is what it recorded: the first confirmed action, on a repeat.
    (answer) => actionsTrial.fix(answer.index, answer.action, answer.optimal),
    (error) => {
      // 409: this state was confirmed elsewhere (another tab) or the trial is over; the
      // page as the server has it now shows which.
      if (error instanceof ApiError && error.status === 409) {
        window.location.reload();
        return;
      }
      actionsTrial.setLocked(false);
      button.disabled = false;
      showError(error, { what: t("action.confirm"), near: button });
    },
  );
});
