// Loaded only in a guided trial: "Check score" asks the server for 100 |det Phibar| of the
// via points on the sliders and shows it as a number and a bar, as often as asked.

import { apiRequest, showError, untilAnswered } from "./api.js";
import { formatNumber, t } from "./messages.js";
import { controls, trialNumber } from "./trial.js";

const SCORE_URL = "/api/participants/me/score";

const button = document.getElementById("check-score");
const value = document.getElementById("score-value");
const meter = document.getElementById("score-meter");
const staleNote = document.getElementById("score-note");

let checked = false;

function markStale(stale) {
  value.classList.toggle("is-stale", stale);
  staleNote.hidden = !stale;
}

controls.onInput(() => {
  if (checked) markStale(true);
});

button.addEventListener("click", () => {
  button.disabled = true;
  untilAnswered(
    () =>
      apiRequest(
        "POST",
        SCORE_URL,
        trialNumber === null
          ? { points: controls.points() }
          : { points: controls.points(), trial: trialNumber },
      ),
    t("action.check_score"),
    { near: button },
  )
    .then(
      ({ score }) => {
        value.textContent = formatNumber(score, 1);
        meter.value = score;
        checked = true;
        markStale(false);
      },
      (error) => showError(error, { what: t("action.check_score"), near: button }),
    )
    .finally(() => {
      button.disabled = false;
    });
});
