// Drawing the pendulum on a canvas: one pose with a velocity arrow, and the playback of a
// rollout sent by the server. The angle q is measured from hanging straight down, positive
// to the right (anticlockwise), so the bob sits at pivot + L (sin q, cos q) in canvas
// coordinates (y grows downwards) and moves along L (cos q, -sin q) qd.

import { drawArrow, drawPath, fitCanvas, loadAndPlay, Playback } from "./canvas.js";
import { formatNumber, t } from "./messages.js";

const ROD_COLOUR = "#334155";
const GUIDE_COLOUR = "#cbd5e1";

// The canvas sized to its box, and the pendulum's geometry in CSS pixels: the pivot at the
// centre, the rod 0.36 of the shorter side.
export function fitPendulum(canvas) {
  const base = fitCanvas(canvas);
  const side = Math.min(base.width, base.height);
  return {
    ...base,
    pivotX: base.width / 2,
    pivotY: base.height / 2,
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
  drawArrow(ctx, start, { x: start.x + ux * arrowLength, y: start.y + uy * arrowLength }, colour);
}

// Plays a rollout {times, q, qd} in real time on `canvas`, leaving the bob's path behind.
export function pendulumPlayer(canvas, trajectory, { vMax, onFrame = () => {} }) {
  const { q, qd } = trajectory;
  return new Playback(
    trajectory,
    (i) => {
      const geometry = fitPendulum(canvas);
      drawScene(geometry);
      drawPath(geometry.context, q.slice(0, i + 1).map((angle) => bobPosition(geometry, angle)));
      drawPendulum(geometry, q[i]);
      drawVelocityArrow(geometry, q[i], qd[i], vMax);
    },
    { onFrame },
  );
}

// Loads the skill's movement from the server and plays it on `canvas`; `replayButton`
// starts it again. Resolves once the movement is on screen.
export function playMovement(canvas, replayButton, { skill, vMax, onFrame = () => {} }) {
  return loadAndPlay(skill, replayButton, (trajectory) =>
    pendulumPlayer(canvas, trajectory, { vMax, onFrame }),
  );
}

// The path of the bob through the angles `q`, along its circle: from one frame to the
// next it turns the way q went, all the way round where q went a full turn or more. (A
// straight line between the frames of a fast spin would cut across the circle.)
function drawArcPath(geometry, q, colour) {
  if (q.length < 2) return;
  const { context: ctx, pivotX, pivotY, length } = geometry;
  // The bob's canvas angle is pi/2 - q: a growing q turns it anticlockwise on screen.
  const angle = (value) => Math.PI / 2 - value;
  ctx.save();
  ctx.strokeStyle = colour;
  ctx.lineWidth = 3;
  ctx.lineJoin = "round";
  ctx.beginPath();
  const start = bobPosition(geometry, q[0]);
  ctx.moveTo(start.x, start.y);
  for (let k = 1; k < q.length; k += 1) {
    ctx.arc(pivotX, pivotY, length, angle(q[k - 1]), angle(q[k]), q[k] > q[k - 1]);
  }
  ctx.stroke();
  ctx.restore();
}

// Plays two rollouts of one time grid over each other on `canvas`: `first` (a replay's
// own movement) drawn in `colours.first` on top of `second` (the target) in
// `colours.second`, each leaving its own path along the bob's circle.
export function pendulumPairPlayer(canvas, first, second, { vMax, colours, onFrame = () => {} }) {
  return new Playback(
    first,
    (i) => {
      const geometry = fitPendulum(canvas);
      drawScene(geometry);
      for (const [movement, colour] of [
        [second, colours.second],
        [first, colours.first],
      ]) {
        drawArcPath(geometry, movement.q.slice(0, i + 1), colours.trail(colour));
        drawPendulum(geometry, movement.q[i], colour);
        drawVelocityArrow(geometry, movement.q[i], movement.qd[i], vMax, colour);
      }
    },
    { onFrame },
  );
}
