// The consent form: no ticked box, no participant. Agreeing creates the participant (the
// server sets the session cookie) and moves on to the instructions.

import { PARTICIPANTS_URL, apiRequest, untilAnswered } from "./api.js";

const form = document.getElementById("consent-form");
const checkbox = document.getElementById("consent");
const button = document.getElementById("consent-submit");
const errorBox = document.getElementById("consent-error");

function showError(message) {
  errorBox.textContent = message;
  errorBox.hidden = false;
}

checkbox.addEventListener("change", () => {
  if (checkbox.checked) errorBox.hidden = true;
});

form.addEventListener("submit", (event) => {
  event.preventDefault();
  if (!checkbox.checked) {
    showError("Please tick the box to agree before you start. Without consent you cannot take part.");
    checkbox.focus();
    return;
  }
  button.disabled = true;
  const body = {
    external_id: form.dataset.externalId || null,
    recruiter_params: JSON.parse(form.dataset.recruiter),
    consent: true,
  };
  untilAnswered(() => apiRequest("POST", PARTICIPANTS_URL, body), "Starting the study").then(
    () => window.location.assign(form.dataset.next),
    (error) => {
      showError(error.message);
      button.disabled = false;
    },
  );
});
