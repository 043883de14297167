// Drawing the pendulum on a canvas: one pose with a velocity arrow, and the playback of a
// rollout sent by the server. The angle q is measured from hanging straight down, positive
// to the right (anticlockwise), so the bob sits at pivot + L (sin q, cos q) in canvas
// coordinates (y grows downwards) and moves along L (cos q, -sin q) qd.

import { apiRequest, showStatus, trajectoryUrl, untilAnswered } from "./api.js";
import { formatNumber, t } from "./messages.js";

const ROD_COLOUR = "#334155";
const GUIDE_COLOUR = "#cbd5e1";

// Sizes the canvas's backing store to its displayed size, so lines stay sharp on any
// screen, and returns the geometry of the drawing in CSS pixels.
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
  const side = Math.min(width, height);
  return {
    context,
    width,
    height,
    pivotX: width / 2,
    pivotY: height / 2,
    length: 0.36 * side,
    bobRadius: Math.max(9, 0.05 * side),
  };
}

function bobPosition(geometry, q) {
  return {
    x: geometry.pivotX + geometry.length * Math.sin(q),
    y: geometry.pivotY + geometry.length * Math.cos(q),
  };
}

// The empty scene: the circle the bob can travel on, the rest position and the pivot.
export function drawScene(geometry) {
  const { context: ctx, width, height, pivotX, pivotY, length, bobRadius } = geometry;
  ctx.clearRect(0, 0, width, height);
  ctx.fillStyle = "#ffffff";
  ctx.fillRect(0, 0, width, height);

  ctx.save();
  ctx.strokeStyle = GUIDE_COLOUR;
  ctx.lineWidth = 1.5;
  ctx.setLineDash([5, 6]);
  ctx.beginPath();
  ctx.arc(pivotX, pivotY, length, 0, 2 * Math.PI);
  ctx.stroke();
  ctx.beginPath();
  ctx.moveTo(pivotX, pivotY);
  ctx.lineTo(pivotX, pivotY + length + bobRadius);
  ctx.stroke();
  ctx.restore();

  ctx.fillStyle = "#64748b";
  ctx.font = "12px system-ui, sans-serif";
  ctx.textAlign = "center";
  ctx.textBaseline = "middle";
  // Outside the bob's reach, so that a pose never hides a label.
  const labelRadius = length + bobRadius + 8;
  const degrees = (angle) => t("unit.degrees", { angle: formatNumber(angle) });
  ctx.fillText(degrees(0), pivotX, pivotY + labelRadius + 4);
  ctx.fillText(degrees(180), pivotX, pivotY - labelRadius - 4);
  ctx.textAlign = "left";
  ctx.fillText(degrees(90), pivotX + labelRadius, pivotY);
  ctx.textAlign = "right";
  ctx.fillText(degrees(-90), pivotX - labelRadius, pivotY);
}

// The rod and the bob at angle q; `label` is written on the bob.
export function drawPendulum(geometry, q, colour = ROD_COLOUR, label = "") {
  const { context: ctx, pivotX, pivotY, bobRadius } = geometry;
  const bob = bobPosition(geometry, q);
  ctx.save();
  ctx.strokeStyle = colour;
  ctx.lineWidth = 4;
  ctx.lineCap = "round";
  ctx.beginPath();
  ctx.moveTo(pivotX, pivotY);
  ctx.lineTo(bob.x, bob.y);
  ctx.stroke();

  ctx.fillStyle = colour;
  ctx.beginPath();
  ctx.arc(bob.x, bob.y, bobRadius, 0, 2 * Math.PI);
  ctx.fill();
  if (label) {
    ctx.fillStyle = "#ffffff";
    ctx.font = `bold ${Math.round(bobRadius * 1.1)}px system-ui, sans-serif`;
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    ctx.fillText(label, bob.x, bob.y + 1);
  }

  ctx.fillStyle = ROD_COLOUR;
  ctx.beginPath();
  ctx.arc(pivotX, pivotY, 5, 0, 2 * Math.PI);
  ctx.fill();
  ctx.restore();
}

// An arrow from the bob along its motion; its length is |qd| / vMax of the longest arrow.
export function drawVelocityArrow(geometry, q, qd, vMax, colour = ROD_COLOUR) {
  if (qd === 0) return;
  const { context: ctx, length, bobRadius } = geometry;
  const bob = bobPosition(geometry, q);
  const direction = Math.sign(qd);
  const ux = Math.cos(q) * direction;
  const uy = -Math.sin(q) * direction;
  const start = { x: bob.x + ux * bobRadius, y: bob.y + uy * bobRadius };
  const arrowLength = 0.75 * length * Math.min(1, Math.abs(qd) / vMax);
  const tip = { x: start.x + ux * arrowLength, y: start.y + uy * arrowLength };
  const head = Math.min(12, 4 + arrowLength / 3);

  ctx.save();
  ctx.strokeStyle = colour;
  ctx.fillStyle = colour;
  ctx.lineWidth = 3;
  ctx.lineCap = "round";
  ctx.beginPath();
  ctx.moveTo(start.x, start.y);
  ctx.lineTo(tip.x - ux * head * 0.6, tip.y - uy * head * 0.6);
  ctx.stroke();
  ctx.beginPath();
  ctx.moveTo(tip.x, tip.y);
  ctx.lineTo(tip.x - ux * head - uy * head * 0.55, tip.y - uy * head + ux * head * 0.55);
  ctx.lineTo(tip.x - ux * head + uy * head * 0.55, tip.y - uy * head - ux * head * 0.55);
  ctx.closePath();
  ctx.fill();
  ctx.restore();
}

// The faint path of the bob through the given angles (the motion so far in a playback).
function drawTrail(geometry, angles) {
  if (angles.length < 2) return;
  const { context: ctx } = geometry;
  ctx.save();
  ctx.strokeStyle = "rgb(31 95 139 / 35%)";
  ctx.lineWidth = 3;
  ctx.lineJoin = "round";
  ctx.beginPath();
  angles.forEach((q, i) => {
    const p = bobPosition(geometry, q);
    if (i === 0) ctx.moveTo(p.x, p.y);
    else ctx.lineTo(p.x, p.y);
  });
  ctx.stroke();
  ctx.restore();
}

// Plays a rollout {times, q, qd} in real time; `play()` starts it again from the beginning.
export class TrajectoryPlayer {
  constructor(canvas, trajectory, { vMax, onFrame = () => {} }) {
    this.canvas = canvas;
    this.trajectory = trajectory;
    this.vMax = vMax;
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
    const { times, q, qd } = this.trajectory;
    const geometry = fitCanvas(this.canvas);
    drawScene(geometry);
    drawTrail(geometry, q.slice(0, this.frame + 1));
    drawPendulum(geometry, q[this.frame]);
    drawVelocityArrow(geometry, q[this.frame], qd[this.frame], this.vMax);
    this.onFrame(times[this.frame]);
  }
}

// Loads the skill's movement from the server and plays it on `canvas`; `replayButton`
// starts it again. Resolves once the movement is on screen.
export function playMovement(canvas, replayButton, { skill, vMax, onFrame = () => {} }) {
  replayButton.disabled = true;
  return untilAnswered(
    () => apiRequest("GET", trajectoryUrl(skill)),
    t("action.load_movement"),
  ).then(
    (trajectory) => {
      const player = new TrajectoryPlayer(canvas, trajectory, { vMax, onFrame });
      replayButton.addEventListener("click", () => player.play());
      replayButton.disabled = false;
      player.play();
    },
    (error) => {
      showStatus(error.message);
      throw error;
    },
  );
}
