// Quality reports (calibration, sensor health): the few numbers a coach checks, then all of them.
import { h } from "../dom.js";
import { coachMessage } from "../coach.js";
import { num } from "../format.js";

const QUALITY_HEADLINES = [
  ["status", "Overall"],
  ["confidence_label", "Confidence"],
  ["still.thigh_gyr_rms_deg_s", "Still: thigh movement (°/s RMS)"],
  ["still.shank_gyr_rms_deg_s", "Still: shank movement (°/s RMS)"],
  ["aa.range_deg", "AA: amplitude (°)"],
  ["aa.axis_consistency", "AA: axis consistency"],
  ["aa.moving_fraction", "AA: time moving"],
  ["hinge_fit_rms_deg_s", "How well the motion fits a hinge knee (°/s RMS, lower is better)"],
  ["flexion_axes_refined.turned_deg.thigh", "Thigh axis refined by the trial's motion (°)"],
  ["flexion_axes_refined.turned_deg.shank", "Shank axis refined by the trial's motion (°)"],
];

function getPath(obj, path) {
  return path.split(".").reduce((o, k) => (o && typeof o === "object" ? o[k] : undefined), obj);
}

function fmtValue(v) {
  if (v === null || v === undefined) return "–";
  if (Array.isArray(v)) return v.map(fmtValue).join(", ");
  if (typeof v === "number") return Number.isInteger(v) ? String(v) : num(v, Math.abs(v) < 10 ? 3 : 1);
  if (typeof v === "boolean") return v ? "yes" : "no";
  return String(v);
}

/** Flatten a nested dict into [["still thigh gyr rms deg s", "0.197"], ...] (pure). */
export function flattenQuality(quality) {
  const rows = [];
  const walk = (obj, prefix) => {
    for (const [k, v] of Object.entries(obj)) {
      const key = prefix ? `${prefix} ${k}` : k;
      if (v && typeof v === "object" && !Array.isArray(v)) walk(v, key);
      else rows.push([key.replace(/_/g, " "), fmtValue(v)]);
    }
  };
  walk(quality, "");
  return rows;
}

const STATUS_WORDS = { ok: "✓ Good", warning: "⚠ Check it", warn: "⚠ Check it", failed: "✕ Failed", poor: "⚠ Poor" };

/** Quality report: the few numbers a coach checks and its warnings in words, then every raw value
 * behind a closed "Details" toggle. */
export function qualityList(quality) {
  if (!quality || typeof quality !== "object") return h("p", { class: "muted" }, "No quality report.");
  const headline = QUALITY_HEADLINES.map(([path, label]) => [label, getPath(quality, path)]).filter(([, v]) => v !== undefined && v !== null);
  const all = flattenQuality(quality);
  const kv = (rows, cls = "kv") => h("dl", { class: cls }, rows.flatMap(([k, v]) => [h("dt", {}, k), h("dd", {}, typeof v === "string" ? v : fmtValue(v))]));
  const warnings = Array.isArray(quality.warnings) ? quality.warnings : [];
  return h("div", { class: "quality" },
    headline.length ? kv(headline.map(([k, v]) => [k, k === "Overall" ? STATUS_WORDS[v] || `⚠ ${v}` : fmtValue(v)]))
      : h("p", { class: "muted" }, "No summary for this check: its values are in the details."),
    warnings.length ? h("ul", { class: "reference-warnings" }, warnings.map((w) => h("li", {}, "⚠ ", coachMessage(w)))) : null,
    h("details", { class: "raw-details" }, h("summary", {}, `Details: all ${all.length} values`), kv(all, "kv kv-raw")));
}
