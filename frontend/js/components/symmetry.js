// Left–right symmetry of a recording of both legs (GET /api/recordings/{id}/symmetry) and of an
// athlete's sessions (GET /api/athletes/{id}/symmetry-progress): the tables, the threshold control
// and the progress chart. Limb symmetry index of Robinson et al. (1987):
// 100 × (right − left) / mean of the two, in %; flagged where |index| passes the coach's threshold.
import { request } from "../api.js";
import { can } from "../auth.js";
import { h, mount } from "../dom.js";
import { date, num } from "../format.js";
import { baseLayout, COLORS, draw, plotText } from "../plots.js";

export const SYMMETRY_METRICS = {
  peak_swing_flexion_deg: ["Peak flexion, swing", "°", 1],
  peak_stance_flexion_deg: ["Peak flexion, stance", "°", 1],
  range_of_motion_deg: ["Range of motion", "°", 1],
  stride_time_s: ["Stride time", "s", 2],
};

// squats and jumps: repetitions of both legs paired by their overlap in time (kneetrack.symmetry_reps)
export const REPETITION_METRICS = {
  peak_flexion_deg: ["Peak flexion (depth)", "°", 1],
  range_of_motion_deg: ["Range of motion", "°", 1],
  duration_s: ["Repetition duration", "s", 2],
  peak_landing_flexion_deg: ["Peak landing flexion", "°", 1],
};
const ACTIVITY_WORDS = { squats: "Squats", jumps: "Jumps", repetitions: "Repetitions" };

export const symmetryApi = {
  recording: (id) => request("GET", `/api/recordings/${id}/symmetry`),
  progress: (athleteId, motion, metric) =>
    request("GET", `/api/athletes/${athleteId}/symmetry-progress`, { query: { motion, metric } }),
  setThreshold: (sessionId, pct) => request("PATCH", `/api/sessions/${sessionId}`, { json: { symmetry_threshold_pct: pct } }),
};

/** The index as text, signed, with its unit; "–" where it is not defined (pure). */
export function siText(si) {
  return typeof si === "number" ? `${si >= 0 ? "+" : ""}${num(si, 1)} %` : "–";
}

/** A row's cells for one summary (overall, a bout or a pair): metric by metric (pure). */
function metricCells(metrics, names = SYMMETRY_METRICS) {
  return Object.entries(names).flatMap(([key, [, , digits]]) => {
    const m = metrics[key];
    if (!m) return [h("td", { class: "num" }, "–"), h("td", { class: "num" }, "–"), h("td", { class: "num", "data-metric": key }, "–")];
    return [h("td", { class: "num" }, num(m.left, digits)), h("td", { class: "num" }, num(m.right, digits)),
      h("td", { class: `num${m.flagged ? " si-flagged" : ""}`, "data-metric": key, "data-flagged": String(m.flagged) },
        siText(m.si_pct), m.flagged ? h("span", { class: "flag-mark", title: "over the threshold" }, " ⚑") : null)];
  });
}

function head(first, names = SYMMETRY_METRICS) {
  return h("thead", {},
    h("tr", {}, h("th", { scope: "col", rowspan: 2 }, first),
      Object.values(names).map(([label, unit]) => h("th", { scope: "colgroup", colspan: 3 }, `${label} (${unit})`))),
    h("tr", {}, Object.keys(names).flatMap(() => [h("th", { scope: "col", class: "num" }, "Left"),
      h("th", { scope: "col", class: "num" }, "Right"), h("th", { scope: "col", class: "num" }, "Index")])));
}

function row(label, summary, attrs = {}, names = SYMMETRY_METRICS) {
  const flagged = Object.keys(names).some((k) => summary.metrics[k]?.flagged);
  return h("tr", { class: flagged ? "flagged" : "", "data-flagged": String(flagged), ...attrs },
    h("th", { scope: "row" }, label, flagged ? h("span", { class: "flag-badge" }, " ⚑ flagged") : null), metricCells(summary.metrics, names));
}

