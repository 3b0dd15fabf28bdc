// Quality reports (calibration, sensor health): the few numbers a coach checks, then all of them.
import { h } from "../dom.js";
import { num } from "../format.js";

const QUALITY_HEADLINES = [
  ["status", "Overall"],
  ["still.thigh_gyr_rms_deg_s", "Still: thigh movement (°/s RMS)"],
  ["still.shank_gyr_rms_deg_s", "Still: shank movement (°/s RMS)"],
  ["aa.range_deg", "AA: amplitude (°)"],
  ["aa.axis_consistency", "AA: axis consistency"],
  ["aa.moving_fraction", "AA: time moving"],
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

/** Quality report: the few numbers a coach checks, then everything in a disclosure. */
export function qualityList(quality) {
  if (!quality || typeof quality !== "object") return h("p", { class: "muted" }, "No quality report.");
  const headline = QUALITY_HEADLINES.map(([path, label]) => [label, getPath(quality, path)]).filter(([, v]) => v !== undefined);
  const all = flattenQuality(quality);
  const kv = (rows) => h("dl", { class: "kv" }, rows.flatMap(([k, v]) => [h("dt", {}, k), h("dd", {}, typeof v === "string" ? v : fmtValue(v))]));
  if (!headline.length) return kv(all);
  return h("div", { class: "quality" }, kv(headline.map(([k, v]) => [k, k === "Overall" ? `${v === "ok" ? "✓" : "⚠"} ${v}` : fmtValue(v)])),
    h("details", {}, h("summary", {}, `All ${all.length} values`), kv(all)));
}
