// The participant's side of the study API: JSON requests, a visible message with a retry
// when the server cannot be reached, retries by themselves while the server says it is
// unavailable (503), and the event log (page views, focus, first moves).
// What a participant reads is in the page's language (messages.js); the server's own words
// (English, for developers) stay in ApiError.detail.

import { language, t } from "./messages.js";

export const PARTICIPANTS_URL = "/api/participants";
export const DRAFT_URL = "/api/participants/me/draft";
export const DEMONSTRATIONS_URL = "/api/participants/me/demonstrations";
const EVENTS_URL = "/api/participants/me/events";
// Smooth on any screen; the server downsamples its 10 kHz rollout to this rate.
const PLAYBACK_FPS = 60;

export function trajectoryUrl(skill) {
  return `/api/skills/${encodeURIComponent(skill)}/trajectory?fps=${PLAYBACK_FPS}`;
}

// While the server answers 503 a request is sent again after the Retry-After it gives,
// doubling from 1 s up to 30 s, with jitter so that many pages do not return in step.
const RETRY_FIRST_MS = 1000;
const RETRY_MAX_MS = 30000;

export function retryDelayMs(attempt, retryAfterSeconds) {
  const backoff = Math.min(RETRY_MAX_MS, RETRY_FIRST_MS * 2 ** attempt);
  const asked = Number.isFinite(retryAfterSeconds) ? retryAfterSeconds * 1000 : 0;
  return Math.max(asked, backoff) * (1 + Math.random() * 0.25);
}

function retryAfterOf(response) {
  const seconds = Number.parseFloat(response.headers.get("Retry-After") ?? "");
  return Number.isFinite(seconds) && seconds >= 0 ? seconds : null;
}

// What went wrong, in words for the participant.
function problemMessage(status) {
  if (status === 0) return t("error.unreachable");
  if (status === 429) return t("error.too_many_requests");
  if (status >= 500) return t("error.server", { status });
  return t("error.refused", { status });
}

export class ApiError extends Error {
  // status 0 means the request never got an answer (offline, server restarting); `detail`
  // is the server's explanation, if it gave one; `retryAfterSeconds` its Retry-After.
  constructor(status, detail = null, retryAfterSeconds = null) {
    super(problemMessage(status));
    this.status = status;
    this.detail = detail;
    this.retryAfterSeconds = retryAfterSeconds;
  }

  get retryable() {
    return this.status === 0 || this.status >= 500;
  }

  // The server is up but its database is not: it will be back by itself.
  get unavailable() {
    return this.status === 503;
  }
}

function detailOf(body) {
  // Every error of the study's API is {"detail": "what is wrong"}; a proxy's may not be.
  return body && typeof body.detail === "string" ? body.detail : null;
}

// `keepalive` lets a request finish while the page is being left.
export async function apiRequest(method, url, body, { keepalive = false } = {}) {
  const options = {
    method,
    keepalive,
    credentials: "same-origin",
    headers: { Accept: "application/json" },
  };
  if (body !== undefined) {
    options.headers["Content-Type"] = "application/json";
    options.body = JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(url, options);
  } catch {
    throw new ApiError(0);
  }
  if (response.status === 401) {
    // The session cookie is gone (cleared, or another browser): start again from the link.
    window.location.assign("/");
  }
  const text = await response.text();
  let data = null;
  try {
    data = text ? JSON.parse(text) : null;
  } catch {
    data = null;
  }
  if (!response.ok) {
    throw new ApiError(response.status, detailOf(data), retryAfterOf(response));
  }
  return data;
}

// --- the status banner -------------------------------------------------------------------

const banner = document.getElementById("status");
const bannerMessage = document.getElementById("status-message");
const bannerRetry = document.getElementById("status-retry");
let retryAction = null;
let shownFor = null;

bannerRetry.addEventListener("click", () => {
  const action = retryAction;
  hideStatus();
  if (action) action();
});

// `what` names the action the message is about, so that its later success can clear it.
export function showStatus(message, { retry = null, what = null } = {}) {
  bannerMessage.textContent = message;
  retryAction = retry;
  shownFor = what;
  bannerRetry.hidden = retry === null;
  banner.hidden = false;
}

