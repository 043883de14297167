// Grouped interval charts in plain SVG for the experimenter's pages (no library, no CDN).
//
// One chart shows, for each category (a phase or a comparison), one mark per series
// (group): a bar from zero to the centre (mode "bar") or a dot at the centre (mode
// "point"), with a whisker from `low` to `high`. Every mark is focusable and shows its
// details in a tooltip on hover or keyboard focus.

const SVG_NS = "http://www.w3.org/2000/svg";
const MARGIN = { top: 22, right: 16, bottom: 46, left: 64 };

function el(name, attrs = {}, parent = null) {
  const node = document.createElementNS(SVG_NS, name);
  for (const [key, value] of Object.entries(attrs)) node.setAttribute(key, String(value));
  if (parent) parent.appendChild(node);
  return node;
}

// About five round tick values covering [lo, hi] (1, 2 or 5 times a power of ten apart).
function linearTicks(lo, hi) {
  const span = hi - lo || Math.abs(hi) || 1;
  const raw = span / 5;
  const power = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * power).find((s) => s >= raw);
  const ticks = [];
  for (let t = Math.ceil(lo / step) * step; t <= hi + step * 1e-9; t += step) {
    ticks.push(Math.abs(t) < step * 1e-9 ? 0 : t);
  }
  return ticks;
}

function formatTick(value) {
  if (value === 0) return "0";
  const magnitude = Math.abs(value);
  if (magnitude >= 1e4 || magnitude < 1e-3) return value.toExponential(0);
  return String(Number(value.toPrecision(3)));
}

function makeScale(spec, marks, height) {
  const values = marks.flatMap((m) => [m.low, m.high, m.center]).filter(Number.isFinite);
  const top = MARGIN.top;
  const bottom = height - MARGIN.bottom;
  if (spec.scale === "log") {
    const positive = values.filter((v) => v > 0);
    const lo = 10 ** Math.floor(Math.log10(Math.min(...positive)));
    const hi = 10 ** Math.ceil(Math.log10(Math.max(...positive)));
    const span = Math.log10(hi) - Math.log10(lo) || 1;
    const y = (v) => bottom - ((Math.log10(Math.max(v, lo)) - Math.log10(lo)) / span) * (bottom - top);
    const ticks = [];
    for (let p = Math.log10(lo); p <= Math.log10(hi); p += 1) ticks.push(10 ** p);
    return { y, ticks, base: lo };
  }
  let lo = Math.min(...values, spec.mode === "bar" ? 0 : Infinity);
  let hi = Math.max(...values, spec.mode === "bar" ? 0 : -Infinity);
  if (spec.domain) [lo, hi] = [Math.min(lo, spec.domain[0]), Math.max(hi, spec.domain[1])];
  const pad = (hi - lo || 1) * 0.08;
  const ticks = linearTicks(lo - (lo < 0 ? pad : 0), hi + pad);
  const dLo = Math.min(ticks[0], lo);
  const dHi = Math.max(ticks[ticks.length - 1], hi);
  const y = (v) => bottom - ((v - dLo) / (dHi - dLo || 1)) * (bottom - top);
  return { y, ticks, base: 0 };
}

function tooltipFor(container) {
  let tip = document.querySelector(".tooltip");
  if (!tip) {
    tip = document.createElement("div");
    tip.className = "tooltip";
    tip.hidden = true;
    tip.setAttribute("role", "status");
    document.body.appendChild(tip);
  }
  return tip;
}

function showTip(tip, text, x, y) {
  tip.textContent = text;
  tip.hidden = false;
  const rect = tip.getBoundingClientRect();
  tip.style.left = `${Math.min(x + 12, window.innerWidth - rect.width - 8)}px`;
  tip.style.top = `${Math.max(y - rect.height - 12, 8)}px`;
}

