// Logs the page view and copies the completion code, for pasting at the recruiter's site.

import { logPageActivity } from "./api.js";
import { showLocalDates } from "./local-dates.js";
import { t } from "./messages.js";

logPageActivity("done");
showLocalDates();

const button = document.getElementById("copy-code");
const note = document.getElementById("copy-done");

if (button) {
  button.addEventListener("click", () => {
    navigator.clipboard.writeText(button.dataset.code).then(
      () => {
        note.textContent = t("copy.done");
      },
      () => {
        note.textContent = t("copy.failed");
      },
    );
  });
}
