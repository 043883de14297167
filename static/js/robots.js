// What the trial, the walk-through and the replay need of the study's robot, one object per
// robot: the controls of its via points, the drawing of them, the playback of a movement (or
// of two over each other) and a point in words. The page names its robot (data-robot, the pendulum when absent) and, for a robot
// other than the pendulum, describes its body in a JSON block (data, not a script).

import { armBody, armPairPlayer, playArmMovement } from "./arm.js";
import { ArmViaPointControls, ArmViaPointDrawing, describeArmPoint } from "./arm-viapoints.js";
import { pendulumPairPlayer, playMovement } from "./pendulum.js";
import { ViaPointControls, describePoint, drawViaPoints } from "./viapoints.js";

function pendulumView({ vMax }) {
  return {
    controls: (form) => new ViaPointControls(form),
    // The pendulum's drawing only shows the points; its sliders set them.
    drawing: (canvas, controls) => ({
      draw: () => drawViaPoints(canvas, controls.points(), controls.colours(), vMax),
    }),
    playMovement: (canvas, replayButton, options) =>
      playMovement(canvas, replayButton, { ...options, vMax }),
    pairPlayer: (canvas, first, second, options) =>
      pendulumPairPlayer(canvas, first, second, { ...options, vMax }),
    describePoint,
  };
}

function armView() {
  const body = armBody(JSON.parse(document.getElementById("robot").textContent));
  return {
    controls: (form) => new ArmViaPointControls(form, body),
    drawing: (canvas, controls) => new ArmViaPointDrawing(canvas, controls, body),
    playMovement: (canvas, replayButton, options) =>
      playArmMovement(canvas, replayButton, { ...options, body }),
    pairPlayer: (canvas, first, second, options) =>
      armPairPlayer(canvas, first, second, body, options),
    describePoint: describeArmPoint,
  };
}

const VIEWS = { pendulum: pendulumView, arm: armView };

// The view of the robot `element` (the page's root) names, with its data attributes.
export function robotView(element) {
  const name = element.dataset.robot ?? "pendulum";
  const view = VIEWS[name];
  if (view === undefined) throw new Error(`this page cannot show the robot "${name}"`);
  return view({ vMax: Number(element.dataset.vMax) });
}
