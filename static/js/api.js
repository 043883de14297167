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

// --- the messages: the status banner and the "briefly unavailable" notice -------------------
//
// Both are in the page's flow, placed right under the control they are about (`near`, the
// row of buttons it is in): a message fixed over the page covered the very button it asked
// the participant to press. Each has a close button, and each stays true: the banner is
// cleared when what it is about succeeds, and one whose words depend on the page
// (`recheck`) is rewritten or cleared whenever the page calls recheckStatus(); the notice
// shows only while something waits for the server.

const main = document.getElementById("main");

// Where a message about `near` goes: after the row of buttons it is in, else after it;
// without one, at the end of the page's content.
function place(element, near) {
  const anchor = near ? near.closest(".actions") ?? near : null;
  if (anchor) {
    if (anchor.nextElementSibling !== element) anchor.after(element);
  } else if (main && element.parentElement !== main) {
    main.append(element);
  }
}

// After a message is closed from its own button, focus goes back to the control it was
// about (a moment later, once the page has given that control back), not to the page's top.
function refocus(message, near) {
  if (!message.contains(document.activeElement)) return;
  window.setTimeout(() => {
    if (near && near.isConnected && !near.disabled) near.focus();
    else main?.focus?.();
  }, 0);
}

const banner = document.getElementById("status");
const bannerMessage = document.getElementById("status-message");
const bannerRetry = document.getElementById("status-retry");
const bannerClose = document.getElementById("status-close");
let retryAction = null;
let dismissAction = null;
let recheckWords = null;
let shownFor = null;
let shownNear = null;

bannerRetry.addEventListener("click", () => {
  const action = retryAction;
  hideStatus();
  if (action) action();
});

bannerClose.addEventListener("click", () => {
  const dismissed = dismissAction;
  refocus(banner, shownNear);
  hideStatus();
  if (dismissed) dismissed();
});

// `what` names the action the message is about, so that its later success can clear it;
// `near` is the control it is about; `retry` repeats the action ("Try again") and `dismiss`
// gives it up when the message is closed; `recheck()` gives the message's words as the page
// is now, or null once it no longer holds.
export function showStatus(
  message,
  { retry = null, dismiss = null, what = null, near = null, recheck = null } = {},
) {
  bannerMessage.textContent = message;
  retryAction = retry;
  dismissAction = dismiss;
  recheckWords = recheck;
  shownFor = what;
  shownNear = near;
  bannerRetry.hidden = retry === null;
  place(banner, near);
  banner.hidden = false;
}

export function hideStatus() {
  banner.hidden = true;
  retryAction = null;
  dismissAction = null;
  recheckWords = null;
  shownFor = null;
  shownNear = null;
}

// The page changed in a way a message may be about: its words are brought up to date.
export function recheckStatus() {
  if (banner.hidden || recheckWords === null) return;
  const words = recheckWords();
  if (words === null) hideStatus();
  else bannerMessage.textContent = words;
}

// The participant closed the message of a failed action: the action is given up, and the
// page gives its controls back (and says nothing more of it).
export class Dismissed extends Error {}

// `error`'s message in the banner, unless the participant has already closed it.
export function showError(error, options = {}) {
  if (error instanceof Dismissed) return;
  showStatus(error.message, options);
}

const notice = document.getElementById("retrying");
const noticeMessage = document.getElementById("retrying-message");
const noticeClose = document.getElementById("retrying-close");
// The actions waiting for the server to come back, each with the control it is about; the
// notice shows while there is one, unless closed during this wait.
const waiting = new Map();
let noticeClosed = false;

noticeClose?.addEventListener("click", () => {
  refocus(notice, [...waiting.values()].at(-1));
  noticeClosed = true;
  notice.hidden = true;
});

function noteWaiting(what, isWaiting, near = null) {
  if (isWaiting) waiting.set(what, near);
  else waiting.delete(what);
  if (!notice) return;
  if (waiting.size > 0 && notice.hidden && !noticeClosed) {
    // One stable sentence: a screen reader announces it once, not at every attempt.
    noticeMessage.textContent = t("status.unavailable");
    place(notice, [...waiting.values()].at(-1));
    notice.hidden = false;
  } else if (waiting.size === 0) {
    notice.hidden = true;
    noticeClosed = false;
  }
}

// Runs `request` until it gets an answer. While the server says it is unavailable (503)
// it is sent again by itself, with backoff, under a calm notice; a lost connection or
// another server error shows what failed (`what`, in the participant's words) with a
// "Try again" button, near the control `near`. Either way the participant's work stays on
// the page. Answers the participant must act on (4xx) are passed to the caller, and so is
// Dismissed when the participant closes the message of a failure instead of trying again.
export function untilAnswered(request, what, { near = null } = {}) {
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
            noteWaiting(what, true, near);
            const delay = retryDelayMs(unavailableAttempts, error.retryAfterSeconds);
            unavailableAttempts += 1;
            window.setTimeout(attempt, delay);
          } else if (error instanceof ApiError && error.retryable) {
            noteWaiting(what, false);
            unavailableAttempts = 0;
            showStatus(t("status.failed", { action: what, reason: error.message }), {
              retry: attempt,
              dismiss: () => reject(new Dismissed(error.message)),
              what,
              near,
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
