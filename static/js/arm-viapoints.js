// The arm's via points: a range input per coordinate (px, py in m, pxd, pyd in m/s) as the
// keyboard's way to them, and the drawing of the points, where the end-effector of each is
// dragged to its position and the tip of its arrow to its velocity (pointer events: mouse,
// pen and touch alike). Both lead to the same values: a drag sets the inputs, rounded to
// their steps, so what is saved is what the inputs show. No point can leave the reachable
// workspace |p| <= reach or the inputs' box: a position input pushed beyond is held on the
// reach, with a note beside it, and only while the other coordinate leaves no room: the
// position the participant asked for comes back as soon as it is in reach again.

import { formatNumber, t } from "./messages.js";
import {
  ARROW_SECONDS,
  drawArm,
  drawAxisLabels,
  drawVelocity,
  drawWorkspace,
  fitWorkspace,
  inverseKinematics,
} from "./arm.js";

export const COORDINATES = ["px", "py", "pxd", "pyd"];
const POSITION = ["px", "py"];
// Rounding a product of steps leaves float noise (0.1 * 3 = 0.30000000000000004).
const DECIMALS = 6;

const isPosition = (coordinate) => POSITION.includes(coordinate);

export function describeArmPoint(point) {
  const number = (value) => formatNumber(value, 2);
  return t("arm.point.description", {
    px: number(point.px),
    py: number(point.py),
    pxd: number(point.pxd),
    pyd: number(point.pyd),
  });
}

// `value` on the grid of `input` (its min and step), inside its bounds.
function onGrid(input, value) {
  const min = Number(input.min);
  const max = Number(input.max);
  const step = Number(input.step);
  const snapped = Number((min + Math.round((value - min) / step) * step).toFixed(DECIMALS));
  return Math.min(max, Math.max(min, snapped));
}

// The largest |value| on the grid of `input` with hypot(value, other) <= reach.
function largestWithin(input, other, reach) {
  const step = Number(input.step);
  const room = Math.sqrt(Math.max(0, reach * reach - other * other));
  return Number((Math.floor(room / step + 1e-9) * step).toFixed(DECIMALS));
}

export class ArmViaPointControls {
  // `root` holds one [data-via-point] fieldset per point with an input per coordinate.
  constructor(root, body) {
    this.reach = body.reach;
    this.fieldsets = [...root.querySelectorAll("[data-via-point]")];
    this.inputs = this.fieldsets.map((fieldset) =>
      Object.fromEntries(
        COORDINATES.map((name) => [name, fieldset.querySelector(`[data-coordinate="${name}"]`)]),
      ),
    );
    this.readouts = this.fieldsets.map((fieldset, index) =>
      Object.fromEntries(
        COORDINATES.map((name) => [
          name,
          fieldset.querySelector(`output[for="${this.inputs[index][name].id}"]`),
        ]),
      ),
    );
    // The note beside each position input that says when it is held on the reach.
    this.notes = this.fieldsets.map((fieldset, index) =>
      Object.fromEntries(
        POSITION.map((name) => [
          name,
          fieldset.querySelector(`[data-reach-note="${this.inputs[index][name].id}"]`),
        ]),
      ),
    );
    // The position each point's inputs were last moved to, which a hold keeps in mind.
    this.wanted = this.inputs.map((inputs) =>
      Object.fromEntries(POSITION.map((name) => [name, Number(inputs[name].value)])),
    );
    this.listeners = [];
    this.inputs.forEach((inputs, index) => {
      for (const name of COORDINATES) {
        inputs[name].addEventListener("input", () => {
          if (isPosition(name)) {
            this.wanted[index][name] = Number(inputs[name].value);
            this.holdInReach(index, name);
          }
          this.showValues();
          this.notify(index, name);
        });
      }
    });
    this.showValues();
  }

  points() {
    return this.inputs.map((inputs) =>
      Object.fromEntries(COORDINATES.map((name) => [name, Number(inputs[name].value)])),
    );
  }

