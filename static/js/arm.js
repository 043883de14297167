// Drawing the planar two-link arm on a canvas, as the lab's simulator shows it: the square
// workspace [0, 2] x [0, 2] m on a grid of 0.2 m, the base at the origin, two links with
// their joints and the end-effector; and the playback of a rollout sent by the server.
// World coordinates are metres with y upwards; the canvas's y grows downwards. The joint
// angles of a pose come from the rollout (q1, q2) or, for a via point, from the inverse
// kinematics on the elbow branch q2 in [0, pi] that the server uses too.

import { drawArrow, drawPath, fitCanvas, loadAndPlay, Playback } from "./canvas.js";
import { formatNumber, t } from "./messages.js";

const LINK_COLOUR = "#334155";
const GRID_COLOUR = "#e2e8f0";
const GRID_MAJOR_COLOUR = "#cbd5e1";
const FRAME_COLOUR = "#94a3b8";
const OUT_OF_REACH = "rgb(148 163 184 / 18%)";
const LABEL_COLOUR = "#64748b";
// Seconds of motion an arrow shows: its tip is where the end-effector would be after them
// at its velocity (1.5 m/s draws a 0.45 m arrow).
export const ARROW_SECONDS = 0.3;
// The world shown: the workspace with room for every arrow around it, and below the floor
// room for the elbow, which hangs down to the length of the upper link when the hand is
// near the base (the server's elbow branch q2 in [0, pi] puts it there); the elbow is never
// left of the base.
const VIEW_LOW = -0.5;
const VIEW_HIGH = 2.5;
// Below the lowest elbow: room for its joint's circle.
const BELOW_ELBOW = 0.12;

// The arm's body from the page's description of the robot (JSON, from the server).
export function armBody(description) {
  const [l1, l2] = description.link_lengths;
  return { l1, l2, reach: description.max_reach ?? description.reach };
}

// The canvas sized to its box, and the map between metres and CSS pixels: the view fits
// the canvas and is centred in it.
export function fitWorkspace(canvas, body) {
  const base = fitCanvas(canvas);
  const low = Math.min(VIEW_LOW, -body.l1 - BELOW_ELBOW);
  const across = VIEW_HIGH - VIEW_LOW;
  const upwards = VIEW_HIGH - low;
  const scale = Math.min(base.width / across, base.height / upwards);
  const originX = base.width / 2 - scale * (VIEW_LOW + across / 2);
  const originY = base.height / 2 + scale * (low + upwards / 2);
  return {
    context: base.context,
    width: base.width,
    height: base.height,
    scale,
    toCanvas: (x, y) => ({ x: originX + x * scale, y: originY - y * scale }),
    toWorld: (x, y) => ({ x: (x - originX) / scale, y: (originY - y) / scale }),
    handleRadius: Math.max(10, 0.032 * Math.min(base.width, base.height)),
  };
}

// The elbow and end-effector of joint angles (q1, q2).
export function forwardKinematics(body, q1, q2) {
  const elbow = { x: body.l1 * Math.cos(q1), y: body.l1 * Math.sin(q1) };
  return {
    elbow,
    hand: { x: elbow.x + body.l2 * Math.cos(q1 + q2), y: elbow.y + body.l2 * Math.sin(q1 + q2) },
  };
}

// The joint angles that put the end-effector at (px, py), elbow branch q2 in [0, pi].
export function inverseKinematics(body, px, py) {
  const { l1, l2 } = body;
  const cosine = (px * px + py * py - l1 * l1 - l2 * l2) / (2 * l1 * l2);
  const q2 = Math.acos(Math.min(1, Math.max(-1, cosine)));
  const q1 = Math.atan2(py, px) - Math.atan2(l2 * Math.sin(q2), l1 + l2 * Math.cos(q2));
  return { q1, q2 };
}

