// Review one recording: knee angle over time (zoom/pan/range slider), strides
// on a 0–100 % cycle with mean ± SD, metrics, calibration quality, method,
// reference (mocap) comparison with RMSE and r, CSV export, reprocess, compare.
import { api, ApiError } from "../api.js";
import { can } from "../auth.js";
import { bilateralReview } from "../components/bilateral.js";
import { editButton } from "../components/edit.js";
import { mountBouts } from "../components/bouts.js";
import { filledNote, withFilledBands } from "../components/filled.js";
import { coachMessage } from "../coach.js";
import { qualityList } from "../components/quality.js";
import { methodTwin, recordingTitle } from "../components/recording.js";
import { sendReference } from "../components/reference_upload.js";
import { recordingSensorChoice } from "../components/upload_status.js";
import { videoPanel } from "../components/video.js";
import { h, mount } from "../dom.js";
import { cleanMessage, date, duration, meanSd, num, progressBar, ROLE_LABELS, statusBadge } from "../format.js";
import { loadMethods, methodLabel, otherMethods } from "../methods.js";
import { angleFigure, blandAltmanFigure, cycleFigure, draw } from "../plots.js";
import { href } from "../router.js";
import { deleteRecording } from "./session.js";

/** Metric cards for a recording summary (pure). Each card: label, value, unit, detail. */
export function metricCards(summary) {
  if (!summary) return [];
  const cards = [];
  const ms = (mean, sd, digits = 1) => ({ value: num(mean, digits), sd: typeof sd === "number" ? num(sd, digits) : null });
  const st = summary.strides;
  if (st && st.count) {
    cards.push({ key: "peak_stance", label: "Peak flexion, stance", ...ms(st.peak_stance_flexion_deg_mean, st.peak_stance_flexion_deg_sd), unit: "°", detail: `mean ± SD, ${st.count} strides` });
    cards.push({ key: "peak_swing", label: "Peak flexion, swing", ...ms(st.peak_swing_flexion_deg_mean, st.peak_swing_flexion_deg_sd), unit: "°", detail: `mean ± SD, ${st.count} strides` });
    cards.push({ key: "rom", label: "Range of motion", value: num(st.range_of_motion_deg_mean), unit: "°", detail: "mean per stride" });
    cards.push({ key: "cadence", label: "Cadence", value: num(st.cadence_steps_per_min, 0), unit: "steps/min", detail: `stride ${meanSd(st.stride_time_s_mean, st.stride_time_s_sd, 2)} s` });
    cards.push({ key: "strides", label: "Strides", value: String(st.count), unit: "", detail: "detected" });
  }
  const reps = summary.repetitions;
  if (reps && reps.count) {
    cards.push({ key: "peak_rep", label: "Peak flexion per rep.", ...ms(reps.peak_flexion_deg_mean, reps.peak_flexion_deg_sd), unit: "°", detail: "mean ± SD" });
    cards.push({ key: "reps", label: "Repetitions", value: String(reps.count), unit: "", detail: "detected" });
  }
  cards.push({ key: "range", label: "Angle range", value: num(summary.range_deg ?? summary.max_deg - summary.min_deg), unit: "°", detail: `${num(summary.min_deg)}° to ${num(summary.max_deg)}°, mean ${num(summary.mean_deg)}°` });
  cards.push({ key: "duration", label: "Duration", value: duration(summary.duration_s), unit: "", detail: `${num(summary.sampling_rate_hz, 0)} Hz · ${summary.n_samples} samples` });
  return cards;
}

export function metricGrid(cards) {
  return h("div", { class: "metrics", role: "list" }, cards.map((c) => h("div", { class: "metric", role: "listitem", "data-metric": c.key },
    h("div", { class: "metric-label" }, c.label),
    h("div", { class: "metric-value" }, c.value, c.sd ? h("span", { class: "metric-sd" }, ` ± ${c.sd}`) : null,
      // a word unit (steps/min) may go under the number in a narrow card; a sign (°) stays with it
      c.unit ? (/[a-z]/i.test(c.unit) ? [" ", h("span", { class: "metric-unit" }, c.unit)] : h("span", { class: "metric-unit" }, `\u00a0${c.unit}`)) : null),
    h("div", { class: "metric-detail" }, c.detail))));
}

