// The consent form: no ticked box, no participant. Agreeing creates the participant (the
// server sets the session cookie) and moves on to the instructions.

import { PARTICIPANTS_URL, apiRequest, untilAnswered } from "./api.js";
import { t } from "./messages.js";

const form = document.getElementById("consent-form");
const checkbox = document.getElementById("consent");
const button = document.getElementById("consent-submit");
const errorBox = document.getElementById("consent-error");

// One random key per consent, kept across a reload of this tab: when an answer is lost and
// the request is sent again, the server finds the participant it made instead of starting a
// second one (or refusing a recruiter id as already started).
const ENROLMENT_KEY_ITEM = "teachlab-enrolment-key";

function enrolmentKey() {
  let key = sessionStorage.getItem(ENROLMENT_KEY_ITEM);
  if (!key) {
    const bytes = crypto.getRandomValues(new Uint8Array(16));
    key = btoa(String.fromCharCode(...bytes)).replace(/\+/g, "-").replace(/\//g, "_").replace(/=+$/, "");
    sessionStorage.setItem(ENROLMENT_KEY_ITEM, key);
  }
  return key;
}

// Why the server refused the consent, in the participant's words: the recruiter's id has
// started already (409), or the link's parameters are malformed (422).
function refusal(error) {
  if (error.status === 409) return t("consent.already_started");
  if (error.status === 422) return t("consent.invalid_link");
  return error.message;
}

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
    showError(t("consent.missing"));
    checkbox.focus();
    return;
  }
  button.disabled = true;
  const body = {
    external_id: form.dataset.externalId || null,
    enrolment_key: enrolmentKey(),
    recruiter_params: JSON.parse(form.dataset.recruiter),
    consent: true,
  };
  untilAnswered(() => apiRequest("POST", PARTICIPANTS_URL, body), t("action.start_study")).then(
    () => {
      sessionStorage.removeItem(ENROLMENT_KEY_ITEM);
      window.location.assign(form.dataset.next);
    },
    (error) => {
      showError(refusal(error));
      button.disabled = false;
    },
  );
});