// Labels of a row too close to be read apart: keep every k-th, the smallest k at which no
// two kept ones overlap (each mark's tooltip and accessible name still name its category).
function thinOut(labels) {
  const boxes = labels.map((label) => label.getBBox());
  const GAP = 4;
  for (let k = 1; k < labels.length; k += 1) {
    const kept = boxes.filter((_, i) => i % k === 0);
    if (kept.every((box, i) => i === 0 || kept[i - 1].x + kept[i - 1].width + GAP <= box.x)) {
      labels.forEach((label, i) => { if (i % k) label.remove(); });
      return;
    }
  }
  labels.forEach((label, i) => { if (i) label.remove(); });
}

/**
 * Draw a grouped interval chart into `svg` (an <svg> element), replacing its content.
 *
 * spec = {
 *   categories: ["P1", ...],
 *   series: [{ key: "target", label: "target" }, ...],
 *   values: { target: [{ center, low, high, detail } | null, ...], ... },
 *   mode: "bar" | "point", scale: "linear" | "log", yLabel: "...",
 *   annotations: ["**", "", ...]   (optional, one per category, drawn above it)
 *   tickLabels: ["1", "2", ...]     (optional, one per category: the axis's text in its place)
 *   spans: [{ first, last, label }] (optional: a second row, each label under categories
 *                                    first..last, bracketed when they are several)
 *   emptyText: "..."                (optional: what it says with nothing to draw)
 *   width, height: the drawing's size in px before scaling to the page (default 640 x 300)
 * }
 */
