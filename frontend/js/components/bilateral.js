// The review page of a recording of both legs (a session whose leg is "both"): both knees over
// time (two traces, Left / Right), the left and right normalised cycles overlaid, each leg's
// numbers, strides, reference agreement (RMSE / r) and calibration quality, and the symmetry
// (components/symmetry.js). views/recording.js hands a done trial of such a session to it.
import { api } from "../api.js";
import { can } from "../auth.js";
import { h, mount } from "../dom.js";
import { date, duration, num, ROLE_LABELS, statusBadge } from "../format.js";
import { methodLabel } from "../methods.js";
import { angleFigure, cycleFigure, draw } from "../plots.js";
import { mountSymmetry, symmetryApi } from "./symmetry.js";
import { qualityList } from "./quality.js";
import { recordingTitle } from "./recording.js";

export const LEG_NAMES = { left: "Left", right: "Right" };

/** The two knee traces of the angle JSON (pure). */
export function bothKneeSeries(angle) {
  return ["left", "right"].map((leg) => ({ name: `${LEG_NAMES[leg]} knee`, t: angle.t, y: angle[`knee_flexion_${leg}_deg`] }));
}

/** The left and right mean cycles, for cycleFigure (pure); a leg without one is left out. */
export function bothCycles(sym) {
  return ["left", "right"].filter((leg) => sym.legs[leg].cycle)
    .map((leg) => ({ name: LEG_NAMES[leg], ...sym.legs[leg].cycle }));
}

/** A leg's activity bouts (kneetrack.bouts) as a short table (pure). */
export function legBoutsTable(leg, bouts) {
  if (!bouts || !bouts.length) return h("p", { class: "muted" }, "No bouts of activity found.");
  return h("table", { class: "table compact", id: `bouts-${leg}`, "aria-label": `${LEG_NAMES[leg]} knee: bouts of activity` },
    h("thead", {}, h("tr", {}, ["Activity", "From (s)", "To (s)", "Cycles", "Peak swing (°)"].map((c) => h("th", { scope: "col" }, c)))),
    h("tbody", {}, bouts.map((b) => h("tr", { "data-activity": b.activity },
      h("td", {}, b.pace || b.activity), h("td", { class: "num" }, num(b.t_start_s, 1)), h("td", { class: "num" }, num(b.t_end_s, 1)),
      h("td", { class: "num" }, String(b.n_cycles ?? 0)), h("td", { class: "num" }, num(b.peak_swing_flexion_deg))))));
}

/**
 * Render the review of a done recording of both legs into `root`. `parts`: the one-leg page's
 * pure builders (metricCards, metricGrid, strideTable, referenceStats), so both pages show a leg alike.
 */
