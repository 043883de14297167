// A questionnaire: the answers are saved on the server as they are given (a reload keeps
// them), submitted once, and a refused answer is shown at its question.

import { ApiError, apiRequest, logPageActivity, untilAnswered } from "./api.js";
import { t } from "./messages.js";

// As the sliders' drafts: one request per pause in typing or clicking.
const DRAFT_DELAY_MS = 400;

const form = document.getElementById("questionnaire");
const name = form.dataset.name;
const draftUrl = `/api/participants/me/answers/${encodeURIComponent(name)}`;
const submitUrl = `/api/participants/me/questionnaires/${encodeURIComponent(name)}`;
const submitButton = document.getElementById("submit-answers");
const formError = document.getElementById("form-error");

logPageActivity("questionnaire");

// A page brought back by the browser's back button may show a questionnaire already sent.
window.addEventListener("pageshow", (event) => {
  if (event.persisted) window.location.reload();
});

function valueOf(question) {
  const kind = question.dataset.kind;
  const inputs = [...question.querySelectorAll("input")];
  if (kind === "multiple_choice") {
    return inputs.filter((input) => input.checked).map((input) => input.value);
  }
  if (kind === "single_choice" || kind === "likert") {
    const chosen = inputs.find((input) => input.checked);
    if (!chosen) return null;
    return kind === "likert" ? Number(chosen.value) : chosen.value;
  }
  const text = inputs[0].value;
  if (kind === "number") return text.trim() === "" ? null : Number(text);
  return text;
}

function answers() {
  const result = {};
  for (const question of form.querySelectorAll("[data-item]")) {
    const value = valueOf(question);
    // An unfinished number (e.g. "1e") reads as NaN: not an answer yet.
    result[question.dataset.item] = Number.isNaN(value) ? null : value;
  }
  return result;
}

// --- drafts -------------------------------------------------------------------------------

let draftTimer = null;

function saveDraft() {
  draftTimer = null;
  untilAnswered(() => apiRequest("PUT", draftUrl, { answers: answers() }), t("action.save_answers"))
    .catch(() => {});
}

form.addEventListener("input", () => {
  clearTimeout(draftTimer);
  draftTimer = setTimeout(saveDraft, DRAFT_DELAY_MS);
});

// Leaving the page with a draft not yet sent: send it on the way out.
window.addEventListener("pagehide", () => {
  if (draftTimer === null) return;
  clearTimeout(draftTimer);
  draftTimer = null;
  apiRequest("PUT", draftUrl, { answers: answers() }, { keepalive: true }).catch(() => {});
});

// --- errors at their question ---------------------------------------------------------------

function clearErrors() {
  for (const error of form.querySelectorAll(".field-error")) {
    error.hidden = true;
    error.textContent = "";
  }
  for (const field of form.querySelectorAll("[aria-invalid]")) field.removeAttribute("aria-invalid");
}

function showError(error) {
  // The server names the item in English for developers: "answers.<item>: what is wrong".
  // The participant reads the page's language: a short message at the question, whose
  // own hint (bounds, length) is read with it.
  const match = /^answers\.([a-z][a-z0-9_]*): (.*)$/s.exec(error.detail || "");
  const question = match && form.querySelector(`[data-item="${match[1]}"]`);
  if (!question) {
    formError.textContent = error.message;
    formError.hidden = false;
    formError.focus();
    return;
  }
  const missing = /^is required/.test(match[2]);
  const text = question.querySelector(".field-error");
  text.textContent = missing ? t("answer.required") : t("answer.invalid");
  text.hidden = false;
  const inputs = [...question.querySelectorAll("input")];
  for (const input of inputs) input.setAttribute("aria-invalid", "true");
  (inputs.find((input) => input.checked) || inputs[0]).focus();
}

// --- submission -----------------------------------------------------------------------------

form.addEventListener("submit", (event) => {
  event.preventDefault();
  clearTimeout(draftTimer);
  draftTimer = null;
  clearErrors();
  submitButton.disabled = true;
  const body = { answers: answers() };
  untilAnswered(() => apiRequest("POST", submitUrl, body), t("action.submit_answers")).then(
    () => window.location.assign(form.dataset.nextUrl),
    (error) => {
      submitButton.disabled = false;
      if (error instanceof ApiError && error.status === 409) {
        // Answered already (another tab) or not its turn: the study's current page says.
        window.location.assign(form.dataset.nextUrl);
        return;
      }
      showError(error);
    },
  );
});