  colours() {
    return this.fieldsets.map((fieldset) =>
      getComputedStyle(fieldset).getPropertyValue("--point-colour").trim(),
    );
  }

  // Calls `listener(pointIndex, coordinate)` whenever the participant changes a point.
  onInput(listener) {
    this.listeners.push(listener);
  }

  notify(index, coordinate) {
    for (const listener of this.listeners) listener(index, coordinate);
  }

  // After a position input of point `index` moved: both coordinates take the values asked
  // for when they are in reach together; otherwise the other one comes back as far as the
  // moved one leaves room, and if even its present value leaves none the moved one is held.
  holdInReach(index, moved) {
    const inputs = this.inputs[index];
    const other = moved === "px" ? "py" : "px";
    const wanted = this.wanted[index];
    const value = wanted[moved];
    const shown = Number(inputs[other].value);
    if (Math.hypot(value, wanted[other]) <= this.reach) {
      inputs[other].value = String(wanted[other]);
    } else if (Math.hypot(value, shown) <= this.reach) {
      const room = largestWithin(inputs[other], value, this.reach);
      inputs[other].value = String(onGrid(inputs[other], Math.sign(wanted[other]) * room));
    } else {
      const limit = largestWithin(inputs[moved], shown, this.reach);
      const held = onGrid(inputs[moved], Math.sign(value) * limit);
      if (Math.hypot(held, shown) <= this.reach) {
        inputs[moved].value = String(held);
      } else {
        // The box leaves no room at this other value: pull both towards the base.
        this.placePosition(index, value, shown, moved);
      }
    }
  }

  // Sets point `index`'s position to the nearest one on the inputs' grid that is inside
  // the box and the reach (a drag's target): what the participant now asks for.
  setPosition(index, px, py) {
    this.placePosition(index, px, py);
    this.wanted[index] = { px: Number(this.inputs[index].px.value), py: Number(this.inputs[index].py.value) };
    this.showValues();
  }

  placePosition(index, px, py, coordinate = "px") {
    const inputs = this.inputs[index];
    let x = onGrid(inputs.px, px);
    let y = onGrid(inputs.py, py);
    const distance = Math.hypot(x, y);
    if (distance > this.reach) {
      x = onGrid(inputs.px, (x * this.reach) / distance);
      y = onGrid(inputs.py, (y * this.reach) / distance);
      // Rounding may still land a step outside: step the larger one in until inside.
      while (Math.hypot(x, y) > this.reach) {
        if (Math.abs(x) >= Math.abs(y)) x = onGrid(inputs.px, x - Math.sign(x) * Number(inputs.px.step));
        else y = onGrid(inputs.py, y - Math.sign(y) * Number(inputs.py.step));
      }
    }
    this.set(index, { px: x, py: y }, coordinate);
  }

  setVelocity(index, pxd, pyd) {
    const inputs = this.inputs[index];
    this.set(index, { pxd: onGrid(inputs.pxd, pxd), pyd: onGrid(inputs.pyd, pyd) }, "pxd");
  }

  set(index, values, coordinate) {
    const inputs = this.inputs[index];
    let changed = false;
    for (const [name, value] of Object.entries(values)) {
      if (Number(inputs[name].value) !== value) {
        inputs[name].value = String(value);
        changed = true;
      }
    }
    if (!changed) return;
    this.showValues();
    this.notify(index, coordinate);
  }

  showValues() {
    this.inputs.forEach((inputs, index) => {
      for (const name of COORDINATES) {
        const input = inputs[name];
        const value = formatNumber(Number(input.value), 2);
        const [shown, spoken] = isPosition(name)
          ? ["unit.metres", "spoken.metres"]
          : ["unit.metres_per_second", "spoken.metres_per_second"];
        this.readouts[index][name].textContent = t(shown, { value });
        input.setAttribute("aria-valuetext", t(spoken, { value }));
      }
      for (const name of POSITION) this.showHold(index, name);
    });
  }