export async function bilateralReview(root, { rec, session, methods, ctx, parts, deleteButton }) {
  const id = rec.id;
  const [angle, sym] = await Promise.all([api.kneeAngle(id, 8000), symmetryApi.recording(id)]);
  const anglePlot = h("div", { class: "plot plot-tall", id: "angle-plot", role: "img",
    "aria-label": `Knee flexion of both knees over ${duration(rec.summary && rec.summary.duration_s)}` });
  const cyclePlot = h("div", { class: "plot", id: "cycle-plot", role: "img", "aria-label": "Left and right knee flexion over the normalised gait cycle, mean plus or minus SD" });
  const symSlot = h("div", { id: "symmetry", "aria-live": "polite" });
  const cycles = bothCycles(sym);

  const refInput = h("input", { type: "file", id: "reference-file", class: "file-input", accept: ".csv,text/csv,.mot,.sto,.txt" });
  const refErr = h("p", { class: "form-error", role: "alert", hidden: true });
  refInput.addEventListener("change", async () => {
    if (!refInput.files.length) return;
    refErr.hidden = true;
    try { await api.uploadReference(id, refInput.files[0]); ctx.toast("Reference attached."); ctx.rerender(); }
    catch (e) { refErr.textContent = `⚠ ${refInput.files[0].name}: ${e.message}`; refErr.hidden = false; }
  });
  const legCard = (leg) => {
    const body = sym.legs[leg];
    const summary = (rec.summary || {})[leg];
    return h("section", { class: "card", id: `leg-${leg}`, "aria-labelledby": `leg-${leg}-title` },
      h("h2", { id: `leg-${leg}-title` }, `${LEG_NAMES[leg]} knee`),
      summary ? parts.metricGrid(parts.metricCards(summary)) : null,
      body.reference ? h("div", { class: "reference-head" }, h("span", { class: "reference-label" }, "vs reference (mocap)"),
        parts.referenceStats(body.reference)) : null,
      body.strides_error ? h("p", { class: "muted" }, body.strides_error) : null,
      h("details", {}, h("summary", {}, "Bouts of activity"), legBoutsTable(leg, body.bouts)),
      h("details", {}, h("summary", {}, "Per-stride table"), parts.strideTable({ kind: "gait", items: body.strides })),
      h("details", {}, h("summary", {}, "Calibration quality"), qualityList(body.calibration_quality)));
  };
  const warnings = rec.warnings && rec.warnings.length ? h("section", { class: "card warn-card", role: "note" },
    h("h2", {}, "⚠ Warnings"), h("ul", {}, rec.warnings.map((w) => h("li", {}, w)))) : null;

  mount(root,
    h("div", { class: "page-head" },
      h("div", {}, h("h1", {}, recordingTitle(rec)),
        h("p", { class: "lede" }, `${ROLE_LABELS[rec.role] || rec.role} · both knees · method: `, h("strong", { id: "method-used" }, methodLabel(methods, rec.method)),
          session ? ` · ${session.athlete_name || ""} · ${date(session.date)}` : "")),
      h("div", { class: "head-actions" }, statusBadge(rec),
        h("a", { class: "btn", id: "export-csv", href: api.kneeAngleCsvUrl(id), download: `knee_angle_recording_${id}.csv` }, "↓ Export CSV (both knees)"),
        h("a", { class: "btn", id: "export-session-xlsx", href: `/api/sessions/${rec.session_id}/tables.xlsx`, download: "" }, "↓ Strides table (Excel)"),
        deleteButton)),
    warnings,
    h("section", { class: "card", "aria-labelledby": "angle-title" },
      h("h2", { id: "angle-title" }, "Both knees over time"), anglePlot,
      h("p", { class: "hint" }, "Drag to zoom, double-click to reset, drag the slider below the plot to pan.",
        angle.decimated ? ` Showing ${angle.t.length.toLocaleString()} of ${angle.n_total.toLocaleString()} samples (peaks kept); the CSV export has them all.` : "")),
    h("section", { class: "card", id: "symmetry-card", "aria-labelledby": "symmetry-title" },
      h("h2", { id: "symmetry-title" }, "Left–right symmetry"), symSlot),
    h("section", { class: "card", "aria-labelledby": "cycle-title" },
      h("h2", { id: "cycle-title" }, "Left and right on a 0–100 % gait cycle"),
      cycles.length ? cyclePlot : h("p", { class: "muted" }, "No complete gait cycles detected.")),
    h("div", { class: "grid-2" }, legCard("left"), legCard("right")),
    !can("write") ? null : h("section", { class: "card", "aria-labelledby": "ref-title" }, h("h2", { id: "ref-title" }, "Reference angles (mocap)"),
      h("p", { class: "hint" }, "Both legs: a CSV with columns t,knee_flexion_left_deg,knee_flexion_right_deg at any rate, or an OpenSim .mot/.sto with knee_angle_l and knee_angle_r; each knee is aligned in time and compared with its own."),
      h("label", { class: "btn file-button" }, rec.reference ? "Replace reference…" : "Upload reference…", refInput), refErr));

  draw(anglePlot, angleFigure(bothKneeSeries(angle)));
  if (cycles.length) draw(cyclePlot, cycleFigure(cycles, { showCurves: false }));
  mountSymmetry(symSlot, { recordingId: id, sessionId: rec.session_id, initial: sym, ctx });
}