/** Per-stride (or per-repetition) table (pure). */
export function strideTable(strides) {
  if (!strides || !strides.items || !strides.items.length) return h("p", { class: "muted" }, "No strides or repetitions detected in this recording.");
  const gait = strides.kind === "gait";
  return h("div", { class: "table-scroll" }, h("table", { class: "table compact", "aria-label": gait ? "Strides" : "Repetitions" },
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "#"), h("th", { scope: "col", class: "num" }, "Start (s)"),
      gait ? [h("th", { scope: "col", class: "num" }, "Stride time (s)"), h("th", { scope: "col", class: "num" }, "Stance peak (°)"),
        h("th", { scope: "col", class: "num" }, "Swing peak (°)")] : h("th", { scope: "col", class: "num" }, "Peak flexion (°)"),
      h("th", { scope: "col", class: "num" }, "ROM (°)"))),
    h("tbody", {}, strides.items.map((s, i) => h("tr", { "data-stride-index": String(i) }, h("td", {}, String(s.index + 1)), h("td", { class: "num" }, num(s.t_start_s, 2)),
      gait ? [h("td", { class: "num" }, num(s.stride_time_s, 2)), h("td", { class: "num" }, num(s.peak_stance_flexion_deg)),
        h("td", { class: "num" }, num(s.peak_swing_flexion_deg))] : h("td", { class: "num" }, num(s.peak_flexion_deg)),
      h("td", { class: "num" }, num(s.range_of_motion_deg)))))));
}

/** RMSE / r panel for a reference comparison (pure). */
export function referenceStats(ref) {
  if (!ref) return null;
  const items = [
    ["RMSE", `${num(ref.rmse_deg, 2)}°`],
    ["RMSE, offset removed", `${num(ref.rmse_offset_aligned_deg, 2)}°`],
    ["Pearson r", num(ref.pearson_r, 3)],
    ["Offset", `${num(ref.offset_deg, 2)}°`],
  ];
  // agreement statistics (Bland–Altman bias and limits, amplitude gain, peak error); older results lack them
  if (typeof ref.bias_deg === "number") {
    const loa = ref.limits_of_agreement_deg || [];
    items.push(["Bias (limits of agreement)", `${num(ref.bias_deg, 2)}° (${num(loa[0], 1)} to ${num(loa[1], 1)}°)`],
      ["Amplitude gain", num(ref.gain, 3)],
      ["Peak flexion error", `${num(ref.peak_error_deg, 2)}° (${ref.n_peaks ?? "–"} peaks)`]);
  }
  items.push(["Time shift", `${num(ref.time_offset_s, 3)} s`], ["Samples compared", String(ref.n ?? "–")]);
  const gaps = ref.reference_gaps;
  if (gaps && gaps.count) items.push(["Reference gaps (left out)", `${gaps.count} (${num(gaps.total_s, 2)} s)`]);
  const stats = h("dl", { class: "stats", id: "reference-stats" }, items.map(([k, v]) => h("div", { class: "stat" }, h("dt", {}, k), h("dd", {}, v))));
  const warnings = ref.warnings || [];
  if (!warnings.length) return stats;
  return h("div", {}, stats, h("ul", { class: "reference-warnings", role: "alert" },
    warnings.map((w) => h("li", {}, "⚠ ", coachMessage(w)))));
}