/** The per-bout table (the whole recording first) and the per-stride-pair list (pure). */
export function symmetryTables(sym) {
  if (!sym) return h("p", { class: "muted", id: "symmetry-none" }, "No symmetry: it needs gait strides of both legs (a walk or a run), or squats or jumps of both legs.");
  const overall = sym.overall;
  const bouts = h("table", { class: "table compact symmetry-table", id: "symmetry-bouts", "aria-label": "Symmetry per bout" },
    head("Bout"), h("tbody", {},
      overall ? row(`Whole recording (${overall.n_pairs} pairs)`, overall, { "data-bout": "all" }) : null,
      sym.bouts.map((b) => row(`Bout ${b.index + 1}: ${num(b.t_start_s, 1)}–${num(b.t_end_s, 1)} s (${b.n_pairs} pairs)`, b, { "data-bout": String(b.index) }))));
  const pairs = h("table", { class: "table compact symmetry-table", id: "symmetry-pairs", "aria-label": "Symmetry per stride pair" },
    head("Stride pair"), h("tbody", {}, sym.pairs.map((p, i) =>
      row(`${i + 1}: L${p.left_index + 1} / R${p.right_index + 1} at ${num(p.t_start_s, 1)} s`, p, { "data-pair": String(i) }))));
  const s = sym.strides || {};
  return h("div", {},
    h("div", { class: "table-scroll" }, bouts),
    h("p", { class: "hint" }, `${s.paired ?? sym.pairs.length} stride pairs (a left stride and the right stride that begins during it)`,
      s.unpaired_left || s.unpaired_right ? `; unpaired: ${s.unpaired_left} left, ${s.unpaired_right} right` : "", "."),
    h("details", { id: "symmetry-pairs-details" }, h("summary", {}, "Per stride pair"), h("div", { class: "table-scroll" }, pairs)));
}

/** A table per activity of squats and jumps (the activity's pairs first, then each bout), and each
 * activity's repetition pairs (pure). Null without repetitions of both legs. */
export function repetitionTables(reps) {
  if (!reps || !reps.pairs || !reps.pairs.length) return null;
  const tables = Object.entries(reps.activities).map(([activity, summary]) => {
    const names = Object.fromEntries(Object.entries(REPETITION_METRICS).filter(([k]) => reps.pairs.some((p) => p.activity === activity && p.metrics[k])));
    const words = ACTIVITY_WORDS[activity] || activity;
    const bouts = reps.bouts.filter((b) => b.activity === activity);
    const pairs = reps.pairs.filter((p) => p.activity === activity);
    const table = h("table", { class: "table compact symmetry-table", id: `symmetry-reps-${activity}`, "aria-label": `Symmetry of ${words.toLowerCase()}` },
      head(words, names), h("tbody", {},
        row(`All ${words.toLowerCase()} (${summary.n_pairs} pairs)`, summary, { "data-bout": "all", "data-activity": activity }, names),
        bouts.length > 1 ? bouts.map((b) => row(`Bout ${b.index + 1}: ${num(b.t_start_s, 1)}–${num(b.t_end_s, 1)} s (${b.n_pairs} pairs)`, b,
          { "data-bout": String(b.index), "data-activity": activity }, names)) : null));
    const pairTable = h("table", { class: "table compact symmetry-table", id: `symmetry-reps-pairs-${activity}`, "aria-label": `Symmetry per repetition pair, ${words.toLowerCase()}` },
      head("Repetition pair", names), h("tbody", {}, pairs.map((p, i) =>
        row(`${i + 1}: L${p.left_index + 1} / R${p.right_index + 1} at ${num(p.t_start_s, 1)} s`, p, { "data-pair": String(i) }, names))));
    return h("div", { class: "symmetry-activity", "data-activity": activity },
      h("h3", {}, `${words}: left and right`), h("div", { class: "table-scroll" }, table),
      h("details", {}, h("summary", {}, `Per repetition pair (${words.toLowerCase()})`), h("div", { class: "table-scroll" }, pairTable)));
  });
  const r = reps.repetitions || {};
  return h("div", { id: "symmetry-reps" }, tables,
    h("p", { class: "hint" }, `${r.paired ?? reps.pairs.length} repetition pairs (a left and a right repetition paired by their overlap in time)`,
      r.unpaired_left || r.unpaired_right ? `; unpaired: ${r.unpaired_left} left, ${r.unpaired_right} right` : "", "."));
}

/** The gait table (walking, running) and the squats' and jumps' tables of one /symmetry answer (pure). */
export function allSymmetryTables(answer) {
  const reps = repetitionTables(answer.repetition_symmetry);
  if (!answer.symmetry && reps) return reps;
  return h("div", {}, answer.symmetry && reps ? h("h3", {}, "Walking and running: left and right") : null, symmetryTables(answer.symmetry), reps);
}