  // The note beside a position input says whether it is held, and at what, until it is not.
  showHold(index, name) {
    const note = this.notes[index][name];
    if (!note) return;
    const held = Number(this.inputs[index][name].value);
    const wanted = this.wanted[index][name];
    const text =
      held === wanted
        ? ""
        : t("arm.held", {
            wanted: t("unit.metres", { value: formatNumber(wanted, 2) }),
            held: t("unit.metres", { value: formatNumber(held, 2) }),
            reach: t("unit.metres", { value: formatNumber(this.reach, 1) }),
          });
    // Only a change is written: a live region reads every write.
    if (note.textContent !== text) note.textContent = text;
  }
}

// The drawing of the points, each the arm's pose with its end-effector numbered and an
// arrow for its velocity, and the drags that set them. A press on a numbered end-effector
// moves it; a press on an arrow's tip, or on the ring just around an end-effector (where
// the arrow of a point at rest starts), sets that point's velocity. A point whose handle
// another one (drawn later) covers keeps an outline and a numbered tag off to its side,
// on a line to its hand; pressing the tag moves that point too. Every arrow is drawn over
// every handle, edged in white, and one too short to leave its handle shows its direction
// by a notch on the handle's rim.
export class ArmViaPointDrawing {
  constructor(canvas, controls, body) {
    this.canvas = canvas;
    this.controls = controls;
    this.body = body;
    this.drag = null;
    canvas.addEventListener("pointerdown", (event) => this.press(event));
    canvas.addEventListener("pointermove", (event) => this.move(event));
    canvas.addEventListener("pointerup", (event) => this.release(event));
    canvas.addEventListener("pointercancel", (event) => this.release(event));
    // A touch that starts on a handle drags it instead of scrolling the page; elsewhere
    // the page scrolls as usual.
    canvas.addEventListener(
      "touchstart",
      (event) => {
        const touch = event.touches[0];
        if (touch && this.hit(this.local(touch))) event.preventDefault();
      },
      { passive: false },
    );
    this.keepFocusInView();
  }

  // Where the drawing's card sticks to the top of the screen (a phone's trial, study.css),
  // the page scrolls a focused slider to below it rather than under it.
  keepFocusInView() {
    const card = this.canvas.closest(".card");
    if (card === null) return;
    const root = document.documentElement;
    const update = () => {
      const sticky = getComputedStyle(card).position === "sticky";
      root.style.scrollPaddingTop = sticky ? `${card.offsetHeight + 8}px` : "";
    };
    new ResizeObserver(update).observe(card);
    window.addEventListener("resize", update);
  }

  fit() {
    return this.geometry ?? fitWorkspace(this.canvas, this.body);
  }

  draw() {
    const geometry = fitWorkspace(this.canvas, this.body);
    this.geometry = geometry;
    drawWorkspace(geometry, this.body);
    const points = this.controls.points();
    const colours = this.controls.colours();
    points.forEach((point, index) => {
      const { q1, q2 } = inverseKinematics(this.body, point.px, point.py);
      drawArm(geometry, this.body, q1, q2, { colour: colours[index], ghost: true });
    });
    points.forEach((point, index) => {
      this.drawHandle(geometry, point, colours[index], String(index + 1));
    });
    const tags = this.tags(geometry, points);
    tags.forEach((tag, index) => {
      if (tag !== null) this.drawTag(geometry, points[index], tag, colours[index], String(index + 1));
    });
    points.forEach((point, index) => this.drawArrowOf(geometry, point, colours[index]));
    drawAxisLabels(geometry);
  }