export async function recordingView(root, route, ctx) {
  const id = route.params.id;
  let rec = await api.getRecording(id);
  const [session, methods] = await Promise.all([api.getSession(rec.session_id).catch(() => null), loadMethods()]);
  ctx.setCrumbs([{ label: "Athletes", href: href("/athletes") },
    session ? { label: session.athlete_name || "Athlete", href: href(`/athletes/${session.athlete_id}`) } : null,
    session ? { label: `Session ${date(session.date)}`, href: href(`/sessions/${session.id}`) } : null,
    { label: `Recording #${id}` }].filter(Boolean));

  if (rec.status === "queued" || rec.status === "processing") {
    const slot = h("div", {});
    const renderWaiting = () => mount(slot, h("section", { class: "card waiting" },
      h("h2", {}, statusBadge(rec)), progressBar(rec.progress_pct), h("p", { class: "hint" }, "This page updates by itself when processing finishes.")));
    renderWaiting();
    mount(root, h("div", { class: "page-head" }, h("h1", {}, recordingTitle(rec))), slot);
    const timer = setInterval(async () => {
      try {
        rec = await api.getRecording(id);
        if (rec.status === "done" || rec.status === "failed") { clearInterval(timer); ctx.announce(`Recording ${id}: ${rec.status}`); ctx.rerender(); return; }
        renderWaiting();
      } catch (e) { ctx.toast(e.message, "error"); }
    }, 800);
    ctx.onCleanup(() => clearInterval(timer));
    return;
  }

  const others = otherMethods(methods, rec.method);
  const methodSelect = h("select", { id: "reprocess-method" }, methods.map((m) =>
    // a failed recording is usually retried with its own method; a done one with another
    h("option", { value: m.name, selected: rec.status === "failed" ? m.name === rec.method : others.length > 0 && m.name === others[0].name }, m.label)));
  const reprocessErr = h("p", { class: "form-error", role: "alert", hidden: true });
  const reprocessButton = h("button", { type: "button", class: "btn", id: "reprocess" }, "Reprocess");
  reprocessButton.addEventListener("click", async () => {
    reprocessErr.hidden = true;
    try { await api.reprocess(id, methodSelect.value); ctx.toast(`Reprocessing with ${methodLabel(methods, methodSelect.value)}…`); ctx.rerender(); }
    catch (e) { reprocessErr.textContent = `⚠ ${e.message}`; reprocessErr.hidden = false; }
  });
  const reprocessBox = can("write")
    ? h("div", { class: "inline-form" }, h("label", { for: "reprocess-method" }, "Method"), methodSelect, reprocessButton, reprocessErr) : null;
  const deleteButton = can("delete") ? h("button", { type: "button", class: "btn btn-danger-outline", id: "delete-recording" }, "Delete recording…") : null;
  deleteButton?.addEventListener("click", async () => {
    if (await deleteRecording(rec)) { ctx.toast(`Deleted recording #${id}.`); location.hash = href(`/sessions/${rec.session_id}`); }
  });

  if (rec.status === "failed") {
    mount(root, h("div", { class: "page-head" }, h("h1", {}, recordingTitle(rec))),
      h("section", { class: "card error-card", role: "alert" }, h("h2", {}, statusBadge(rec)),
        rec.error ? coachMessage(cleanMessage(rec.error), "p", { class: "error-text" }) : h("p", { class: "error-text" }, "Processing failed."),
        can("write") ? recordingSensorChoice(rec, session ? session.side : "right", () => ctx.rerender()) : null,
        h("p", {}, "The uploaded files are kept on the server: ", (rec.files || []).map((f) => f.name).join(", ") || "–",
          ".", reprocessBox ? " After fixing the cause (e.g. the session's calibration), reprocess:" : ""), reprocessBox,
        deleteButton ? h("p", {}, deleteButton) : null));
    return;
  }

  // done
  if (session && session.side === "both" && (rec.role === "trial" || rec.role === "continuous")) {
    await bilateralReview(root, { rec, session, methods, ctx, deleteButton, parts: { metricCards, metricGrid, strideTable, referenceStats } });
    return;
  }
  const [angle, strides, reference] = await Promise.all([
    api.kneeAngle(id, 8000),
    api.strides(id).catch(() => null),
    rec.reference ? api.reference(id).catch((e) => (e instanceof ApiError && e.status === 404 ? null : Promise.reject(e))) : Promise.resolve(null),
  ]);
  const anglePlot = h("div", { class: "plot plot-tall", id: "angle-plot", role: "img",
    "aria-label": `Knee flexion angle over ${duration(rec.summary && rec.summary.duration_s)}${reference ? ", with the reference angle and the error" : ""}` });
  const agreementPlot = h("div", { class: "plot", id: "agreement-plot", role: "img",
    "aria-label": "Bland–Altman plot: estimate minus reference over their mean, with the bias and the limits of agreement" });
  const videoSlot = h("div", { class: "video-slot", id: "video-slot" });
  const boutsSlot = h("div", { id: "bouts", "aria-live": "polite" });
  const cyclePlot = h("div", { class: "plot", id: "cycle-plot", role: "img", "aria-label": "Knee flexion over the normalised cycle, mean plus or minus SD" });

  const refInput = h("input", { type: "file", id: "reference-file", class: "file-input", accept: ".csv,text/csv,.mot,.sto,.txt" });
  const refErr = h("p", { class: "form-error", role: "alert", hidden: true });
  const refQuestion = h("div", { id: "reference-question" });
  refInput.addEventListener("change", async () => {
    if (!refInput.files.length) return;
    const file = refInput.files[0];
    refInput.value = ""; // the same file may be chosen again
    refErr.hidden = true;
    await sendReference(id, file, { questionSlot: refQuestion,
      onUsed: () => { ctx.toast("Reference attached."); ctx.rerender(); },
      onError: (message) => { mount(refErr, `⚠ ${file.name}: `, coachMessage(message)); refErr.hidden = false; } });
  });

  // Other done recordings of the athlete for "compare with"
  const compareSelect = h("select", { id: "compare-with" }, h("option", { value: "" }, "Choose a recording…"));
  if (session) {
    api.getAthlete(session.athlete_id).then(async (athlete) => {
      for (const s of athlete.sessions || []) {
        const full = s.id === session.id ? session : await api.getSession(s.id);
        for (const r of full.recordings || []) {
          if (r.id === rec.id || r.status !== "done") continue;
          compareSelect.append(h("option", { value: r.id }, `${date(full.date)} · #${r.id} ${r.motion || r.role} (${r.method})`));
        }
      }
    }).catch(() => {});
  }
  const compareButton = h("a", { class: "btn", id: "compare-go", href: "#", "aria-disabled": "true" }, "Compare");
  compareSelect.addEventListener("change", () => {
    compareButton.setAttribute("href", compareSelect.value ? href("/compare", { a: rec.id, b: compareSelect.value }) : "#");
    compareButton.setAttribute("aria-disabled", compareSelect.value ? "false" : "true");
  });
  const twin = session ? methodTwin(rec, session.recordings || []) : null;
  // the same files uploaded with another method; else the server computes another method's angle on request
  const compareMethodsLink = twin
    ? h("a", { class: "btn", id: "compare-methods", href: href("/compare", { a: rec.id, b: twin.id }) },
      `Compare ${rec.method} vs ${twin.method} on the same data`)
    : rec.role === "trial" || rec.role === "continuous"
      ? others.map((m) => h("a", { class: "btn", id: `compare-method-${m.name}`, href: href("/compare", { a: rec.id, method: m.name }) },
        `Compare with ${m.label} on the same data`))
      : h("span", { class: "hint" }, "A calibration recording has one angle: there is no other method to compare.");

  const warnings = rec.warnings && rec.warnings.length ? h("section", { class: "card warn-card", role: "note" },
    h("h2", {}, "⚠ Warnings"), h("ul", {}, rec.warnings.map((w) => coachMessage(w, "li")))) : null;

  mount(root,
    h("div", { class: "page-head" },
      h("div", {}, h("h1", {}, recordingTitle(rec)),
        h("p", { class: "lede" }, `${ROLE_LABELS[rec.role] || rec.role} · method: `, h("strong", { id: "method-used" }, methodLabel(methods, rec.method)),
          session ? ` · ${session.athlete_name || ""} · ${date(session.date)}` : ""),
        rec.notes ? h("p", { class: "lede", id: "recording-notes" }, rec.notes) : null),
      h("div", { class: "head-actions" }, statusBadge(rec),
        can("write") ? editButton("recording", rec, (r) => {
          ctx.toast(r.motion !== rec.motion ? `Saved: analysing it again as ${r.motion || "unlabelled"}…` : "Saved.");
          ctx.rerender();
        }) : null,
        h("a", { class: "btn", id: "export-csv", href: api.kneeAngleCsvUrl(id), download: `knee_angle_recording_${id}.csv` }, "↓ Export CSV"),
        h("a", { class: "btn", id: "export-session-xlsx", href: `/api/sessions/${rec.session_id}/tables.xlsx`, download: "" }, "↓ Strides table (Excel)"),
        deleteButton)),
    warnings,
    metricGrid(metricCards(rec.summary)),
    h("section", { class: "card", "aria-labelledby": "angle-title" },
      h("div", { class: "card-head" }, h("h2", { id: "angle-title" }, "Knee angle over time"),
        reference ? h("div", { class: "reference-head" }, h("span", { class: "reference-label" }, "vs reference (mocap)"), referenceStats(reference.metrics || rec.reference)) : null),
      h("div", { class: "angle-with-video" }, anglePlot, videoSlot),
      h("p", { class: "hint" }, "Drag to zoom, double-click to reset, drag the slider below the plot to pan.", h("span", { id: "filled-note" }, filledNote(rec.conversion)),
        angle.decimated ? ` Showing ${angle.t.length.toLocaleString()} of ${angle.n_total.toLocaleString()} samples (peaks kept); the CSV export has them all.` : "")),
    h("section", { class: "card", id: "bouts-card", "aria-labelledby": "bouts-title" },
      h("h2", { id: "bouts-title" }, "Bouts of activity"), boutsSlot),
    reference ? h("section", { class: "card", "aria-labelledby": "agreement-title" },
      h("h2", { id: "agreement-title" }, "Agreement with the reference (Bland–Altman)"), agreementPlot,
      h("p", { class: "hint" }, "Each point is one sample: the difference over the mean of the two angles. ",
        "A slope in the cloud means the two systems see different amplitudes (the gain above).")) : null,
    h("div", { class: "grid-2-1" },
      h("section", { class: "card", "aria-labelledby": "cycle-title" },
        h("h2", { id: "cycle-title" }, strides && strides.kind === "repetitions" ? "Repetitions on a 0–100 % cycle" : "Strides on a 0–100 % gait cycle"),
        strides && strides.cycle ? cyclePlot : h("p", { class: "muted" }, "No complete cycles detected (needs gait or repetitions)."),
        h("details", {}, h("summary", {}, "Per-stride table"), strideTable(strides))),
      h("div", { class: "stack" },
        h("section", { class: "card", "aria-labelledby": "cal-q-title" }, h("h2", { id: "cal-q-title" }, "Calibration quality"),
          qualityList(rec.calibration_quality)),
        h("section", { class: "card", "aria-labelledby": "tools-title" }, h("h2", { id: "tools-title" }, reprocessBox ? "Compare & reprocess" : "Compare"),
          h("div", { class: "inline-form" }, h("label", { for: "compare-with" }, "Compare with"), compareSelect, compareButton),
          h("p", {}, compareMethodsLink),
          reprocessBox),
        !can("write") ? null : h("section", { class: "card", "aria-labelledby": "ref-title" }, h("h2", { id: "ref-title" }, "Reference angle (mocap)"),
          h("p", { class: "hint" }, "CSV with columns t,knee_flexion_deg at any rate (or a time column and the session's knee column, e.g. RKneeFlexion, RKneeAngles_X), or an OpenSim .mot/.sto (knee_angle_r or _l); it is aligned in time and compared."),
          h("label", { class: "btn file-button" }, rec.reference ? "Replace reference…" : "Upload reference…", refInput), refErr, refQuestion),
        rec.health ? h("section", { class: "card" }, h("h2", {}, "Sensor health"), qualityList(rec.health)) : null)));

  const plotReady = draw(anglePlot, withFilledBands(angleFigure([{ name: `Estimate (${rec.method})`, t: angle.t, y: angle.knee_flexion_deg }], reference), rec.conversion));
  videoPanel(videoSlot, { recording: rec, plot: anglePlot, plotReady, strides, tableRoot: root, ctx })
    .catch((e) => ctx.toast(e.message, "error"));
  draw(anglePlot, withFilledBands(angleFigure([{ name: `Estimate (${rec.method})`, t: angle.t, y: angle.knee_flexion_deg }], reference), rec.conversion));
  if (rec.role === "trial" || rec.role === "continuous") mountBouts(boutsSlot, id, anglePlot, ctx);
  else mount(boutsSlot, h("p", { class: "muted" }, "A calibration recording has no bouts."));
  if (reference) draw(agreementPlot, blandAltmanFigure(reference, reference.metrics || rec.reference));
  if (strides && strides.cycle) {
    draw(cyclePlot, cycleFigure([{ name: strides.activity || rec.motion || "cycle", ...strides.cycle }],
      { xTitle: strides.kind === "repetitions" ? "Repetition (%)" : "Gait cycle (%)" }));
  }
}
