// The consent form: no ticked box, no participant. Agreeing creates the participant (the
// server sets the session cookie) and moves on to the instructions.

import { Dismissed, PARTICIPANTS_URL, apiRequest, untilAnswered } from "./api.js";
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

// A consent refused as someone's who is in the study already (409) reloads the page: the
// server then shows where they go on (the page this browser is at, or that the study goes on
// in another browser, or that the recruiter's id has started). Only a refusal of the
// enrolment key, which the server cannot see in a page request, brings the form back, with
// this note and a fresh key.
const REFUSED_ITEM = "teachlab-consent-refused";

// Why the server refused the consent, in the participant's words: the link's parameters
// are malformed (422), or what the server said.
function refusal(error) {
  if (error.status === 422) return t("consent.invalid_link");
  return error.message;
}

function showError(message) {
  errorBox.textContent = message;
  errorBox.hidden = false;
}

if (sessionStorage.getItem(REFUSED_ITEM)) {
  sessionStorage.removeItem(REFUSED_ITEM);
  showError(t("consent.already_started"));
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
  const request = () => apiRequest("POST", PARTICIPANTS_URL, body);
  untilAnswered(request, t("action.start_study"), { near: button }).then(
    () => {
      sessionStorage.removeItem(ENROLMENT_KEY_ITEM);
      window.location.assign(form.dataset.next);
    },
    (error) => {
      if (error.status === 409) {
        sessionStorage.removeItem(ENROLMENT_KEY_ITEM);
        sessionStorage.setItem(REFUSED_ITEM, "1");
        window.location.reload();
        return;
      }
      if (!(error instanceof Dismissed)) showError(refusal(error));
      button.disabled = false;
    },
  );
});
