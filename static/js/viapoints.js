// The via point sliders (angles in degrees on screen, radians in the API) and the drawing
// of the chosen points: the pendulum pose of each with an arrow for its velocity.

import { formatNumber, t } from "./messages.js";
import { drawPendulum, drawScene, drawVelocityArrow, fitPendulum } from "./pendulum.js";

// Exactly representable for the box edges: 180 / 180 * pi is pi, so q never leaves the domain.
export const degreesToRadians = (degrees) => (degrees / 180) * Math.PI;

function direction(qd) {
  if (qd > 0) return t("direction.anticlockwise");
  if (qd < 0) return t("direction.clockwise");
  return t("direction.at_rest");
}

export function describePoint(point) {
  return t("point.description", {
    angle: formatNumber(Math.round((point.q * 180) / Math.PI)),
    velocity: formatNumber(point.qd, 1),
    direction: direction(point.qd),
  });
}

export class ViaPointControls {
  // `root` holds one [data-via-point] fieldset per point, each with a q and a qd range input.
  constructor(root) {
    this.fieldsets = [...root.querySelectorAll("[data-via-point]")];
    this.inputs = this.fieldsets.map((fieldset) => {
      const q = fieldset.querySelector('[data-coordinate="q"]');
      const qd = fieldset.querySelector('[data-coordinate="qd"]');
      return {
        q,
        qd,
        qReadout: fieldset.querySelector(`output[for="${q.id}"]`),
        qdReadout: fieldset.querySelector(`output[for="${qd.id}"]`),
      };
    });
    for (const pair of this.inputs) {
      pair.q.addEventListener("input", () => this.showValues());
      pair.qd.addEventListener("input", () => this.showValues());
    }
    this.showValues();
  }

  points() {
    return this.inputs.map(({ q, qd }) => ({
      q: degreesToRadians(Number(q.value)),
      qd: Number(qd.value),
    }));
  }

  // The colour of each point is its fieldset's, set in the style sheet.
  colours() {
    return this.fieldsets.map((fieldset) =>
      getComputedStyle(fieldset).getPropertyValue("--point-colour").trim(),
    );
  }

  // Calls `listener(pointIndex, coordinate)` whenever the participant moves a slider.
  onInput(listener) {
    this.inputs.forEach((pair, index) => {
      pair.q.addEventListener("input", () => listener(index, "q"));
      pair.qd.addEventListener("input", () => listener(index, "qd"));
    });
  }

  showValues() {
    for (const { q, qd, qReadout, qdReadout } of this.inputs) {
      const degrees = Number(q.value);
      const velocity = Number(qd.value);
      const angle = formatNumber(degrees);
      const speed = formatNumber(velocity, 1);
      qReadout.textContent = t("unit.degrees", { angle });
      qdReadout.textContent = t("unit.velocity", { velocity: speed });
      q.setAttribute("aria-valuetext", t("spoken.angle", { angle }));
      qd.setAttribute(
        "aria-valuetext",
        t("spoken.velocity", { velocity: speed, direction: direction(velocity) }),
      );
    }
  }
}

// Draws every point's pose, numbered and in its colour.
export function drawViaPoints(canvas, points, colours, vMax) {
  const geometry = fitPendulum(canvas);
  drawScene(geometry);
  points.forEach((point, index) => {
    const colour = colours[index];
    drawPendulum(geometry, point.q, colour, String(index + 1));
    drawVelocityArrow(geometry, point.q, point.qd, vMax, colour);
  });
}
