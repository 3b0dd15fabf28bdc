// A recording's bouts of activity on the review page: coloured bands on the time plot, the
// bout table (activity, duration, strides, cadence, peak stance/swing flexion, range of motion),
// the selected bout's strides and its own normalised cycle, and a coach's corrections (relabel,
// split at a time, merge with the next, trim the recording). Pure helpers are exported for tests.
import { api } from "../api.js";
import { can } from "../auth.js";
import { h, mount } from "../dom.js";
import { duration, num } from "../format.js";
import { cycleFigure, draw, hexToRgba } from "../plots.js";

export const ACTIVITIES = ["standing", "walking", "running", "squats", "jumps", "other"];
export const ACTIVITY_COLORS = {
  standing: "#8a8f98", walking: "#2b8a3e", running: "#c85a00", squats: "#7a3db8", jumps: "#1f5fbf", other: "#b08900",
};

/** The label a coach reads: "Running (jogging)", "Running", "Walking" (pure). */
export function activityLabel(bout) {
  const name = bout.activity.charAt(0).toUpperCase() + bout.activity.slice(1);
  return bout.activity === "running" && bout.pace === "jogging" ? `${name} (jogging)` : name;
}

/** Plotly rectangle shapes, one band per bout, spanning the plot's height (pure). */
export function boutShapes(bouts, selected = null) {
  return bouts.map((b) => ({
    type: "rect", name: `bout-${b.index}`, xref: "x", yref: "paper", x0: b.t_start_s, x1: b.t_end_s, y0: 0, y1: 1, layer: "below",
    line: { width: b.index === selected ? 2 : 0, color: ACTIVITY_COLORS[b.activity] || "#888" },
    fillcolor: hexToRgba(ACTIVITY_COLORS[b.activity] || "#888888", b.activity === "standing" ? 0.08 : 0.18),
  }));
}

/** One row's cells for the bout table (pure): strings, "–" where a value does not apply. */
export function boutRow(b) {
  const cycles = b.cycle_kind === "stride" ? `${b.n_cycles} strides` : b.cycle_kind === "repetition" ? `${b.n_cycles} reps` : "–";
  return [String(b.index + 1), activityLabel(b), `${num(b.t_start_s, 1)}–${num(b.t_end_s, 1)} s`, duration(b.duration_s), cycles,
    b.cadence_steps_per_min == null ? "–" : num(b.cadence_steps_per_min, 0), b.peak_stance_flexion_deg == null ? "–" : num(b.peak_stance_flexion_deg),
    b.peak_swing_flexion_deg == null ? (b.cycle_kind === "repetition" ? `${num(b.peak_flexion_deg)} (peak)` : "–") : num(b.peak_swing_flexion_deg),
    b.range_of_motion_deg == null ? "–" : num(b.range_of_motion_deg), b.source === "coach" ? "coach" : "auto"];
}

/** One row per activity of the pooled bouts (pure): activity, bouts, time, cycles, cadence, peaks. */
export function pooledRows(pooled) {
  return ACTIVITIES.filter((a) => pooled[a]).map((a) => {
    const p = pooled[a], s = p.summary || {};
    const gait = p.cycle_kind === "stride";
    return [activityLabel({ activity: a }), String(p.n_bouts), duration(p.duration_s),
      p.n_cycles ? `${p.n_cycles} ${gait ? "strides" : "reps"}` : "–", gait ? num(s.cadence_steps_per_min, 0) : "–",
      gait ? num(s.peak_stance_flexion_deg_mean) : "–", gait ? num(s.peak_swing_flexion_deg_mean) : (p.n_cycles ? `${num(s.peak_flexion_deg_mean)} (peak)` : "–"),
      gait ? num(s.range_of_motion_deg_mean) : "–"];
  });
}

function pooledTable(pooled) {
  const heads = ["Activity", "Bouts", "Time", "Strides / reps", "Cadence (steps/min)", "Peak stance flexion (°)", "Peak swing flexion (°)", "Range of motion (°)"];
  return h("details", {}, h("summary", {}, "All bouts of each activity together"),
    h("div", { class: "table-scroll" }, h("table", { class: "table compact", id: "bout-pooled", "aria-label": "Bouts pooled per activity" },
      h("thead", {}, h("tr", {}, heads.map((x, i) => h("th", { scope: "col", class: i >= 4 ? "num" : null }, x)))),
      h("tbody", {}, pooledRows(pooled).map((cells) => h("tr", {}, cells.map((c, i) => h("td", { class: i >= 4 ? "num" : null }, c))))))));
}

const HEADS = ["#", "Activity", "Time", "Duration", "Strides / reps", "Cadence (steps/min)", "Peak stance flexion (°)",
  "Peak swing flexion (°)", "Range of motion (°)", "Found by"];