/** Mount the symmetry card's content: threshold control + tables; a new threshold re-flags (no reprocessing). */
export function mountSymmetry(slot, { recordingId, sessionId, initial, ctx }) {
  const body = h("div", { id: "symmetry-body" });
  const input = h("input", { id: "symmetry-threshold", type: "number", min: "0.5", max: "100", step: "0.5", value: String(initial.threshold_pct) });
  const err = h("p", { class: "form-error", role: "alert", hidden: true });
  const button = h("button", { type: "button", class: "btn", id: "symmetry-threshold-save" }, "Apply");
  const render = (s) => mount(body, allSymmetryTables(s));
  button.addEventListener("click", async () => {
    err.hidden = true;
    const pct = Number(input.value);
    if (!(pct > 0 && pct <= 100)) { err.textContent = "⚠ The threshold is a percentage between 0 and 100."; err.hidden = false; return; }
    try {
      await symmetryApi.setThreshold(sessionId, pct);
      const s = await symmetryApi.recording(recordingId);
      render(s);
      ctx.toast(`Threshold ${num(pct, 1)} %: the strides and repetitions are flagged again (the angles are unchanged).`);
    } catch (e) { err.textContent = `⚠ ${e.message}`; err.hidden = false; }
  });
  const control = can("write")
    ? h("div", { class: "inline-form" }, h("label", { for: "symmetry-threshold" }, "Flag when |symmetry index| exceeds (%)"), input, button, err)
    : h("p", { class: "hint" }, `Flagged when |symmetry index| exceeds ${num(initial.threshold_pct, 1)} %.`);
  mount(slot, h("p", { class: "hint" }, "Symmetry index (Robinson et al. 1987): 100 × (right − left) / mean of left and right; 0 is symmetric, positive: the right knee's value is larger."),
    control, body);
  render(initial);
}

/** Left, right and the index of one metric over the sessions (pure). */
export function symmetryProgressFigure(points, metric) {
  const [label, unit] = SYMMETRY_METRICS[metric] || [metric, ""];
  const x = points.map((p) => p.date);
  const leg = (name, key, i) => ({ type: "scatter", mode: "lines+markers", name: plotText(name), x, y: points.map((p) => p[key]),
    line: { color: COLORS[i], width: 2, dash: i ? "dash" : "solid" }, marker: { size: 9, color: COLORS[i] },
    hovertemplate: `%{x}: %{y:.1f} ${unit}<extra>${plotText(name)}</extra>` });
  return {
    data: [leg("Left", "left", 0), leg("Right", "right", 1), {
      type: "bar", name: "Symmetry index (%)", x, y: points.map((p) => p.si_pct), yaxis: "y2", opacity: 0.35,
      marker: { color: points.map((p) => (p.flagged ? "#b3261e" : "#2b8a3e")) }, hovertemplate: "%{x}: %{y:.1f} %<extra>index</extra>",
    }],
    layout: baseLayout({ hovermode: "closest", xaxis: { title: { text: "Session date" }, type: "date" },
      yaxis: { title: { text: plotText(`${label} (${unit})`) } },
      yaxis2: { title: { text: "Symmetry index (%)" }, overlaying: "y", side: "right", zeroline: true } }),
  };
}

/** The Progress page's symmetry card: follows the page's motion and metric selects. */
export function mountSymmetryProgress(slot, { athleteId, motionSelect, metricSelect }) {
  const plot = h("div", { class: "plot", id: "symmetry-progress-plot", role: "img", "aria-label": "Left and right by session date, with the symmetry index" });
  const table = h("div", { "aria-live": "polite" });
  async function refresh() {
    const metric = SYMMETRY_METRICS[metricSelect.value] ? metricSelect.value : "peak_swing_flexion_deg";
    try {
      const res = await symmetryApi.progress(athleteId, motionSelect.value, metric);
      const points = res.points || [];
      plot.hidden = !points.length;
      if (!points.length) { mount(table, h("p", { class: "empty" }, "No processed recordings of both legs with this motion yet.")); return; }
      draw(plot, symmetryProgressFigure(points, metric));
      const [label, unit, digits] = SYMMETRY_METRICS[metric];
      mount(table, h("table", { class: "table compact", id: "symmetry-progress-table" },
        h("caption", {}, `${label} (${unit}), left and right`),
        h("thead", {}, h("tr", {}, ["Session", "Recording", "Left", "Right", "Index", "Pairs"].map((c) => h("th", { scope: "col" }, c)))),
        h("tbody", {}, points.map((p) => h("tr", { class: p.flagged ? "flagged" : "", "data-flagged": String(p.flagged) },
          h("td", {}, date(p.date)), h("td", {}, `#${p.recording_id} ${p.motion || ""}`),
          h("td", { class: "num" }, num(p.left, digits)), h("td", { class: "num" }, num(p.right, digits)),
          h("td", { class: `num${p.flagged ? " si-flagged" : ""}` }, siText(p.si_pct), p.flagged ? " ⚑" : ""),
          h("td", { class: "num" }, String(p.n_pairs)))))));
    } catch (e) { mount(table, h("p", { class: "form-error" }, `⚠ ${e.message}`)); }
  }
  motionSelect.addEventListener("change", refresh);
  metricSelect.addEventListener("change", refresh);
  mount(slot, h("h2", { id: "symmetry-progress-title" }, "Left–right symmetry over sessions"),
    h("p", { class: "hint" }, "Each leg's mean over the paired strides of each recording, and their symmetry index (Robinson et al. 1987): the operated knee catching up shows as the index going to 0."),
    plot, table);
  return refresh();
}