  // Where each covered point's tag goes (null for a point in view): off its hand, in a
  // direction of its own (so that the tags of a stack fan out), inside the canvas.
  tags(geometry, points) {
    const { toCanvas, handleRadius, width, height } = geometry;
    const centres = points.map((point) => toCanvas(point.px, point.py));
    const tagRadius = handleRadius * 0.8;
    return centres.map((centre, index) => {
      const covered = centres
        .slice(index + 1)
        .some((other) => Math.hypot(other.x - centre.x, other.y - centre.y) < 1.6 * handleRadius);
      if (!covered) return null;
      const angle = -Math.PI / 2 + (2 * Math.PI * index) / points.length;
      const distance = handleRadius * 3.2;
      const margin = tagRadius + 2;
      return {
        x: Math.min(width - margin, Math.max(margin, centre.x + distance * Math.cos(angle))),
        y: Math.min(height - margin, Math.max(margin, centre.y + distance * Math.sin(angle))),
        radius: tagRadius,
      };
    });
  }

  drawHandle(geometry, point, colour, label) {
    const { context: ctx, toCanvas, handleRadius } = geometry;
    const centre = toCanvas(point.px, point.py);
    ctx.save();
    ctx.strokeStyle = colour;
    ctx.lineWidth = 1.5;
    ctx.setLineDash([3, 3]);
    ctx.beginPath();
    ctx.arc(centre.x, centre.y, handleRadius * 1.7, 0, 2 * Math.PI);
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.fillStyle = colour;
    ctx.strokeStyle = "#ffffff";
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.arc(centre.x, centre.y, handleRadius, 0, 2 * Math.PI);
    ctx.fill();
    ctx.stroke();
    ctx.fillStyle = "#ffffff";
    ctx.font = `bold ${Math.round(handleRadius * 1.1)}px system-ui, sans-serif`;
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    ctx.fillText(label, centre.x, centre.y + 1);
    ctx.restore();
  }

  // A covered point: its outline over whatever covers it, a line out to its tag, the tag.
  drawTag(geometry, point, tag, colour, label) {
    const { context: ctx, toCanvas, handleRadius } = geometry;
    const centre = toCanvas(point.px, point.py);
    ctx.save();
    ctx.strokeStyle = colour;
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.arc(centre.x, centre.y, handleRadius + 2, 0, 2 * Math.PI);
    ctx.stroke();
    ctx.beginPath();
    ctx.moveTo(centre.x, centre.y);
    ctx.lineTo(tag.x, tag.y);
    ctx.stroke();
    ctx.fillStyle = colour;
    ctx.strokeStyle = "#ffffff";
    ctx.beginPath();
    ctx.arc(tag.x, tag.y, tag.radius, 0, 2 * Math.PI);
    ctx.fill();
    ctx.stroke();
    ctx.fillStyle = "#ffffff";
    ctx.font = `bold ${Math.round(tag.radius * 1.2)}px system-ui, sans-serif`;
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    ctx.fillText(label, tag.x, tag.y + 1);
    ctx.restore();
  }

  drawArrowOf(geometry, point, colour) {
    const { context: ctx, toCanvas, handleRadius } = geometry;
    const centre = toCanvas(point.px, point.py);
    const tip = toCanvas(point.px + ARROW_SECONDS * point.pxd, point.py + ARROW_SECONDS * point.pyd);
    const length = Math.hypot(tip.x - centre.x, tip.y - centre.y);
    if (length < 0.5) return; // at rest: no arrow
    if (length > handleRadius + 4) {
      drawVelocity(geometry, point.px, point.py, point.pxd, point.pyd, colour, { outline: "#ffffff" });
      return;
    }
    // Too short to leave the handle: a notch on its rim, pointing the way it moves.
    const ux = (tip.x - centre.x) / length;
    const uy = (tip.y - centre.y) / length;
    const base = handleRadius + 1;
    const size = Math.max(5, handleRadius * 0.55);
    ctx.save();
    ctx.fillStyle = colour;
    ctx.strokeStyle = "#ffffff";
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    ctx.moveTo(centre.x + ux * (base + size), centre.y + uy * (base + size));
    ctx.lineTo(centre.x + ux * base - uy * size * 0.7, centre.y + uy * base + ux * size * 0.7);
    ctx.lineTo(centre.x + ux * base + uy * size * 0.7, centre.y + uy * base - ux * size * 0.7);
    ctx.closePath();
    ctx.fill();
    ctx.stroke();
    ctx.restore();
  }

