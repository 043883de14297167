// A questionnaire: the answers are saved on the server as they are given (a reload keeps
// them), submitted once, and a refused answer is shown at its question.

import { ApiError, Dismissed, apiRequest, logPageActivity, untilAnswered } from "./api.js";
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
  const request = () => apiRequest("PUT", draftUrl, { answers: answers() });
  untilAnswered(request, t("action.save_answers"), { near: submitButton }).catch(() => {});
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

// The questions marked invalid, each with its problem: "required" or "invalid".
const flagged = new Map();

function clearErrors() {
  flagged.clear();
  for (const error of form.querySelectorAll(".field-error")) {
    error.hidden = true;
    error.replaceChildren();
  }
  for (const field of form.querySelectorAll("[aria-invalid]")) field.removeAttribute("aria-invalid");
}

function inputsOf(question) {
  return [...question.querySelectorAll("input")];
}

function focusQuestion(question) {
  const inputs = inputsOf(question);
  (inputs.find((input) => input.checked) || inputs[0]).focus();
}

function flag(question, problem) {
  flagged.set(question, problem);
  const text = question.querySelector(".field-error");
  text.textContent = problem === "required" ? t("answer.required") : t("answer.invalid");
  text.hidden = false;
  for (const input of inputsOf(question)) input.setAttribute("aria-invalid", "true");
}

function unflag(question) {
  flagged.delete(question);
  const text = question.querySelector(".field-error");
  text.hidden = true;
  text.textContent = "";
  for (const input of inputsOf(question)) input.removeAttribute("aria-invalid");
}

// What is wrong with a question's answer as the page holds it, as far as the page can tell
// (the server checks every answer again): "required", "invalid" or null.
function problemOf(question) {
  const kind = question.dataset.kind;
  const required = "required" in question.dataset;
  if (kind === "number") {
    const input = inputsOf(question)[0];
    if (input.validity.badInput) return "invalid";
    if (input.value.trim() === "") return required ? "required" : null;
    const { rangeUnderflow, rangeOverflow, stepMismatch } = input.validity;
    return rangeUnderflow || rangeOverflow || stepMismatch ? "invalid" : null;
  }
  const value = valueOf(question);
  if (kind === "text") return required && value.trim() === "" ? "required" : null;
  if (kind === "multiple_choice") return required && value.length === 0 ? "required" : null;
  return required && value === null ? "required" : null;
}

// A question's own words, without its "(required)" note.
function questionText(question) {
  const label = question.querySelector("legend, label").cloneNode(true);
  for (const note of label.querySelectorAll("span")) note.remove();
  return label.textContent.trim();
}

// Every question flagged, named at once above the Submit button, each a link to it.
function showSummary() {
  if (flagged.size === 0) {
    formError.hidden = true;
    formError.replaceChildren();
    return;
  }
  const onlyMissing = [...flagged.values()].every((problem) => problem === "required");
  const heading = document.createElement("p");
  heading.textContent = onlyMissing ? t("answers.missing") : t("answers.to_check");
  const list = document.createElement("ul");
  for (const question of flagged.keys()) {
    const link = document.createElement("a");
    link.href = `#${inputsOf(question)[0].id || question.querySelector("fieldset").id}`;
    link.textContent = questionText(question);
    link.addEventListener("click", (event) => {
      event.preventDefault();
      focusQuestion(question);
    });
    const item = document.createElement("li");
    item.append(link);
    list.append(item);
  }
  formError.replaceChildren(heading, list);
  formError.hidden = false;
}

// Every question the page can tell is unanswered or wrong, flagged and named together; the
// first is focused. True if there was one (then nothing is sent).
function checkAnswers() {
  const questions = [...form.querySelectorAll("[data-item]")];
  for (const question of questions) {
    const problem = problemOf(question);
    if (problem !== null) flag(question, problem);
  }
  showSummary();
  const first = questions.find((question) => flagged.has(question));
  if (first) focusQuestion(first);
  return first !== undefined;
}

// The messages stay true: a question answered as asked loses its message and its place in
// the summary (a new problem is named at the next submit, not while the participant types).
form.addEventListener("input", (event) => {
  const question = event.target.closest("[data-item]");
  if (!question || !flagged.has(question) || problemOf(question) !== null) return;
  unflag(question);
  showSummary();
});

function showError(error) {
  if (error instanceof Dismissed) return; // the participant closed its message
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
  flag(question, /^is required/.test(match[2]) ? "required" : "invalid");
  showSummary();
  focusQuestion(question);
}

// --- submission -----------------------------------------------------------------------------

form.addEventListener("submit", (event) => {
  event.preventDefault();
  const unsaved = draftTimer !== null;
  clearTimeout(draftTimer);
  draftTimer = null;
  clearErrors();
  // What the page can see is wrong is named without a request: a refusal it expects.
  if (checkAnswers()) {
    if (unsaved) saveDraft();
    return;
  }
  submitButton.disabled = true;
  const body = { answers: answers() };
  const request = () => apiRequest("POST", submitUrl, body);
  untilAnswered(request, t("action.submit_answers"), { near: submitButton }).then(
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
