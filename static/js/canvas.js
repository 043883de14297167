// What every robot's drawing shares: a sharp canvas at any pixel ratio, an arrow, a faint
// path, and the playback of a rollout at its true speed. Each robot's module (pendulum.js,
// arm.js) draws its own body and scene with these.

import { apiRequest, showError, trajectoryUrl, untilAnswered } from "./api.js";
import { t } from "./messages.js";

// The trail a playback leaves behind the moving part.
export const TRAIL_COLOUR = "rgb(31 95 139 / 35%)";

// Sizes the canvas's backing store to its displayed size, so lines stay sharp on any
// screen, and returns the context and the size of the drawing in CSS pixels.
export function fitCanvas(canvas) {
  const ratio = window.devicePixelRatio || 1;
  const width = canvas.clientWidth;
  const height = canvas.clientHeight;
  if (canvas.width !== Math.round(width * ratio) || canvas.height !== Math.round(height * ratio)) {
    canvas.width = Math.round(width * ratio);
    canvas.height = Math.round(height * ratio);
  }
  const context = canvas.getContext("2d");
  context.setTransform(ratio, 0, 0, ratio, 0, 0);
  return { context, width, height };
}

// An arrow from `start` to `tip` (canvas pixels) with a head that grows with its length;
// `outline` (a colour) edges it, so that it shows on a shape of its own colour.
export function drawArrow(ctx, start, tip, colour, { outline = null } = {}) {
  const length = Math.hypot(tip.x - start.x, tip.y - start.y);
  if (length < 1) return;
  const ux = (tip.x - start.x) / length;
  const uy = (tip.y - start.y) / length;
  const head = Math.min(12, 4 + length / 3);
  const shaft = () => {
    ctx.beginPath();
    ctx.moveTo(start.x, start.y);
    ctx.lineTo(tip.x - ux * head * 0.6, tip.y - uy * head * 0.6);
  };
  const arrowhead = () => {
    ctx.beginPath();
    ctx.moveTo(tip.x, tip.y);
    ctx.lineTo(tip.x - ux * head - uy * head * 0.55, tip.y - uy * head + ux * head * 0.55);
    ctx.lineTo(tip.x - ux * head + uy * head * 0.55, tip.y - uy * head - ux * head * 0.55);
    ctx.closePath();
  };
  ctx.save();
  ctx.lineCap = "round";
  if (outline !== null) {
    ctx.strokeStyle = outline;
    ctx.lineJoin = "round";
    ctx.lineWidth = 7;
    shaft();
    ctx.stroke();
    ctx.lineWidth = 4;
    arrowhead();
    ctx.stroke();
  }
  ctx.strokeStyle = colour;
  ctx.fillStyle = colour;
  ctx.lineWidth = 3;
  shaft();
  ctx.stroke();
  arrowhead();
  ctx.fill();
  ctx.restore();
}

// An arrow along the circle of `radius` around `centre` (canvas pixels), from canvas angle
// `from` through `sweep` radians (positive: clockwise on screen, as canvas angles grow): a
// torque drawn around the joint it turns.
export function drawCurvedArrow(ctx, centre, radius, from, sweep, colour) {
  if (Math.abs(sweep * radius) < 1) return;
  const to = from + sweep;
  const end = { x: centre.x + radius * Math.cos(to), y: centre.y + radius * Math.sin(to) };
  // The tangent at the end, along the sweep: the head points the way the arc turns.
  const turn = Math.sign(sweep);
  const tangent = { x: -Math.sin(to) * turn, y: Math.cos(to) * turn };
  const head = Math.min(12, Math.abs(sweep * radius) / 2);
  ctx.save();
  ctx.strokeStyle = colour;
  ctx.lineWidth = 3;
  ctx.lineCap = "round";
  ctx.beginPath();
  ctx.arc(centre.x, centre.y, radius, from, to - (turn * head) / radius, sweep < 0);
  ctx.stroke();
  ctx.restore();
  drawArrow(ctx, { x: end.x - tangent.x * head, y: end.y - tangent.y * head }, end, colour);
}

// A faint line through `points` (canvas pixels): the motion so far in a playback.
export function drawPath(ctx, points, colour = TRAIL_COLOUR) {
  if (points.length < 2) return;
  ctx.save();
  ctx.strokeStyle = colour;
  ctx.lineWidth = 3;
  ctx.lineJoin = "round";
  ctx.beginPath();
  points.forEach((p, i) => {
    if (i === 0) ctx.moveTo(p.x, p.y);
    else ctx.lineTo(p.x, p.y);
  });
  ctx.stroke();
  ctx.restore();
}

// Plays a rollout sampled at `trajectory.times` in real time: `drawFrame(i)` draws sample i,
// `play()` starts again from the beginning, a resize redraws the current sample.
export class Playback {
  constructor(trajectory, drawFrame, { onFrame = () => {} } = {}) {
    this.trajectory = trajectory;
    this.drawFrame = drawFrame;
    this.onFrame = onFrame;
    this.frame = 0;
    this.request = null;
    window.addEventListener("resize", () => this.draw());
  }

  get duration() {
    const { times } = this.trajectory;
    return times[times.length - 1];
  }

  play() {
    if (this.request !== null) cancelAnimationFrame(this.request);
    const started = performance.now();
    const { times } = this.trajectory;
    const step = (now) => {
      const elapsed = (now - started) / 1000;
      while (this.frame < times.length - 1 && times[this.frame + 1] <= elapsed) this.frame += 1;
      this.draw();
      this.request = this.frame < times.length - 1 ? requestAnimationFrame(step) : null;
    };
    this.frame = 0;
    this.request = requestAnimationFrame(step);
  }

  draw() {
    this.drawFrame(this.frame);
    this.onFrame(this.trajectory.times[this.frame]);
  }
}

// Loads the skill's movement from the server and plays it with the player `makePlayer`
// builds from it; `replayButton` starts it again. Resolves once the movement is on screen.
export function loadAndPlay(skill, replayButton, makePlayer) {
  replayButton.disabled = true;
  return untilAnswered(
    () => apiRequest("GET", trajectoryUrl(skill)),
    t("action.load_movement"),
    { near: replayButton },
  ).then(
    (trajectory) => {
      const player = makePlayer(trajectory);
      replayButton.addEventListener("click", () => player.play());
      replayButton.disabled = false;
      player.play();
    },
    (error) => {
      showError(error, { what: t("action.load_movement"), near: replayButton });
      throw error;
    },
  );
}
