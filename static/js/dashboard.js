// The experimenter's live dashboard: polls the admin JSON and redraws counts, tables and charts.

import { drawIntervalChart, formatNumber } from "./admin-chart.js";

const root = document.getElementById("dashboard");
const refreshMs = Number(root.dataset.refreshSeconds || 3) * 1000;
const live = document.getElementById("live-status");
const STATUS_LABEL = {
  completed: "completed", active: "active", dropped_out: "dropped out",
  waiting: "waiting", overdue: "overdue", closed: "closed",
};
const AXIS_LABEL = { abs_det_phibar: "|det Φ̄|", e_rmse: "E_RMSE" };

function cell(text, className = "") {
  const td = document.createElement("td");
  td.textContent = text;
  if (className) td.className = className;
  return td;
}

function timeOf(iso) {
  return iso ? iso.replace("T", " ").replace(/\.\d+/, "").replace("+00:00", "").replace("Z", "") : "–";
}

const databaseBanner = document.getElementById("database-banner");
const databaseBannerDetail = document.getElementById("database-banner-detail");

// A 503 from the dashboard's own poll: the server is up but its database is not.
class DatabaseFailing extends Error {}

function showDatabaseBanner(detail) {
  databaseBannerDetail.textContent = detail;
  databaseBanner.hidden = false;
}

async function getJSON(url) {
  const response = await fetch(url, { credentials: "same-origin", headers: { Accept: "application/json" } });
  if (response.status === 401) {
    window.location.assign(`/admin/login?next=${encodeURIComponent("/admin")}`);
    throw new Error("signed out");
  }
  if (response.status === 503) {
    const body = await response.json().catch(() => null);
    throw new DatabaseFailing(body && typeof body.detail === "string" ? body.detail : "");
  }
  if (!response.ok) throw new Error(`${url}: HTTP ${response.status}`);
  return response.json();
}

function showProgress(progress) {
  for (const [key, value] of Object.entries(progress.totals)) {
    const total = root.querySelector(`[data-total="${key}"]`);
    if (total) total.textContent = String(value);
    const split = root.querySelector(`[data-split="${key}"]`);
    if (split) split.textContent = progress.groups.map((g) => `${g} ${progress.by_group[g][key]}`).join(" · ");
  }
  const body = root.querySelector("#phase-table tbody");
  body.replaceChildren(
    ...progress.groups.map((group) => {
      const row = document.createElement("tr");
      const name = document.createElement("td");
      const swatch = document.createElement("span");
      swatch.className = `swatch ${group}`;
      name.append(swatch, group);
      row.append(name);
      for (const phase of progress.phases) {
        const now = phase.in_phase[group];
        const td = cell(String(phase.submitted[group]), "num");
        td.dataset.phase = String(phase.phase);
        td.dataset.group = group;
        td.title = `${phase.submitted[group]} submitted, ${now} working on it now`;
        if (now) {
          const working = document.createElement("span");
          working.className = "subtle";
          working.textContent = ` (+${now} now)`;
          td.append(working);
        }
        row.append(td);
      }
      row.append(cell(String(progress.by_group[group].completed), "num"));
      row.append(cell(String(progress.by_group[group].dropped_out), "num"));
      return row;
    }),
  );
  const recent = root.querySelector("#recent-table tbody");
  if (progress.recent.length === 0) {
    const row = document.createElement("tr");
    const td = cell("Nobody has started yet. Share the study link above.", "subtle");
    td.colSpan = 6;
    row.append(td);
    recent.replaceChildren(row);
    return;
  }
  recent.replaceChildren(
    ...progress.recent.map((p) => {
      const row = document.createElement("tr");
      const id = document.createElement("td");
      const link = document.createElement("a");
      link.href = `/admin/participants/${p.id}`;
      link.textContent = `#${p.id}`;
      id.append(link);
      const badge = document.createElement("span");
      badge.className = `badge ${p.status === "dropped_out" ? "dropped" : p.status}`;
      badge.textContent = STATUS_LABEL[p.status];
      const statusCell = cell("");
      statusCell.append(badge);
      row.append(id, cell(p.external_id || "–"), cell(p.group), cell(String(p.phase), "num"),
        statusCell, cell(timeOf(p.last_seen_at)));
      return row;
    }),
  );
}