export function drawIntervalChart(svg, spec) {
  const width = spec.width || 640;
  const height = spec.height || 300;
  svg.replaceChildren();
  svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
  svg.setAttribute("class", "chart");
  const marks = [];
  spec.series.forEach((series, s) => {
    (spec.values[series.key] || []).forEach((value, c) => {
      if (value && Number.isFinite(value.center)) marks.push({ ...value, s, c, series });
    });
  });
  if (marks.length === 0) {
    const text = el("text", { x: width / 2, y: height / 2, "text-anchor": "middle", class: "empty" }, svg);
    text.textContent = spec.emptyText || "No submissions yet";
    return;
  }
  const { y, ticks, base } = makeScale(spec, marks, height);
  const plotLeft = MARGIN.left;
  const plotRight = width - MARGIN.right;
  const band = (plotRight - plotLeft) / spec.categories.length;
  const slot = (band * 0.7) / spec.series.length;
  const xOf = (c, s) => plotLeft + band * c + band * 0.15 + slot * (s + 0.5);

  for (const tick of ticks) {
    el("line", { x1: plotLeft, x2: plotRight, y1: y(tick), y2: y(tick), class: tick === 0 && spec.scale !== "log" ? "zero" : "gridline" }, svg);
    const label = el("text", { x: plotLeft - 8, y: y(tick) + 4, "text-anchor": "end" }, svg);
    label.textContent = formatTick(tick);
  }
  el("line", { x1: plotLeft, x2: plotLeft, y1: MARGIN.top, y2: height - MARGIN.bottom, class: "axis" }, svg);
  const yLabel = el("text", { x: 14, y: (MARGIN.top + height - MARGIN.bottom) / 2, "text-anchor": "middle",
    transform: `rotate(-90 14 ${(MARGIN.top + height - MARGIN.bottom) / 2})` }, svg);
  yLabel.textContent = spec.yLabel || "";

  const tickLabels = (spec.tickLabels || spec.categories).map((text, c) => {
    const label = el("text", { x: plotLeft + band * (c + 0.5), y: height - MARGIN.bottom + 20, "text-anchor": "middle", class: "category" }, svg);
    label.textContent = text;
    return label;
  });
  thinOut(tickLabels);
  const spanLabels = (spec.spans || []).map((span) => {
    const left = plotLeft + band * span.first + 4;
    const right = plotLeft + band * (span.last + 1) - 4;
    const top = height - MARGIN.bottom + 25;
    if (span.last > span.first) el("path", { d: `M${left},${top}v4H${right}v-4`, class: "span" }, svg);
    const label = el("text", { x: (left + right) / 2, y: height - MARGIN.bottom + 40, "text-anchor": "middle", class: "category-span" }, svg);
    label.textContent = span.label;
    return label;
  });
  thinOut(spanLabels);
  spec.categories.forEach((category, c) => {
    const note = spec.annotations && spec.annotations[c];
    if (note) {
      const top = Math.min(...marks.filter((m) => m.c === c).map((m) => y(Math.max(m.high, m.center))));
      const stars = el("text", { x: plotLeft + band * (c + 0.5), y: Math.max(top - 6, MARGIN.top - 4), "text-anchor": "middle", class: "stars" }, svg);
      stars.textContent = note;
    }
  });

  const tip = tooltipFor(svg);
  for (const mark of marks) {
    const x = xOf(mark.c, mark.s);
    const group = el("g", { class: `mark series-${mark.series.key}`, tabindex: 0, role: "img",
      "aria-label": `${spec.categories[mark.c]}, ${mark.series.label}: ${mark.detail || mark.center}` }, svg);
    if (spec.mode === "bar") {
      const y0 = y(base);
      const y1 = y(mark.center);
      el("rect", { x: x - slot * 0.4, width: slot * 0.8, y: Math.min(y0, y1), height: Math.max(Math.abs(y1 - y0), 1), class: "bar" }, group);
    }
    if (Number.isFinite(mark.low) && Number.isFinite(mark.high)) {
      const cap = slot * 0.18;
      const path = `M${x},${y(mark.low)}V${y(mark.high)}M${x - cap},${y(mark.low)}H${x + cap}M${x - cap},${y(mark.high)}H${x + cap}`;
      el("path", { d: path, class: "whisker", fill: "none" }, group);
    }
    if (spec.mode !== "bar") el("circle", { cx: x, cy: y(mark.center), r: 5, class: "marker" }, group);
    const text = `${spec.categories[mark.c]} · ${mark.series.label}\n${mark.detail || ""}`;
    group.addEventListener("mousemove", (event) => showTip(tip, text, event.clientX, event.clientY));
    group.addEventListener("mouseleave", () => { tip.hidden = true; });
    group.addEventListener("focus", () => {
      const box = group.getBoundingClientRect();
      showTip(tip, text, box.right, box.top);
    });
    group.addEventListener("blur", () => { tip.hidden = true; });
  }
}

export function formatNumber(value, digits = 3) {
  if (value === null || value === undefined || !Number.isFinite(value)) return "–";
  const magnitude = Math.abs(value);
  if (magnitude !== 0 && (magnitude >= 1e5 || magnitude < 1e-3)) return value.toExponential(2);
  return value.toFixed(digits);
}

// Dash patterns of the series' lines, so that the groups differ without their colours too.
const DASHES = ["", "7 4", "2 3", "9 3 2 3"];

/**
 * Draw a learning curve into `svg`, replacing its content: per series (group) a line through
 * its value at each trial, a band from `low` to `high` around it, and a focusable point per
 * trial with its details. A trial without a value (null) breaks the series' line and band.
 *
 * spec = {
 *   trials: [1, 2, ...],
 *   series: [{ key: "target", label: "target" }, ...],
 *   values: { target: [{ center, low, high, detail } | null, ...], ... },   (one per trial)
 *   yLabel: "...", xLabel: "trial", emptyText: "...",
 *   width, height: as for drawIntervalChart
 * }
 */
