// The live page of a both-knees session (side "both"): two big numbers (Left, Right), two traces in
// two colours, each leg's strides, and the live symmetry below (the server's `symmetry` message,
// docs/protocol.md), flagged when a metric's index passes the threshold (10 %).
import { h, mount } from "../dom.js";
import { num } from "../format.js";
import { baseLayoutLive } from "../plots.js";

export const LEGS = [["left", "Left"], ["right", "Right"]];
// two colours that differ in lightness too (and each trace is named in its legend and number)
export const LEG_COLORS = { left: "#1f77b4", right: "#d95f02" };
export const SYMMETRY_METRICS = [
  ["peak_swing_flexion_deg", "Peak swing flexion", "°"],
  ["peak_stance_flexion_deg", "Peak stance flexion", "°"],
  ["range_of_motion_deg", "Range of motion", "°"],
  ["stride_time_s", "Stride time", " s"],
];

/** Empty two-trace live figure (left, right), filled with Plotly.extendTraces (pure). */
export function liveFigureBoth(windowS = 10) {
  return {
    data: LEGS.map(([leg, label]) => ({ type: "scatter", mode: "lines", name: `${label} knee`, x: [], y: [],
      line: { color: LEG_COLORS[leg], width: 3, dash: leg === "right" ? "dot" : "solid" } })),
    layout: baseLayoutLive(windowS, { showlegend: true, legend: { orientation: "h", x: 0, y: 1.12 } }),
  };
}

/** The two big numbers: {el, set(left, right, stale)}. */
export function bothAngleCard() {
  const numbers = {};
  const cells = LEGS.map(([leg, label]) => {
    numbers[leg] = h("div", { class: "angle-number", id: `current-angle-${leg}`, "aria-live": "off",
      style: `color:${LEG_COLORS[leg]}` }, "–");
    return h("div", { class: "angle-both-cell", "data-leg": leg }, h("div", { class: "metric-label" }, `${label} knee`),
      h("div", { class: "angle-row" }, numbers[leg], h("span", { class: "angle-unit" }, "°")));
  });
  return {
    el: h("div", { class: "angle-both", id: "current-angle" }, ...cells),
    set(left, right) { numbers.left.textContent = num(left, 0); numbers.right.textContent = num(right, 0); },
    stale(on) { for (const [leg] of LEGS) numbers[leg].classList.toggle("stale", on); },
  };
}

/** One metric's line of the symmetry (pure): words and whether it is flagged. */
export function symmetryLine(metric, m, thresholdPct) {
  const [, label, unit] = SYMMETRY_METRICS.find(([k]) => k === metric) || [metric, metric, ""];
  const digits = unit === " s" ? 2 : 0;
  if (!m) return { label, text: "–", flagged: false };
  const si = typeof m.si_pct === "number" ? `${m.si_pct > 0 ? "+" : ""}${num(m.si_pct, 0)} %` : "–";
  const flagged = !!m.flagged;
  const text = `left ${num(m.left, digits)}${unit} · right ${num(m.right, digits)}${unit} · index ${si}`
    + (flagged ? ` ⚑ over ${num(thresholdPct, 0)} %` : "");
  return { label, text, flagged };
}

/** The symmetry card: {el, onSymmetry(msg), clear()}. */
export function symmetryCard() {
  const body = h("div", { id: "symmetry-body" });
  const el = h("section", { class: "card symmetry-card", id: "live-symmetry", "aria-label": "Left-right symmetry" },
    h("h2", {}, "Symmetry, left and right"), body);
  function empty() {
    mount(body, h("p", { class: "hint", id: "symmetry-empty" }, "The symmetry appears once both legs have completed strides."));
  }
  empty();
  return {
    el,
    clear: empty,
    onSymmetry(msg) {
      const rows = SYMMETRY_METRICS.map(([metric]) => {
        const line = symmetryLine(metric, msg.metrics && msg.metrics[metric], msg.threshold_pct);
        return h("li", { class: `symmetry-item${line.flagged ? " symmetry-flagged" : ""}`, "data-metric": metric },
          h("strong", {}, line.label), " ", h("span", {}, line.text));
      });
      const flagged = (msg.flagged || []).length;
      mount(body,
        h("p", { class: flagged ? "form-error" : "hint", id: "symmetry-head" }, flagged
          ? `⚑ ${flagged} metric${flagged === 1 ? "" : "s"} differ by more than ${num(msg.threshold_pct, 0)} % between the legs`
          : `The legs agree within ${num(msg.threshold_pct, 0)} %`, ` (last ${msg.n_pairs} stride pairs).`),
        h("ul", { class: "symmetry-list", id: "symmetry-list" }, ...rows),
        h("p", { class: "hint" }, "Index: Robinson et al. 1987, 100 · (right − left) / mean of both."));
    },
  };
}