// The axis of a study with a phase of several trials: a trial's number (or a phase's "P1")
// under each mark and, a row below, each phase's skill under its marks (so "P3 S1 · trials"
// under the block's eight numbers), since twelve "P3.2 S1" side by side do not fit.
function trialAxis(phases) {
  const spans = [];
  phases.forEach((p, c) => {
    const last = spans[spans.length - 1];
    if (last && last.phase === p.phase) last.last = c;
    else spans.push({ phase: p.phase, first: c, last: c, label: p.trial ? `P${p.phase} ${p.skill} · trials` : p.skill });
  });
  return { tickLabels: phases.map((p) => (p.trial ? String(p.trial) : `P${p.phase}`)), spans };
}

function showResults(results) {
  // "P3.2 S1" for trial 2 of a phase of several trials (the API gives no trial otherwise).
  const categories = results.phases.map((p) => `P${p.phase}${p.trial ? `.${p.trial}` : ""} ${p.skill}`);
  const axis = results.phases.some((p) => p.trial) ? trialAxis(results.phases) : {};
  for (const [measure, label] of Object.entries(results.measures)) {
    // A study of actions only has no |det Φ̄| chart: the page says why in its place.
    const svg = document.getElementById(`chart-${measure}`);
    if (!svg) continue;
    const values = {};
    for (const group of results.groups) {
      values[group] = results.phases.map((phase) => {
        const c = phase.measures[measure].find((x) => x.group === group);
        if (!c || c.mean === null) return null;
        const sd = c.sd ?? 0;
        return {
          center: c.mean,
          low: c.mean - sd,
          high: c.mean + sd,
          detail: `${label} mean ${formatNumber(c.mean)} ± ${formatNumber(c.sd)} (n = ${c.n}` +
            `${c.n_diverged ? `, ${c.n_diverged} diverged` : ""})`,
        };
      });
    }
    drawIntervalChart(svg, {
      categories,
      ...axis,
      emptyText: svg.dataset.emptyText,
      series: results.groups.map((g) => ({ key: g, label: g })),
      values,
      mode: "point",
      scale: "linear",
      yLabel: AXIS_LABEL[measure] || label,
      width: 460,
      height: 290,
      domain: [0, measure === "abs_det_phibar" ? 1 : 0],
    });
  }
  document.getElementById("results-note").textContent =
    `${results.n_submissions} submissions, ${results.n_diverged} with a diverged learnt rollout. ` +
    "No outliers removed here; the analysis page applies the 3-sd rule and the tests.";
}

// Results change only when a submission arrives, so they are fetched again only then.
let submissionsShown = null;

// /healthz is 503 while the database fails, reads included or not (a locked or full
// database still answers the dashboard's reads): the banner follows it.
async function checkDatabase() {
  const response = await fetch(root.dataset.healthUrl, { headers: { Accept: "application/json" } });
  if (response.status === 503) {
    const body = await response.json().catch(() => null);
    throw new DatabaseFailing(body && typeof body.detail === "string" ? body.detail : "");
  }
}

async function refresh() {
  try {
    await checkDatabase();
    const progress = await getJSON(root.dataset.progressUrl);
    showProgress(progress);
    const submitted = progress.phases.reduce(
      (sum, phase) => sum + Object.values(phase.submitted).reduce((a, b) => a + b, 0), 0);
    if (submitted !== submissionsShown) {
      showResults(await getJSON(root.dataset.resultsUrl));
      submissionsShown = submitted;
    }
    databaseBanner.hidden = true;
    live.classList.remove("stale");
    live.textContent = `Live · updated ${new Date().toISOString().slice(11, 19)} UTC`;
  } catch (error) {
    if (error instanceof DatabaseFailing) showDatabaseBanner(error.message);
    live.classList.add("stale");
    live.textContent = error instanceof DatabaseFailing
      ? "Not updating: the database is failing; retrying"
      : `Not updating (${error.message}); retrying`;
  }
  window.setTimeout(refresh, refreshMs);
}

for (const button of root.querySelectorAll("[data-copy]")) {
  button.addEventListener("click", async () => {
    const input = document.getElementById(button.dataset.copy);
    input.select();
    try {
      await navigator.clipboard.writeText(input.value);
      button.textContent = "Copied";
    } catch {
      button.textContent = "Press Ctrl+C";
    }
    window.setTimeout(() => { button.textContent = "Copy"; }, 1500);
  });
}

refresh();
