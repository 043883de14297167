// The analysis page's interactive chart: mean change +- sd per comparison and group.

import { drawIntervalChart, formatNumber } from "./admin-chart.js";

const root = document.getElementById("analysis");
const svg = document.getElementById("comparison-chart");
const buttons = root.querySelectorAll("[data-measure]");
const LABELS = {
  abs_det_phibar: "change in |det Φ̄|",
  e_rmse: "change in E_RMSE",
  e_l2: "change in E_l2",
  action_error: "change in the action error",
};

// "P3", or "P3.8" for trial 8 of phase 3 (the analysis leaves a trial of 1 out).
function position(phase, trial) {
  return trial ? `P${phase}.${trial}` : `P${phase}`;
}

function testLine(test) {
  if (!test) return "no test (fewer than two values in a group)";
  if (test.t === null) return "no test (both groups constant)";
  return `t(${test.df}) = ${formatNumber(test.t)}, p = ${formatNumber(test.p)}; ` +
    `Welch p = ${formatNumber(test.welch_p)}; d = ${formatNumber(test.cohens_d)}; ` +
    `95% CI [${formatNumber(test.ci_low)}, ${formatNumber(test.ci_high)}]`;
}

function draw(analysis, measure) {
  const contrasts = analysis.comparisons.filter((c) => c.measure === measure);
  const values = {};
  for (const group of analysis.groups) {
    values[group] = contrasts.map((c) => {
      const sample = c.samples.find((s) => s.group === group);
      const { n, mean, sd } = sample.summary;
      if (mean === null) return null;
      return {
        center: mean,
        low: mean - (sd ?? 0),
        high: mean + (sd ?? 0),
        detail: `mean ${formatNumber(mean)} ± ${formatNumber(sd)}, n = ${n}` +
          `\nremoved as outliers: ${sample.removed.length}, missing a phase: ${sample.n_missing}` +
          `\n${testLine(c.test)}`,
      };
    });
  }
  drawIntervalChart(svg, {
    categories: contrasts.map(
      (c) => `${c.name} ${position(c.earlier, c.earlier_trial)}→${position(c.later, c.later_trial)}`,
    ),
    series: analysis.groups.map((g) => ({ key: g, label: g })),
    values,
    mode: "bar",
    scale: "linear",
    yLabel: LABELS[measure],
    annotations: contrasts.map((c) => (c.test ? c.test.stars : "")),
    emptyText: "No participant has both phases of a comparison yet",
  });
  for (const button of buttons) button.setAttribute("aria-pressed", String(button.dataset.measure === measure));
}

async function main() {
  const response = await fetch(root.dataset.analysisUrl, { credentials: "same-origin" });
  if (!response.ok) {
    document.getElementById("chart-note").textContent = `Could not load the analysis (HTTP ${response.status}).`;
    return;
  }
  const analysis = await response.json();
  let measure = buttons[0].dataset.measure;
  draw(analysis, measure);
  for (const button of buttons) {
    button.addEventListener("click", () => {
      measure = button.dataset.measure;
      draw(analysis, measure);
    });
  }
}

main();