  local(event) {
    const box = this.canvas.getBoundingClientRect();
    return { x: event.clientX - box.left, y: event.clientY - box.top };
  }

  // The handle under `at` (CSS pixels): the nearest end-effector or arrow tip within reach
  // of a finger; the points drawn last (on top) win a tie.
  hit(at) {
    const geometry = this.fit();
    const { toCanvas, handleRadius } = geometry;
    const ring = handleRadius * 1.7;
    const points = this.controls.points();
    const tags = this.tags(geometry, points);
    let best = null;
    points.forEach((point, index) => {
      const centre = toCanvas(point.px, point.py);
      const tip = toCanvas(point.px + ARROW_SECONDS * point.pxd, point.py + ARROW_SECONDS * point.pyd);
      const fromCentre = Math.hypot(at.x - centre.x, at.y - centre.y);
      const fromTip = Math.hypot(at.x - tip.x, at.y - tip.y);
      const tipApart = Math.hypot(tip.x - centre.x, tip.y - centre.y) > ring;
      const candidates = [];
      if (fromCentre <= handleRadius) candidates.push({ kind: "position", distance: fromCentre });
      else if (fromCentre <= ring + 4) candidates.push({ kind: "velocity", distance: fromCentre });
      if (tipApart && fromTip <= handleRadius * 1.4) candidates.push({ kind: "velocity", distance: fromTip });
      const tag = tags[index];
      // A tag is the covered point's own handle: a press on it wins.
      if (tag !== null && Math.hypot(at.x - tag.x, at.y - tag.y) <= tag.radius + 2) {
        candidates.push({ kind: "position", distance: -1 });
      }
      for (const candidate of candidates) {
        if (best === null || candidate.distance <= best.distance) {
          best = { ...candidate, index, offset: { x: centre.x - at.x, y: centre.y - at.y } };
        }
      }
    });
    return best;
  }

  press(event) {
    if (event.button !== 0) return;
    const at = this.local(event);
    const target = this.hit(at);
    if (target === null) return;
    event.preventDefault();
    this.canvas.setPointerCapture(event.pointerId);
    this.drag = { ...target, pointerId: event.pointerId };
    this.canvas.classList.add("is-dragging");
    if (target.kind === "velocity") this.follow(at);
  }

  move(event) {
    const at = this.local(event);
    if (this.drag === null || this.drag.pointerId !== event.pointerId) {
      // The pointer's shape tells what a press there would do (the style sheet draws it).
      const target = this.hit(at);
      this.canvas.classList.toggle("is-over-position", target?.kind === "position");
      this.canvas.classList.toggle("is-over-velocity", target?.kind === "velocity");
      return;
    }
    this.follow(at);
  }

  follow(at) {
    const { toWorld } = this.fit();
    const { index, kind, offset } = this.drag;
    if (kind === "position") {
      const world = toWorld(at.x + offset.x, at.y + offset.y);
      this.controls.setPosition(index, world.x, world.y);
    } else {
      const point = this.controls.points()[index];
      const world = toWorld(at.x, at.y);
      this.controls.setVelocity(
        index,
        (world.x - point.px) / ARROW_SECONDS,
        (world.y - point.py) / ARROW_SECONDS,
      );
    }
  }

  release(event) {
    if (this.drag === null || this.drag.pointerId !== event.pointerId) return;
    this.drag = null;
    this.canvas.classList.remove("is-dragging");
    if (this.canvas.hasPointerCapture(event.pointerId)) this.canvas.releasePointerCapture(event.pointerId);
  }
}