export function hideStatus() {
  banner.hidden = true;
  retryAction = null;
  shownFor = null;
}

// --- the "briefly unavailable" notice (a polite live region) ------------------------------

const notice = document.getElementById("retrying");
// The actions waiting for the server to come back; the notice shows while there is one.
const waiting = new Set();

function noteWaiting(what, isWaiting) {
  if (isWaiting) waiting.add(what);
  else waiting.delete(what);
  if (!notice) return;
  if (waiting.size > 0 && notice.hidden) {
    // One stable sentence: a screen reader announces it once, not at every attempt.
    notice.textContent = t("status.unavailable");
    notice.hidden = false;
  } else if (waiting.size === 0) {
    notice.hidden = true;
  }
}

// Runs `request` until it gets an answer. While the server says it is unavailable (503)
// it is sent again by itself, with backoff, under a calm notice; a lost connection or
// another server error shows what failed (`what`, in the participant's words) with a
// "Try again" button. Either way the participant's work stays on the page. Answers the
// participant must act on (4xx) are passed to the caller.
export function untilAnswered(request, what) {
  return new Promise((resolve, reject) => {
    let unavailableAttempts = 0;
    const attempt = () => {
      request().then(
        (value) => {
          noteWaiting(what, false);
          if (shownFor === what) hideStatus();
          resolve(value);
        },
        (error) => {
          if (error instanceof ApiError && error.unavailable) {
            if (shownFor === what) hideStatus();
            noteWaiting(what, true);
            const delay = retryDelayMs(unavailableAttempts, error.retryAfterSeconds);
            unavailableAttempts += 1;
            window.setTimeout(attempt, delay);
          } else if (error instanceof ApiError && error.retryable) {
            noteWaiting(what, false);
            unavailableAttempts = 0;
            showStatus(t("status.failed", { action: what, reason: error.message }), {
              retry: attempt,
              what,
            });
          } else {
            noteWaiting(what, false);
            reject(error);
          }
        },
      );
    };
    attempt();
  });
}

// --- events --------------------------------------------------------------------------------

// Events that could not be delivered wait here and go with the next one, or after a
// backoff, so that an outage loses nothing; the client's clock is kept because the server
// stamps arrival time.
const pendingEvents = [];
let eventRetryTimer = null;
let eventFailures = 0;

async function deliver(event) {
  let response;
  try {
    response = await fetch(EVENTS_URL, {
      method: "POST",
      credentials: "same-origin",
      keepalive: true,
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify(event),
    });
  } catch {
    throw new ApiError(0);
  }
  if (response.status === 401) {
    // Signed out here (the return link was opened in another browser): the study link
    // says where the study goes on, as soon as the participant is back on this page.
    window.location.assign("/");
    return;
  }
  if (!response.ok && response.status >= 500) {
    throw new ApiError(response.status, null, retryAfterOf(response));
  }
}

async function drainEvents() {
  while (pendingEvents.length > 0) {
    try {
      await deliver(pendingEvents[0]);
    } catch (error) {
      if (eventRetryTimer === null) {
        const delay = retryDelayMs(eventFailures, error.retryAfterSeconds);
        eventFailures += 1;
        eventRetryTimer = window.setTimeout(() => {
          eventRetryTimer = null;
          flushEvents();
        }, delay);
      }
      return;
    }
    eventFailures = 0;
    pendingEvents.shift();
  }
}

// Drains run one after another, so that no event is sent twice.
let delivery = Promise.resolve();

function flushEvents() {
  delivery = delivery.then(drainEvents);
  return delivery;
}

export function logEvent(kind, phase = null, detail = {}) {
  pendingEvents.push({
    kind,
    phase,
    detail: { ...detail, client_time: new Date().toISOString() },
  });
  return flushEvents();
}

window.addEventListener("online", flushEvents);

// A page view (with the language it was shown in: a study may let browsers choose), and the
// page being hidden or shown again (another tab, a minimised window).
export function logPageActivity(page, phase = null) {
  logEvent("page_view", phase, { page, language });
  document.addEventListener("visibilitychange", () => {
    logEvent(document.visibilityState === "hidden" ? "blur" : "focus", phase, { page });
  });
}
