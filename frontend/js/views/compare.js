// Compare two recordings (e.g. last week vs today) or two methods on the same
// data (the paper's EKF against the default) on one plot: "#/compare?a=9&b=12", or
// "#/compare?a=9&method=paper" for recording 9 by another method (computed by the server on request).
import { api, kneeAngleByMethod } from "../api.js";
import { methodTwin, recordingTitle } from "../components/recording.js";
import { h, mount } from "../dom.js";
import { date, num, progressBar } from "../format.js";
import { loadMethods, methodLabel } from "../methods.js";
import { angleFigure, COLORS, cycleFigure, draw } from "../plots.js";
import { href } from "../router.js";

const COMPARED = [
  ["Peak flexion, stance (°)", (s) => s.strides && s.strides.peak_stance_flexion_deg_mean],
  ["Peak flexion, swing (°)", (s) => s.strides && s.strides.peak_swing_flexion_deg_mean],
  ["Range of motion (°)", (s) => s.strides && s.strides.range_of_motion_deg_mean],
  ["Cadence (steps/min)", (s) => s.strides && s.strides.cadence_steps_per_min],
  ["Strides", (s) => s.strides && s.strides.count],
  ["Peak flexion per repetition (°)", (s) => s.repetitions && s.repetitions.peak_flexion_deg_mean],
  ["Min angle (°)", (s) => s.min_deg],
  ["Max angle (°)", (s) => s.max_deg],
  ["Mean angle (°)", (s) => s.mean_deg],
];

/** Rows [label, a, b, b − a] for the metrics both summaries have (pure). */
export function comparisonRows(summaryA, summaryB, refA = null, refB = null) {
  const rows = [];
  for (const [label, get] of COMPARED) {
    const a = summaryA ? get(summaryA) : null;
    const b = summaryB ? get(summaryB) : null;
    if (typeof a !== "number" && typeof b !== "number") continue;
    rows.push([label, a, b, typeof a === "number" && typeof b === "number" ? b - a : null]);
  }
  if (refA || refB) {
    rows.push(["RMSE vs reference (°)", refA && refA.rmse_deg, refB && refB.rmse_deg,
      refA && refB ? refB.rmse_deg - refA.rmse_deg : null]);
    rows.push(["Pearson r vs reference", refA && refA.pearson_r, refB && refB.pearson_r,
      refA && refB ? refB.pearson_r - refA.pearson_r : null]);
  }
  return rows;
}

/** Are A and B the same data (one recording by two methods, or the same files uploaded per method)? (pure) */
export function sameData(recA, recB) {
  return recA.id === recB.id || methodTwin(recA, [recB]) !== null;
}

/** Short trace names: by method when the data are the same, else by date/motion (pure). */
export function traceNames(recA, recB, dateA, dateB, methods = []) {
  if (sameData(recA, recB)) return [methodLabel(methods, recA.method), methodLabel(methods, recB.method)];
  const label = (r, d) => `${date(d)} · ${r.motion || r.role} (#${r.id})`;
  return [label(recA, dateA), label(recB, dateB)];
}

/** The numbers of a summary that an angle series alone gives: its extremes (kept by the server's decimation) (pure). */
export function angleSummary(angle) {
  const ys = (angle.knee_flexion_deg || []).filter((v) => typeof v === "number" && Number.isFinite(v));
  return ys.length ? { min_deg: Math.min(...ys), max_deg: Math.max(...ys) } : {};
}

/** Recording A by another method, as loadOne's shape; waits while the server computes it (null if the page was left). */
async function loadByMethod(A, method, { onPending, isCancelled }) {
  const angle = await kneeAngleByMethod(A.rec.id, method, { maxPoints: 6000, onPending, isCancelled });
  if (!angle) return null;
  return { rec: { ...A.rec, method, summary: angleSummary(angle), reference: null }, session: A.session, angle,
    strides: null, reference: A.reference };
}

async function loadOne(id) {
  const rec = await api.getRecording(id);
  const [session, angle, strides, reference] = await Promise.all([
    api.getSession(rec.session_id).catch(() => null),
    rec.status === "done" ? api.kneeAngle(id, 6000) : Promise.resolve(null),
    rec.status === "done" ? api.strides(id).catch(() => null) : Promise.resolve(null),
    rec.reference ? api.reference(id).catch(() => null) : Promise.resolve(null),
  ]);
  return { rec, session, angle, strides, reference };
}

