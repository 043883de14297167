// What an actions trial needs of its robot (SPEC 7): the inputs of one action, its drawing
// at a given state, with a second action beside it where a feedback shows one, and an
// action in words. The
// pendulum's torque u is a range input and a curved arrow around the bob; the arm's force
// F = (fx, fy) is two number inputs and an arrow from the hand whose tip can be dragged
// (pointer events: mouse, pen and touch alike). Either way the inputs hold the value: a
// drag sets them, rounded to their step and held within the bound, so what is saved is
// what they show.

import { drawCurvedArrow, drawArrow } from "./canvas.js";
import { formatNumber, t } from "./messages.js";
import { drawPendulum, drawScene, drawVelocityArrow, fitPendulum } from "./pendulum.js";
import { describePoint } from "./viapoints.js";
import {
  armBody,
  drawArm,
  drawAxisLabels,
  drawVelocity,
  drawWorkspace,
  fitWorkspace,
  inverseKinematics,
} from "./arm.js";
import { describeArmPoint } from "./arm-viapoints.js";

// The participant's action in orange, an action shown beside it in green, the state's
// velocity in slate grey: each at least 3:1 on white (WCAG 1.4.11), and named in the legend.
export const ACTION_COLOUR = "#c9420e";
export const BESIDE_COLOUR = "#15803d";
const VELOCITY_COLOUR = "#64748b";
// The pendulum's torque at the bound turns its arrow through 100 degrees.
const TORQUE_SWEEP_AT_BOUND = (100 / 180) * Math.PI;
// The arm's force at the bound is drawn 0.6 m long.
const FORCE_METRES_AT_BOUND = 0.6;
// Rounding a product of steps leaves float noise (0.1 * 3 = 0.30000000000000004).
const DECIMALS = 6;

function onStep(value, step) {
  return Number((Math.round(value / step) * step).toFixed(DECIMALS));
}

// --- the pendulum ---------------------------------------------------------------------------

function torqueDirection(u) {
  if (u > 0) return t("direction.anticlockwise");
  if (u < 0) return t("direction.clockwise");
  return t("torque.none");
}

function describeTorque(u) {
  return t("torque.description", { torque: formatNumber(Math.abs(u), 1), direction: torqueDirection(u) });
}

// The torque arrow of `u` around the pivot, at `gap` pixels outside the bob's circle,
// starting at the bob: anticlockwise for u > 0, as the angle q grows.
function drawTorque(geometry, q, u, bound, gap, colour) {
  if (u === 0) return;
  const { context, pivotX, pivotY, length, bobRadius } = geometry;
  // The bob sits at canvas angle pi/2 - q (y grows downwards); q growing turns it the
  // other way round the canvas's angles.
  const from = Math.PI / 2 - q;
  const sweep = -Math.sign(u) * TORQUE_SWEEP_AT_BOUND * Math.min(1, Math.abs(u) / bound);
  drawCurvedArrow(context, { x: pivotX, y: pivotY }, length + bobRadius + gap, from, sweep, colour);
}

class PendulumActions {
  constructor(form, { bound, vMax }) {
    this.bound = bound;
    this.vMax = vMax;
    this.input = form.querySelector('[data-action="u"]');
    this.readout = form.querySelector(`output[for="${this.input.id}"]`);
    this.input.addEventListener("input", () => this.showValue());
  }

  get inputs() {
    return [this.input];
  }

  value() {
    return Number(this.input.value);
  }

  set(action) {
    this.input.value = String(action ?? 0);
    this.showValue();
  }

  // Calls `listener(coordinate)` whenever the participant changes the action.
  onInput(listener) {
    this.input.addEventListener("input", () => listener("u"));
  }

  showValue() {
    const u = this.value();
    this.readout.textContent = t("unit.torque", { torque: formatNumber(u, 1) });
    this.input.setAttribute("aria-valuetext", describeTorque(u));
  }

  describeState(state) {
    return describePoint(state);
  }

  describeAction(action) {
    return describeTorque(action);
  }

  draw(canvas, state, action, beside) {
    const geometry = fitPendulum(canvas);
    drawScene(geometry);
    drawPendulum(geometry, state.q);
    drawVelocityArrow(geometry, state.q, state.qd, this.vMax, VELOCITY_COLOUR);
    drawTorque(geometry, state.q, action, this.bound, 8, ACTION_COLOUR);
    if (beside !== null) drawTorque(geometry, state.q, beside, this.bound, 22, BESIDE_COLOUR);
  }

  // The pendulum's torque is set on its slider only.
  enableDrag() {}
}

// --- the arm --------------------------------------------------------------------------------

class ArmActions {
  constructor(form, { bound, body }) {
    this.bound = bound;
    this.body = body;
    this.fx = form.querySelector('[data-action="fx"]');
    this.fy = form.querySelector('[data-action="fy"]');
    this.step = Number(this.fx.step);
    this.readout = form.querySelector("#action-force-readout");
    this.listeners = [];
    for (const [input, other] of [
      [this.fx, this.fy],
      [this.fy, this.fx],
    ]) {
      input.addEventListener("input", () => {
        this.holdWithinBound(input, other);
        this.showValue();
        this.notify(input.dataset.action);
      });
    }
    this.locked = false;
  }

  get inputs() {
    return [this.fx, this.fy];
  }