function boutTable(bouts, selected, onSelect) {
  return h("div", { class: "table-scroll" }, h("table", { class: "table compact", id: "bout-table", "aria-label": "Bouts of activity" },
    h("thead", {}, h("tr", {}, HEADS.map((x, i) => h("th", { scope: "col", class: i >= 5 && i <= 8 ? "num" : null }, x)))),
    h("tbody", {}, bouts.map((b) => {
      const cells = boutRow(b);
      const row = h("tr", { "data-bout": String(b.index), "data-activity": b.activity, class: b.index === selected ? "selected" : null,
        tabindex: "0", "aria-selected": b.index === selected ? "true" : "false" },
      cells.map((c, i) => h("td", { class: i >= 5 && i <= 8 ? "num" : null },
        i === 1 ? [h("span", { class: "bout-swatch", style: `background:${ACTIVITY_COLORS[b.activity]};display:inline-block;width:0.8em;height:0.8em;margin-right:0.4em;border-radius:2px` }), c] : c)));
      row.addEventListener("click", () => onSelect(b.index));
      row.addEventListener("keydown", (e) => { if (e.key === "Enter" || e.key === " ") { e.preventDefault(); onSelect(b.index); } });
      return row;
    }))));
}

function cycleTable(b) {
  if (!b.items || !b.items.length) return h("p", { class: "muted" }, "No strides or repetitions in this bout.");
  const gait = b.cycle_kind === "stride";
  return h("div", { class: "table-scroll" }, h("table", { class: "table compact", id: "bout-strides", "aria-label": gait ? "Strides of the bout" : "Repetitions of the bout" },
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "#"), h("th", { scope: "col", class: "num" }, "Start (s)"),
      gait ? [h("th", { scope: "col", class: "num" }, "Stride time (s)"), h("th", { scope: "col", class: "num" }, "Cadence"),
        h("th", { scope: "col", class: "num" }, "Stance peak (°)"), h("th", { scope: "col", class: "num" }, "Swing peak (°)")]
        : h("th", { scope: "col", class: "num" }, "Peak flexion (°)"),
      h("th", { scope: "col", class: "num" }, "ROM (°)"))),
    h("tbody", {}, b.items.map((s) => h("tr", {}, h("td", {}, String(s.index + 1)), h("td", { class: "num" }, num(s.t_start_s, 2)),
      gait ? [h("td", { class: "num" }, num(s.stride_time_s, 2)), h("td", { class: "num" }, num(s.cadence_steps_per_min, 0)),
        h("td", { class: "num" }, num(s.peak_stance_flexion_deg)), h("td", { class: "num" }, num(s.peak_swing_flexion_deg))]
        : h("td", { class: "num" }, num(s.peak_flexion_deg)),
      h("td", { class: "num" }, num(s.range_of_motion_deg)))))));
}

function correctionForm(data, b, apply) {
  const activity = h("select", { id: "bout-activity", "aria-label": "Activity of this bout" },
    [...ACTIVITIES.map((a) => h("option", { value: a, selected: a === b.activity && !(a === "running" && b.pace === "jogging") }, activityLabel({ activity: a }))),
      h("option", { value: "running:jogging", selected: b.activity === "running" && b.pace === "jogging" }, "Running (jogging)")]);
  const relabel = h("button", { type: "button", class: "btn", id: "bout-relabel" }, "Relabel");
  relabel.addEventListener("click", () => {
    const [act, pace] = activity.value.split(":");
    apply({ op: "relabel", bout_index: b.index, activity: act, pace: act === "running" ? (pace || "running") : null }, `Bout ${b.index + 1} is now ${activity.selectedOptions[0].textContent}.`);
  });
  const splitAt = h("input", { type: "number", id: "bout-split-at", step: "0.1", min: num(b.t_start_s + 0.5, 1), max: num(b.t_end_s - 0.5, 1),
    value: num(0.5 * (b.t_start_s + b.t_end_s), 1), "aria-label": "Split time in seconds", style: "width:6em" });
  const split = h("button", { type: "button", class: "btn", id: "bout-split" }, "Split here");
  split.addEventListener("click", () => apply({ op: "split", t_s: Number(splitAt.value) }, `Bout ${b.index + 1} split at ${splitAt.value} s.`));
  const isLast = b.index >= data.bouts.length - 1;
  const merge = h("button", { type: "button", class: "btn", id: "bout-merge", disabled: isLast }, "Merge with next");
  merge.addEventListener("click", () => apply({ op: "merge", bout_index: b.index }, `Bouts ${b.index + 1} and ${b.index + 2} merged.`));
  const trim = data.corrections.trim || {};
  const trimStart = h("input", { type: "number", id: "trim-start", step: "0.1", value: num(trim.t_start_s ?? data.t_first_s, 1), "aria-label": "Keep from (s)", style: "width:6em" });
  const trimEnd = h("input", { type: "number", id: "trim-end", step: "0.1", value: num(trim.t_end_s ?? data.t_last_s, 1), "aria-label": "Keep to (s)", style: "width:6em" });
  const trimBtn = h("button", { type: "button", class: "btn", id: "bout-trim" }, "Trim recording");
  trimBtn.addEventListener("click", () => apply({ op: "trim", t_start_s: Number(trimStart.value), t_end_s: Number(trimEnd.value) }, "Recording trimmed."));
  const reset = h("button", { type: "button", class: "btn btn-danger-outline", id: "bout-reset", disabled: !data.corrections.edits.length && !data.corrections.trim },
    "Undo all corrections");
  reset.addEventListener("click", () => apply({ op: "reset" }, "Corrections removed: the bouts as found."));
  return h("div", { class: "stack", id: "bout-corrections" },
    h("div", { class: "inline-form" }, h("label", { for: "bout-activity" }, `Bout ${b.index + 1} is`), activity, relabel),
    h("div", { class: "inline-form" }, h("label", { for: "bout-split-at" }, "Split at (s)"), splitAt, split, merge),
    h("div", { class: "inline-form" }, h("label", { for: "trim-start" }, "Keep the recording from (s)"), trimStart,
      h("label", { for: "trim-end" }, "to"), trimEnd, trimBtn, reset),
    h("p", { class: "hint" }, "Corrections are kept beside the result (the uploaded file is never changed) and stay when the recording is processed again."));
}