export function drawCurveChart(svg, spec) {
  const width = spec.width || 640;
  const height = spec.height || 300;
  svg.replaceChildren();
  svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
  svg.classList.add("chart");
  const marks = [];
  spec.series.forEach((series, s) => {
    (spec.values[series.key] || []).forEach((value, c) => {
      if (value && Number.isFinite(value.center)) marks.push({ ...value, s, c, series });
    });
  });
  if (marks.length === 0) {
    const text = el("text", { x: width / 2, y: height / 2, "text-anchor": "middle", class: "empty" }, svg);
    text.textContent = spec.emptyText || "No submissions yet";
    return;
  }
  const { y, ticks } = makeScale({ mode: "point", scale: "linear" }, marks, height);
  const plotLeft = MARGIN.left;
  const plotRight = width - MARGIN.right;
  const band = (plotRight - plotLeft) / spec.trials.length;
  const xOf = (c) => plotLeft + band * (c + 0.5);

  for (const tick of ticks) {
    el("line", { x1: plotLeft, x2: plotRight, y1: y(tick), y2: y(tick), class: tick === 0 ? "zero" : "gridline" }, svg);
    const label = el("text", { x: plotLeft - 8, y: y(tick) + 4, "text-anchor": "end" }, svg);
    label.textContent = formatTick(tick);
  }
  el("line", { x1: plotLeft, x2: plotLeft, y1: MARGIN.top, y2: height - MARGIN.bottom, class: "axis" }, svg);
  const middle = (MARGIN.top + height - MARGIN.bottom) / 2;
  const yLabel = el("text", { x: 14, y: middle, "text-anchor": "middle", transform: `rotate(-90 14 ${middle})` }, svg);
  yLabel.textContent = spec.yLabel || "";
  spec.trials.forEach((trial, c) => {
    const label = el("text", { x: xOf(c), y: height - MARGIN.bottom + 18, "text-anchor": "middle" }, svg);
    label.textContent = String(trial);
  });
  const xLabel = el("text", { x: (plotLeft + plotRight) / 2, y: height - 8, "text-anchor": "middle" }, svg);
  xLabel.textContent = spec.xLabel || "trial";

  // Bands first, then lines, then the points on top, so that every point can be reached.
  spec.series.forEach((series, s) => {
    for (const run of runsOf(marks.filter((m) => m.s === s))) {
      const upper = run.map((m) => `${xOf(m.c)},${y(m.high)}`);
      const lower = run.map((m) => `${xOf(m.c)},${y(m.low)}`).reverse();
      el("polygon", { points: [...upper, ...lower].join(" "), class: `curve-band series-${series.key}` }, svg);
    }
  });
  spec.series.forEach((series, s) => {
    for (const run of runsOf(marks.filter((m) => m.s === s))) {
      el("polyline", { points: run.map((m) => `${xOf(m.c)},${y(m.center)}`).join(" "),
        class: `curve-line series-${series.key}`, "stroke-dasharray": DASHES[s % DASHES.length] }, svg);
    }
  });
  const tip = tooltipFor(svg);
  for (const mark of marks) {
    const name = `trial ${spec.trials[mark.c]}, ${mark.series.label}`;
    const group = el("g", { class: `mark series-${mark.series.key}`, tabindex: 0, role: "img",
      "aria-label": `${name}: ${mark.detail || mark.center}` }, svg);
    el("circle", { cx: xOf(mark.c), cy: y(mark.center), r: 5, class: "marker" }, group);
    const text = `${name}\n${mark.detail || ""}`;
    group.addEventListener("mousemove", (event) => showTip(tip, text, event.clientX, event.clientY));
    group.addEventListener("mouseleave", () => { tip.hidden = true; });
    group.addEventListener("focus", () => {
      const box = group.getBoundingClientRect();
      showTip(tip, text, box.right, box.top);
    });
    group.addEventListener("blur", () => { tip.hidden = true; });
  }
}

// A series' marks split where a trial has no value: each run is drawn as one line.
function runsOf(marks) {
  const runs = [];
  for (const mark of marks) {
    const run = runs[runs.length - 1];
    if (run && run[run.length - 1].c === mark.c - 1) run.push(mark);
    else runs.push([mark]);
  }
  return runs;
}
