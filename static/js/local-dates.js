// Writes each <time class="local-date" datetime="..."> in the participant's own time zone
// and language: the server keeps and sends UTC.

export function showLocalDates() {
  const language = document.documentElement.lang || undefined;
  const format = new Intl.DateTimeFormat(language, { dateStyle: "full", timeStyle: "short" });
  for (const element of document.querySelectorAll("time.local-date")) {
    const moment = new Date(element.dateTime);
    if (!Number.isNaN(moment.getTime())) {
      element.textContent = format.format(moment);
    }
  }
}