/** Fill `slot` with the bouts of recording `id` and band `anglePlot` with them. */
export async function mountBouts(slot, id, anglePlot, ctx) {
  let data;
  try { data = await api.bouts(id); } catch (e) { mount(slot, h("p", { class: "form-error" }, `⚠ Bouts: ${e.message}`)); return; }
  let selected = null;
  const error = h("p", { class: "form-error", role: "alert", hidden: true });
  const apply = async (body, done) => {
    error.hidden = true;
    try { data = await api.correctBouts(id, body); ctx.announce(done); ctx.toast(done); render(); }
    catch (e) { error.textContent = `⚠ ${e.message}`; error.hidden = false; }
  };
  const render = () => {
    if (!data.bouts.length) { mount(slot, h("p", { class: "muted" }, "No bouts: this recording has no knee angle of a motion, or it was processed before bouts existed (reprocess it).")); return; }
    if (selected === null || selected >= data.bouts.length) selected = (data.bouts.find((b) => b.cycle_kind) || data.bouts[0]).index;
    const b = data.bouts[selected];
    const cyclePlot = h("div", { class: "plot", id: "bout-cycle-plot", role: "img", "aria-label": `Knee flexion over the normalised cycle of bout ${b.index + 1}, mean plus or minus SD` });
    mount(slot,
      h("p", { class: "hint", id: "bout-legend" }, ACTIVITIES.filter((a) => data.bouts.some((x) => x.activity === a)).map((a) =>
        h("span", { style: "margin-right:1em;white-space:nowrap" }, h("span", { style: `background:${ACTIVITY_COLORS[a]};display:inline-block;width:0.8em;height:0.8em;margin-right:0.3em;border-radius:2px` }), activityLabel({ activity: a })))),
      boutTable(data.bouts, selected, (k) => { selected = k; render(); }),
      pooledTable(data.pooled || {}),
      data.skipped && data.skipped.length ? h("ul", { class: "reference-warnings" }, data.skipped.map((s) => h("li", {}, `⚠ ${s}`))) : null,
      h("div", { class: "grid-2-1" },
        h("div", {}, h("h3", { id: "bout-detail-title" }, `Bout ${b.index + 1}: ${activityLabel(b)}, ${duration(b.duration_s)}`),
          b.cycle ? cyclePlot : h("p", { class: "muted" }, "No complete cycles in this bout."),
          h("details", { open: true }, h("summary", {}, b.cycle_kind === "repetition" ? "Repetitions of this bout" : "Strides of this bout"), cycleTable(b))),
        can("write") ? h("div", {}, h("h3", {}, "Correct the bouts"), correctionForm(data, b, apply), error) : null));
    if (b.cycle) draw(cyclePlot, cycleFigure([{ name: activityLabel(b), ...b.cycle }], { showCurves: false, xTitle: b.cycle_kind === "repetition" ? "Repetition (%)" : "Gait cycle (%)" }));
    if (window.Plotly && anglePlot && anglePlot.data) {
      // the bands replace the bands, and keep what others drew (the video's cursor)
      const others = ((anglePlot.layout && anglePlot.layout.shapes) || []).filter((s) => !String(s.name || "").startsWith("bout-"));
      window.Plotly.relayout(anglePlot, { shapes: [...boutShapes(data.bouts, selected), ...others] });
    }
  };
  render();
}
