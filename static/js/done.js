// Logs the page view and copies the completion code, for pasting at the recruiter's site.

import { logPageActivity } from "./api.js";

logPageActivity("done");

const button = document.getElementById("copy-code");
const note = document.getElementById("copy-done");

if (button) {
  button.addEventListener("click", () => {
    navigator.clipboard.writeText(button.dataset.code).then(
      () => {
        note.textContent = "Copied.";
      },
      () => {
        note.textContent = "Select the code and copy it with your keyboard.";
      },
    );
  });
}
