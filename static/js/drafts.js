// Keeping a trial's work on the server as the participant changes it (the sliders of a
// states trial, the actions of an actions trial), so that a reload finds it again, and
// submitting it once confirmed.
//
// One save at a time: changes made while one is under way (or waiting for the server to
// come back) go with one more request when it ends, not with a queue of retrying copies.
// Leaving the page within the pause still saves the last change. A submission confirmed
// while a save's request is on the wire is sent once that request is answered: sent at
// once, it could reach the server first and make the save a 409 of a trial already
// submitted. A save waiting to retry (a 503's backoff, or a failure waiting on its Try
// again button) is not waited for, and nothing more is saved once the submission is under
// way: it carries the work itself.

import {
  ApiError,
  DEMONSTRATIONS_URL,
  DRAFT_URL,
  apiRequest,
  showError,
  untilAnswered,
} from "./api.js";
import { t } from "./messages.js";

// Long enough to send one request per gesture, short enough that a reload a moment later
// still finds the work where it was.
const DRAFT_DELAY_MS = 400;

// `body()` gives the draft as the page shows it now, `what` is the message key that names
// the save to the participant, `onConflict()` runs when the server answers that the trial
// is no longer theirs to change (409: another tab moved on), and `nextUrl` and `doneUrl`
// are where a submitted trial goes on to (the study's next step, or its end); a message
// about a save or the submission is shown under `near` (the page's Submit button).
export function draftKeeper({ body, what, onConflict, near, nextUrl, doneUrl }) {
  let timer = null;
  let saving = false;
  let changedSince = false;
  let submitting = false;
  // The save's request on the wire, if any: settled, never rejected.
  let onItsWay = Promise.resolve();

  function send() {
    if (submitting) return Promise.resolve();
    const sent = apiRequest("PUT", DRAFT_URL, body());
    onItsWay = sent.then(
      () => {},
      () => {},
    );
    return sent;
  }

  function save() {
    timer = null;
    if (submitting) return;
    if (saving) {
      changedSince = true;
      return;
    }
    saving = true;
    changedSince = false;
    // The retry reads the work again, so it saves what the page shows when it runs.
    untilAnswered(send, t(what), { near })
      .catch((error) => {
        if (error instanceof ApiError && error.status === 409) onConflict();
        else showError(error, { what: t(what), near });
      })
      .finally(() => {
        saving = false;
        if (changedSince) save();
      });
  }

  window.addEventListener("pagehide", () => {
    if (timer === null) return;
    clearTimeout(timer);
    timer = null;
    apiRequest("PUT", DRAFT_URL, body(), { keepalive: true }).catch(() => {});
  });

  return {
    // The work changed: saved once a pause follows.
    changed() {
      clearTimeout(timer);
      timer = setTimeout(save, DRAFT_DELAY_MS);
    },
    // Submit `submission`, fixed at confirmation (a retry after a lost answer sends it
    // unchanged and the server answers with the first result), once the save on the wire,
    // if any, is answered; nothing more is saved meanwhile. `setBusy(busy)` shows the page
    // busy while it is under way; a refusal other than a 409 gives the page back.
    submit(submission, setBusy) {
      clearTimeout(timer);
      timer = null;
      submitting = true;
      setBusy(true);
      const post = () => apiRequest("POST", DEMONSTRATIONS_URL, submission);
      onItsWay
        .then(() => untilAnswered(post, t("action.submit"), { near }))
        .then(
          (result) => window.location.assign(result.completed ? doneUrl : nextUrl),
          (error) => {
            if (error instanceof ApiError && error.status === 409) {
              onConflict();
              return;
            }
            submitting = false;
            setBusy(false);
            showError(error, { what: t("action.submit"), near });
          },
        );
    },
  };
}