// The empty scene: the grid, the workspace's frame, the part of it out of the arm's reach
// (shaded) and the reach's edge (dashed); the axes' marks come last (drawAxisLabels).
export function drawWorkspace(geometry, body) {
  const { context: ctx, width, height, toCanvas, scale } = geometry;
  ctx.clearRect(0, 0, width, height);
  ctx.fillStyle = "#ffffff";
  ctx.fillRect(0, 0, width, height);
  const corner = toCanvas(0, 2);
  const origin = toCanvas(0, 0);
  const side = 2 * scale;

  ctx.save();
  ctx.lineWidth = 1;
  for (let k = 0; k <= 10; k += 1) {
    ctx.strokeStyle = k % 5 === 0 ? GRID_MAJOR_COLOUR : GRID_COLOUR;
    const offset = k * 0.2 * scale;
    ctx.beginPath();
    ctx.moveTo(origin.x + offset, corner.y);
    ctx.lineTo(origin.x + offset, origin.y);
    ctx.moveTo(origin.x, origin.y - offset);
    ctx.lineTo(origin.x + side, origin.y - offset);
    ctx.stroke();
  }

  // Inside the frame but beyond the reach: the square minus the quarter disc.
  const reach = body.reach * scale;
  ctx.fillStyle = OUT_OF_REACH;
  ctx.beginPath();
  ctx.rect(corner.x, corner.y, side, side);
  ctx.moveTo(origin.x, origin.y);
  ctx.arc(origin.x, origin.y, reach, 0, -Math.PI / 2, true);
  ctx.closePath();
  ctx.fill("evenodd");

  ctx.strokeStyle = FRAME_COLOUR;
  ctx.lineWidth = 1.5;
  ctx.strokeRect(corner.x, corner.y, side, side);
  ctx.setLineDash([5, 6]);
  ctx.beginPath();
  ctx.arc(origin.x, origin.y, reach, 0, -Math.PI / 2, true);
  ctx.stroke();
  ctx.restore();
}

// The axes' marks in metres, drawn over the arms (a link hanging below the floor would
// hide them) with a white edge that keeps them legible on a link.
export function drawAxisLabels(geometry) {
  const { context: ctx, toCanvas, scale } = geometry;
  const origin = toCanvas(0, 0);
  ctx.save();
  ctx.fillStyle = LABEL_COLOUR;
  ctx.strokeStyle = "#ffffff";
  ctx.lineWidth = 3;
  ctx.lineJoin = "round";
  ctx.font = "12px system-ui, sans-serif";
  ctx.textBaseline = "top";
  ctx.textAlign = "center";
  const write = (label, x, y) => {
    ctx.strokeText(label, x, y);
    ctx.fillText(label, x, y);
  };
  for (const metres of [0, 1, 2]) {
    write(t("unit.metres", { value: formatNumber(metres) }), origin.x + metres * scale, origin.y + 6);
  }
  ctx.textAlign = "right";
  ctx.textBaseline = "middle";
  for (const metres of [1, 2]) {
    write(t("unit.metres", { value: formatNumber(metres) }), origin.x - 8, origin.y - metres * scale);
  }
  ctx.restore();
}

