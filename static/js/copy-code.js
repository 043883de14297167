// The completion code's Copy button, for pasting the code at the recruiter's site.

import { t } from "./messages.js";

export function enableCopyCode() {
  const button = document.getElementById("copy-code");
  const note = document.getElementById("copy-done");
  if (!button) return;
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