  value() {
    return { fx: Number(this.fx.value) || 0, fy: Number(this.fy.value) || 0 };
  }

  set(action) {
    this.fx.value = String(action?.fx ?? 0);
    this.fy.value = String(action?.fy ?? 0);
    this.showValue();
  }

  onInput(listener) {
    this.listeners.push(listener);
  }

  notify(coordinate) {
    for (const listener of this.listeners) listener(coordinate);
  }

  // A component typed or stepped past |F| <= bound comes back to the largest on its step
  // that the other component leaves room for.
  holdWithinBound(input, other) {
    const value = Number(input.value) || 0;
    const otherValue = Number(other.value) || 0;
    if (Math.hypot(value, otherValue) <= this.bound) return;
    const room = Math.sqrt(Math.max(0, this.bound ** 2 - otherValue ** 2));
    const held = Number((Math.floor(room / this.step + 1e-9) * this.step).toFixed(DECIMALS));
    input.value = String(Math.sign(value) * held);
  }

  // Sets the force to (fx, fy) on the inputs' step, scaled back onto the bound if beyond.
  setForce(fx, fy) {
    const norm = Math.hypot(fx, fy);
    const scale = norm > this.bound ? this.bound / norm : 1;
    let x = onStep(fx * scale, this.step);
    let y = onStep(fy * scale, this.step);
    // Rounding up may step just past the bound: take the step towards zero there.
    if (Math.hypot(x, y) > this.bound) {
      x = Number((Math.trunc((fx * scale) / this.step) * this.step).toFixed(DECIMALS));
      y = Number((Math.trunc((fy * scale) / this.step) * this.step).toFixed(DECIMALS));
    }
    this.fx.value = String(x);
    this.fy.value = String(y);
    this.showValue();
  }

  showValue() {
    const force = this.value();
    this.readout.textContent = this.describeAction(force);
  }

  describeState(state) {
    return describeArmPoint(state);
  }

  describeAction(action) {
    return t("force.description", {
      force: formatNumber(Math.hypot(action.fx, action.fy), 1),
      fx: formatNumber(action.fx, 1),
      fy: formatNumber(action.fy, 1),
    });
  }

  forceTip(geometry, state, force) {
    const metres = FORCE_METRES_AT_BOUND / this.bound;
    return geometry.toCanvas(state.px + force.fx * metres, state.py + force.fy * metres);
  }

  draw(canvas, state, action, beside) {
    const geometry = fitWorkspace(canvas, this.body);
    drawWorkspace(geometry, this.body);
    const pose = inverseKinematics(this.body, state.px, state.py);
    drawArm(geometry, this.body, pose.q1, pose.q2);
    drawVelocity(geometry, state.px, state.py, state.pxd, state.pyd, VELOCITY_COLOUR);
    const hand = geometry.toCanvas(state.px, state.py);
    if (beside !== null) {
      drawArrow(geometry.context, hand, this.forceTip(geometry, state, beside), BESIDE_COLOUR);
    }
    drawArrow(geometry.context, hand, this.forceTip(geometry, state, action), ACTION_COLOUR);
    if (!this.locked) {
      // The tip's handle: a ring to grab, as the via points' drawing has.
      const tip = this.forceTip(geometry, state, action);
      const ctx = geometry.context;
      ctx.save();
      ctx.strokeStyle = ACTION_COLOUR;
      ctx.setLineDash([3, 3]);
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      ctx.arc(tip.x, tip.y, geometry.handleRadius, 0, 2 * Math.PI);
      ctx.stroke();
      ctx.restore();
    }
    drawAxisLabels(geometry);
  }

  // Pressing on the drawing puts the force's tip there, and dragging moves it; `state()`
  // is the given state shown, `changed(coordinate)` is called after each move.
  enableDrag(canvas, state, changed) {
    canvas.style.touchAction = "none";
    let dragging = false;
    const moveTo = (event) => {
      const geometry = fitWorkspace(canvas, this.body);
      const box = canvas.getBoundingClientRect();
      const world = geometry.toWorld(event.clientX - box.left, event.clientY - box.top);
      const shown = state();
      const perMetre = this.bound / FORCE_METRES_AT_BOUND;
      this.setForce((world.x - shown.px) * perMetre, (world.y - shown.py) * perMetre);
      changed("drag");
    };
    canvas.addEventListener("pointerdown", (event) => {
      if (this.locked) return;
      dragging = true;
      canvas.setPointerCapture(event.pointerId);
      moveTo(event);
    });
    canvas.addEventListener("pointermove", (event) => {
      if (dragging && !this.locked) moveTo(event);
    });
    const stop = () => {
      dragging = false;
    };
    canvas.addEventListener("pointerup", stop);
    canvas.addEventListener("pointercancel", stop);
  }
}

// The actions view of the page's robot (data-robot, the pendulum when absent).
export function actionView(element, form, { bound }) {
  const robot = element.dataset.robot ?? "pendulum";
  if (robot === "pendulum") {
    return new PendulumActions(form, { bound, vMax: Number(element.dataset.vMax) });
  }
  if (robot === "arm") {
    const body = armBody(JSON.parse(document.getElementById("robot").textContent));
    return new ArmActions(form, { bound, body });
  }
  throw new Error(`this page cannot set the actions of the robot "${robot}"`);
}