// The base, both links, the joints and the end-effector at joint angles (q1, q2). A via
// point's pose (`ghost`) is drawn lighter, in its colour, under its handle.
export function drawArm(geometry, body, q1, q2, { colour = LINK_COLOUR, ghost = false } = {}) {
  const { context: ctx, toCanvas } = geometry;
  const { elbow, hand } = forwardKinematics(body, q1, q2);
  const base = toCanvas(0, 0);
  const joint = toCanvas(elbow.x, elbow.y);
  const tip = toCanvas(hand.x, hand.y);
  ctx.save();
  ctx.globalAlpha = ghost ? 0.45 : 1;
  ctx.fillStyle = LINK_COLOUR;
  ctx.fillRect(base.x - 14, base.y, 28, 7);
  ctx.strokeStyle = colour;
  ctx.lineWidth = ghost ? 4 : 8;
  ctx.lineCap = "round";
  ctx.lineJoin = "round";
  ctx.beginPath();
  ctx.moveTo(base.x, base.y);
  ctx.lineTo(joint.x, joint.y);
  ctx.lineTo(tip.x, tip.y);
  ctx.stroke();
  for (const point of [base, joint]) {
    ctx.fillStyle = "#ffffff";
    ctx.strokeStyle = colour;
    ctx.lineWidth = 2.5;
    ctx.beginPath();
    ctx.arc(point.x, point.y, ghost ? 4 : 6, 0, 2 * Math.PI);
    ctx.fill();
    ctx.stroke();
  }
  if (!ghost) {
    ctx.fillStyle = colour;
    ctx.beginPath();
    ctx.arc(tip.x, tip.y, 7, 0, 2 * Math.PI);
    ctx.fill();
  }
  ctx.restore();
}

// An arrow from the end-effector at (px, py) along its velocity (pxd, pyd): it ends where
// the end-effector would be ARROW_SECONDS later.
export function drawVelocity(geometry, px, py, pxd, pyd, colour = LINK_COLOUR, options = {}) {
  const { context: ctx, toCanvas } = geometry;
  const start = toCanvas(px, py);
  const tip = toCanvas(px + ARROW_SECONDS * pxd, py + ARROW_SECONDS * pyd);
  drawArrow(ctx, start, tip, colour, options);
}

// Plays a rollout {times, px, py, pxd, pyd, q1, q2} in real time on `canvas`, leaving the
// end-effector's path behind.
export function armPlayer(canvas, trajectory, body, { onFrame = () => {} }) {
  const { px, py, pxd, pyd, q1, q2 } = trajectory;
  return new Playback(
    trajectory,
    (i) => {
      const geometry = fitWorkspace(canvas, body);
      drawWorkspace(geometry, body);
      drawPath(
        geometry.context,
        px.slice(0, i + 1).map((x, k) => geometry.toCanvas(x, py[k])),
      );
      const pose = q1 ? { q1: q1[i], q2: q2[i] } : inverseKinematics(body, px[i], py[i]);
      drawArm(geometry, body, pose.q1, pose.q2);
      drawVelocity(geometry, px[i], py[i], pxd[i], pyd[i]);
      drawAxisLabels(geometry);
    },
    { onFrame },
  );
}

// Loads the skill's movement from the server and plays it on `canvas`; `replayButton`
// starts it again. Resolves once the movement is on screen.
export function playArmMovement(canvas, replayButton, { skill, body, onFrame = () => {} }) {
  return loadAndPlay(skill, replayButton, (trajectory) =>
    armPlayer(canvas, trajectory, body, { onFrame }),
  );
}

// Plays two rollouts of one time grid over each other on `canvas`: `first` (a replay's
// own movement) drawn in `colours.first` on top of `second` (the target) in
// `colours.second`, each leaving the path of its end-effector.
export function armPairPlayer(canvas, first, second, body, { colours, onFrame = () => {} }) {
  return new Playback(
    first,
    (i) => {
      const geometry = fitWorkspace(canvas, body);
      drawWorkspace(geometry, body);
      for (const [movement, colour] of [
        [second, colours.second],
        [first, colours.first],
      ]) {
        const { px, py, pxd, pyd, q1, q2 } = movement;
        const path = px.slice(0, i + 1).map((x, k) => geometry.toCanvas(x, py[k]));
        drawPath(geometry.context, path, colours.trail(colour));
        const pose = q1 ? { q1: q1[i], q2: q2[i] } : inverseKinematics(body, px[i], py[i]);
        drawArm(geometry, body, pose.q1, pose.q2, { colour });
        drawVelocity(geometry, px[i], py[i], pxd[i], pyd[i], colour);
      }
      drawAxisLabels(geometry);
    },
    { onFrame },
  );
}
