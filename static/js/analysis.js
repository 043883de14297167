// The analysis page's interactive charts: mean change +- sd per comparison and group, and
// the learning curve (mean +- sd by trial per group) of every phase of several trials.

import { drawCurveChart, drawIntervalChart, formatNumber } from "./admin-chart.js";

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

const CURVE_LABELS = {
  abs_det_phibar: "|det Φ̄|",
  e_rmse: "E_RMSE",
  e_l2: "E_l2",
  action_error: "action error",
};

function drawCurve(analysis, panel, measure) {
  const phase = Number(panel.dataset.curvePhase);
  const curve = analysis.learning_curves.find((c) => c.phase === phase && c.measure === measure);
  const trials = Array.from({ length: curve.trials }, (_, i) => i + 1);
  const values = {};
  for (const group of analysis.groups) {
    values[group] = trials.map((trial) => {
      const point = curve.points.find((p) => p.trial === trial && p.group === group);
      const { n, mean, sd } = point.summary;
      if (mean === null) return null;
      return {
        center: mean,
        low: mean - (sd ?? 0),
        high: mean + (sd ?? 0),
        detail: `mean ${formatNumber(mean)} ± ${formatNumber(sd)}, n = ${n}` +
          `\ndiverged rollouts: ${point.n_diverged}`,
      };
    });
  }
  drawCurveChart(panel.querySelector("svg"), {
    trials,
    series: analysis.groups.map((g) => ({ key: g, label: g })),
    values,
    yLabel: CURVE_LABELS[measure],
    xLabel: "trial",
    emptyText: "No submission in this phase yet",
  });
  for (const button of panel.querySelectorAll("[data-curve-measure]")) {
    button.setAttribute("aria-pressed", String(button.dataset.curveMeasure === measure));
  }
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
  for (const panel of root.querySelectorAll("[data-curve-phase]")) {
    const choices = panel.querySelectorAll("[data-curve-measure]");
    drawCurve(analysis, panel, choices[0].dataset.curveMeasure);
    for (const button of choices) {
      button.addEventListener("click", () => drawCurve(analysis, panel, button.dataset.curveMeasure));
    }
  }
}

main();