export async function compareView(root, route, ctx) {
  const a = Number(route.query.a), method = route.query.method;
  const b = method ? a : Number(route.query.b);
  ctx.setCrumbs([{ label: "Athletes", href: href("/athletes") }, { label: "Compare" }]);
  if (!a || !b) {
    mount(root, h("div", { class: "page-head" }, h("h1", {}, "Compare recordings")),
      h("section", { class: "card" }, h("p", {}, "Select two processed recordings in a session (the checkboxes) and press “Compare selected”, or use “Compare with” on a recording's page.")));
    return;
  }
  const [methods, A, other] = await Promise.all([loadMethods(), loadOne(a), method ? null : loadOne(b)]);
  let B = other;
  const notReady = [A, B].filter((x) => x && x.rec.status !== "done");
  if (notReady.length) {
    mount(root, h("div", { class: "page-head" }, h("h1", {}, "Compare recordings")),
      h("section", { class: "card" }, h("p", { role: "alert" }, notReady.map((x) => `Recording #${x.rec.id} is ${x.rec.status}; it can be compared once processing is done.`).join(" "))));
    return;
  }
  if (method) {
    let left = false;
    ctx.onCleanup(() => { left = true; });
    const waiting = (body) => mount(root, h("div", { class: "page-head" }, h("h1", {}, "Compare methods")),
      h("section", { class: "card waiting", id: "method-waiting" },
        h("h2", {}, `Computing ${recordingTitle(A.rec)} with ${methodLabel(methods, method)}`),
        progressBar(body.progress_pct, `${methodLabel(methods, method)} angle`),
        h("p", { class: "hint" }, `The server is ${body.status === "queued" ? "about to compute" : "computing"} it; this page updates by itself.`)));
    try {
      B = await loadByMethod(A, method, { onPending: waiting, isCancelled: () => left });
    } catch (e) {
      mount(root, h("div", { class: "page-head" }, h("h1", {}, "Compare methods")),
        h("section", { class: "card error-card", role: "alert" }, h("h2", {}, `${methodLabel(methods, method)} on recording #${a}`),
          h("p", { class: "error-text" }, e.message), h("p", {}, h("a", { href: href(`/recordings/${a}`) }, "Back to the recording"))));
      return;
    }
    if (!B) return;
    ctx.announce(`${methodLabel(methods, method)} angle ready`);
  }
  const [nameA, nameB] = traceNames(A.rec, B.rec, A.session && A.session.date, B.session && B.session.date, methods);
  const alignStart = h("input", { type: "checkbox", id: "align-start", checked: true });
  const anglePlot = h("div", { class: "plot plot-tall", id: "compare-plot", role: "img", "aria-label": `Knee angle of ${nameA} and ${nameB}` });
  const cyclePlot = h("div", { class: "plot", id: "compare-cycle-plot", role: "img", "aria-label": "Mean gait cycles of both recordings" });
  const shift = (angle, on) => (on && angle.t.length ? angle.t.map((t) => t - angle.t[0]) : angle.t);
  const sharedReference = sameData(A.rec, B.rec) ? (A.reference || B.reference) : null;
  function drawAngles() {
    const fig = angleFigure([
      { name: nameA, t: shift(A.angle, alignStart.checked && !sharedReference), y: A.angle.knee_flexion_deg },
      { name: nameB, t: shift(B.angle, alignStart.checked && !sharedReference), y: B.angle.knee_flexion_deg },
    ]);
    if (sharedReference) {
      fig.data.push({ type: "scatter", mode: "lines", name: "Reference (mocap)", x: sharedReference.t, y: sharedReference.reference_deg,
        line: { color: "#111", width: 1.5, dash: "dot" } });
    }
    draw(anglePlot, fig);
  }
  alignStart.addEventListener("change", drawAngles);
  const rows = comparisonRows(A.rec.summary, B.rec.summary, A.rec.reference, B.rec.reference);
  const swatch = (i) => h("span", { class: `swatch swatch-${i}`, "aria-hidden": "true", style: `border-color:${COLORS[i]}` });
  mount(root,
    h("div", { class: "page-head" }, h("div", {}, h("h1", {}, "Compare"),
      h("p", { class: "lede" }, swatch(0), h("a", { href: href(`/recordings/${a}`) }, `${recordingTitle(A.rec)}`), ` — ${nameA}`, h("br"),
        swatch(1), h("a", { href: href(`/recordings/${b}`) }, `${recordingTitle(B.rec)}`), ` — ${nameB}`))),
    h("section", { class: "card", "aria-labelledby": "cmp-angle-title" },
      h("div", { class: "card-head" }, h("h2", { id: "cmp-angle-title" }, "Knee angle"),
        sharedReference ? h("p", { class: "hint" }, "Same data: drawn on the recording's own time base with the reference.")
          : h("label", { class: "check" }, alignStart, " Start both at 0 s")),
      anglePlot),
    h("div", { class: "grid-2-1" },
      h("section", { class: "card", "aria-labelledby": "cmp-cycle-title" }, h("h2", { id: "cmp-cycle-title" }, "Mean cycle ± SD"),
        A.strides && A.strides.cycle && B.strides && B.strides.cycle ? cyclePlot : h("p", { class: "muted" }, "One of the recordings has no detected cycles.")),
      h("section", { class: "card", "aria-labelledby": "cmp-table-title" }, h("h2", { id: "cmp-table-title" }, "Metrics"),
        h("table", { class: "table compact", id: "compare-table" },
          h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "Metric"), h("th", { scope: "col", class: "num" }, swatch(0), "A"),
            h("th", { scope: "col", class: "num" }, swatch(1), "B"), h("th", { scope: "col", class: "num" }, "B − A"))),
          h("tbody", {}, rows.map(([label, va, vb, d]) => h("tr", {}, h("th", { scope: "row" }, label),
            h("td", { class: "num" }, num(va, label.startsWith("Pearson") ? 3 : 1)), h("td", { class: "num" }, num(vb, label.startsWith("Pearson") ? 3 : 1)),
            h("td", { class: "num" }, d === null ? "–" : `${d > 0 ? "+" : ""}${num(d, label.startsWith("Pearson") ? 3 : 1)}`))))))));
  drawAngles();
  if (A.strides && A.strides.cycle && B.strides && B.strides.cycle) {
    draw(cyclePlot, cycleFigure([{ name: nameA, ...A.strides.cycle }, { name: nameB, ...B.strides.cycle }], { showCurves: false }));
  }
}
