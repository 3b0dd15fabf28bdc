// One athlete's per-stride metrics across sessions (e.g. peak swing flexion
// when running, week by week).
import { api } from "../api.js";
import { mountSymmetryProgress } from "../components/symmetry.js";
import { h, mount } from "../dom.js";
import { date, num } from "../format.js";
import { draw, progressFigure } from "../plots.js";
import { href } from "../router.js";

export const PROGRESS_METRICS = {
  peak_swing_flexion_deg: "Peak swing flexion (°)",
  peak_stance_flexion_deg: "Peak stance flexion (°)",
  range_of_motion_deg: "Range of motion (°)",
  stride_time_s: "Stride time (s)",
  peak_flexion_deg: "Peak flexion per repetition (°)",
};

/** Motions recorded for an athlete, most frequent first (pure). */
export function motionsOf(recordings) {
  const counts = new Map();
  for (const r of recordings) {
    if (r.role !== "trial" && r.role !== "continuous") continue;
    if (!r.motion) continue;
    counts.set(r.motion, (counts.get(r.motion) || 0) + 1);
  }
  return [...counts.entries()].sort((x, y) => y[1] - x[1]).map(([m]) => m);
}

// Activities found in every recording's bouts (a live session's running counts as running)
export const ACTIVITY_CHOICES = {
  walking: "Walking", running: "Running (incl. jogging)", jogging: "Jogging only", squats: "Squats", jumps: "Jumps",
};

/** The Progress page's choices: the activities first, then the recordings' own labels that are not one (pure). */
export function progressChoices(labels) {
  return [...Object.keys(ACTIVITY_CHOICES), ...labels.filter((m) => !ACTIVITY_CHOICES[m])];
}

export async function progressView(root, route, ctx) {
  const athlete = await api.getAthlete(route.params.id);
  ctx.setCrumbs([{ label: "Athletes", href: href("/athletes") }, { label: athlete.name, href: href(`/athletes/${athlete.id}`) }, { label: "Progress" }]);
  const sessions = await Promise.all((athlete.sessions || []).map((s) => api.getSession(s.id)));
  const labels = motionsOf(sessions.flatMap((s) => s.recordings || []));
  const motions = progressChoices(labels);
  const wanted = route.query.motion || (ACTIVITY_CHOICES[labels[0]] ? labels[0] : "walking");
  const motionSelect = h("select", { id: "progress-motion" }, motions.map((m) =>
    h("option", { value: m, selected: m === wanted }, ACTIVITY_CHOICES[m] || `labelled “${m}”`)));
  const metricSelect = h("select", { id: "progress-metric" }, Object.entries(PROGRESS_METRICS).map(([k, label]) =>
    h("option", { value: k, selected: k === (route.query.metric || "peak_swing_flexion_deg") }, label)));
  const plot = h("div", { class: "plot", id: "progress-plot", role: "img", "aria-label": "Metric by session date" });
  const tableSlot = h("div", { "aria-live": "polite" });
  const summarySlot = h("div", {});
  // sessions of both legs: their left-right symmetry below (components/symmetry.js)
  const symSlot = sessions.some((s) => s.side === "both")
    ? h("section", { class: "card", id: "symmetry-progress", "aria-labelledby": "symmetry-progress-title" }) : null;

  async function refresh() {
    try {
      const res = await api.progress(athlete.id, motionSelect.value, metricSelect.value);
      const label = PROGRESS_METRICS[metricSelect.value];
      const points = res.points || [];
      if (!points.length) {
        plot.hidden = true;
        mount(summarySlot);
        mount(tableSlot, h("p", { class: "empty" }, `No processed recordings with ${motionSelect.selectedOptions[0]?.textContent || motionSelect.value} and this metric yet.`));
        return;
      }
      plot.hidden = false;
      draw(plot, progressFigure(points, label));
      const sorted = [...points].sort((a, b) => String(a.date).localeCompare(String(b.date)));
      const first = sorted[0], last = sorted[sorted.length - 1];
      const change = last.mean - first.mean;
      // a trend needs two session dates (two recordings of one day are not a change over time)
      const nSessions = new Set(sorted.map((p) => p.session_id)).size;
      mount(summarySlot, String(first.date) !== String(last.date) ? h("p", { class: "trend", id: "progress-trend" },
        `Latest (${date(last.date)}): `, h("strong", {}, num(last.mean)), ` · ${change >= 0 ? "▲ +" : "▼ "}${num(change)} since ${date(first.date)} (${nSessions} sessions)`) : null);
      mount(tableSlot, h("table", { class: "table compact", id: "progress-table" },
        h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "Session"), h("th", { scope: "col" }, "Recording"),
          h("th", { scope: "col", class: "num" }, "Mean"), h("th", { scope: "col", class: "num" }, "SD"), h("th", { scope: "col", class: "num" }, "n"))),
        h("tbody", {}, points.map((p) => h("tr", {},
          h("td", {}, h("a", { href: href(`/sessions/${p.session_id}`) }, date(p.date))),
          h("td", {}, h("a", { href: href(`/recordings/${p.recording_id}`) }, `#${p.recording_id} ${p.motion || ""}`)),
          h("td", { class: "num" }, num(p.mean, 2)), h("td", { class: "num" }, num(p.sd, 2)), h("td", { class: "num" }, String(p.n)))))));
      ctx.announce(`${points.length} sessions shown for ${label}`);
    } catch (e) {
      mount(tableSlot, h("p", { class: "form-error" }, `⚠ ${e.message}`));
    }
  }
  motionSelect.addEventListener("change", refresh);
  metricSelect.addEventListener("change", refresh);
  mount(root,
    h("div", { class: "page-head" }, h("div", {}, h("h1", {}, `${athlete.name}: progress`),
      h("p", { class: "lede" }, "Per-stride metrics of each session: mean ± SD over the strides (or repetitions) of each recording's bouts of that activity, whatever the recording was labelled."))),
    h("section", { class: "card" },
      h("div", { class: "inline-form" }, h("label", { for: "progress-motion" }, "Motion"), motionSelect,
        h("label", { for: "progress-metric" }, "Metric"), metricSelect, summarySlot),
      plot, tableSlot),
    symSlot);
  await refresh();
  if (symSlot) await mountSymmetryProgress(symSlot, { athleteId: athlete.id, motionSelect, metricSelect });
}
