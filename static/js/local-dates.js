// Writes each <time class="local-date" datetime="..."> in the participant's own time zone
// and language, with the zone's short name ("GMT+9", "CET"), and names the zone in
// #time-zone-note: the server keeps and sends UTC, and a date without its zone is read
// in whatever zone the reader assumes.

const DATE_AND_TIME = {
  weekday: "long",
  year: "numeric",
  month: "long",
  day: "numeric",
  hour: "numeric",
  minute: "2-digit",
  timeZoneName: "short",
};

export function showLocalDates() {
  const language = document.documentElement.lang || undefined;
  const format = new Intl.DateTimeFormat(language, DATE_AND_TIME);
  const dates = document.querySelectorAll("time.local-date");
  for (const element of dates) {
    const moment = new Date(element.dateTime);
    if (!Number.isNaN(moment.getTime())) {
      element.textContent = format.format(moment);
    }
  }
  const note = document.getElementById("time-zone-note");
  const zone = format.resolvedOptions().timeZone;
  if (note && zone && dates.length) {
    document.getElementById("time-zone-name").textContent = zone;
    note.hidden = false;
  }
}
