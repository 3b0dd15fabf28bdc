// The calibration wizard's pictures and step list (pure render functions): the athlete standing
// still or swinging the measured leg sideways (AA), and the steps with the current one marked.
// A both-knees session has an AA step per leg (BOTH_STEPS).
import { svg, h } from "../dom.js";
import { STEPS } from "../live.js";

export const BOTH_STEPS = [
  { key: "still", label: "Stand still", short: "10 s, both legs" },
  { key: "aa_left", label: "AA left leg", short: "20 s" },
  { key: "aa_right", label: "AA right leg", short: "20 s" },
  { key: "review", label: "Check result", short: "accept / redo" },
  { key: "live", label: "Live", short: "both knees" },
];

/** Front-view athlete with the two sensors; in "aa" the measured leg swings sideways. */
export function athleteIllustration(mode, side = "right") {
  const legSign = side === "left" ? 1 : -1; // the athlete's right leg is on the viewer's left
  const hipX = 100 + legSign * 14;
  const otherHipX = 100 - legSign * 14;
  const leg = svg("g", { class: mode === "aa" ? "leg-swing" : "", style: `transform-origin:${hipX}px 150px; --swing:${legSign * 22}deg` },
    svg("line", { x1: hipX, y1: 150, x2: hipX, y2: 215, class: "limb limb-measured" }),
    svg("line", { x1: hipX, y1: 215, x2: hipX, y2: 280, class: "limb limb-measured" }),
    svg("rect", { x: hipX - 9, y: 172, width: 18, height: 22, rx: 3, class: "sensor" }),
    svg("rect", { x: hipX - 9, y: 236, width: 18, height: 22, rx: 3, class: "sensor" }),
    svg("circle", { cx: hipX, cy: 215, r: 5, class: "joint" }));
  const children = [
    svg("title", {}, mode === "aa"
      ? "Keep the knee straight and swing the measured leg sideways (out and back in) for 20 seconds."
      : "Stand upright and still on both legs for 10 seconds."),
    svg("circle", { cx: 100, cy: 40, r: 18, class: "body" }),
    svg("line", { x1: 100, y1: 58, x2: 100, y2: 150, class: "limb" }),
    svg("line", { x1: 100, y1: 78, x2: 66, y2: 140, class: "limb" }),
    svg("line", { x1: 100, y1: 78, x2: 134, y2: 140, class: "limb" }),
    svg("line", { x1: otherHipX, y1: 150, x2: otherHipX, y2: 280, class: "limb" }),
    svg("line", { x1: 86, y1: 150, x2: 114, y2: 150, class: "limb" }),
    leg,
  ];
  if (mode === "aa") {
    const tipX = hipX + legSign * 52;
    children.push(svg("path", { d: `M ${hipX} 292 Q ${hipX + legSign * 30} 294 ${tipX} 274`, class: "arrow" }));
    children.push(svg("path", { d: `M ${tipX} 274 l ${-legSign * 2} 10 M ${tipX} 274 l ${-legSign * 10} 2`, class: "arrow" }));
  }
  return svg("svg", { viewBox: "0 0 200 310", class: `illustration illustration-${mode}`, role: "img",
    "aria-label": mode === "aa" ? "AA rotation: straight leg, out to the side and back" : "Stand still" }, ...children);
}

export function stepsList(currentStep, steps = STEPS) {
  const idx = steps.findIndex((s) => s.key === currentStep);
  return h("ol", { class: "steps", "aria-label": "Calibration steps" }, steps.map((s, i) => h("li", {
    class: `step ${i < idx ? "step-done" : ""} ${i === idx ? "step-current" : ""}`, "aria-current": i === idx ? "step" : null },
  h("span", { class: "step-num", "aria-hidden": "true" }, i < idx ? "✓" : String(i + 1)),
  h("span", { class: "step-label" }, s.label, i < idx ? h("span", { class: "visually-hidden" }, " (done)") : null),
  h("span", { class: "step-short" }, s.short))));
}
