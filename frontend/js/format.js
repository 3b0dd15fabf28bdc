// Formatting and small pure helpers shared by the views.
import { h } from "./dom.js";

/** "12.3" for numbers, "–" for missing values. */
export function num(value, digits = 1) {
  return typeof value === "number" && Number.isFinite(value) ? value.toFixed(digits) : "–";
}

/** "62.1 ± 3.4" (or just the mean when the SD is missing). */
export function meanSd(mean, sd, digits = 1) {
  if (typeof mean !== "number" || !Number.isFinite(mean)) return "–";
  return typeof sd === "number" && Number.isFinite(sd) ? `${num(mean, digits)} ± ${num(sd, digits)}` : num(mean, digits);
}

export function duration(seconds) {
  if (typeof seconds !== "number" || !Number.isFinite(seconds)) return "–";
  if (seconds < 60) return `${seconds.toFixed(1)} s`;
  const m = Math.floor(seconds / 60);
  return `${m} min ${Math.round(seconds - 60 * m)} s`;
}

export function bytes(n) {
  if (typeof n !== "number") return "–";
  if (n < 1024) return `${n} B`;
  if (n < 1024 ** 2) return `${(n / 1024).toFixed(1)} kB`;
  return `${(n / 1024 ** 2).toFixed(1)} MB`;
}

export function date(iso) {
  if (!iso) return "–";
  const d = new Date(iso.length === 10 ? `${iso}T00:00:00` : iso);
  if (Number.isNaN(d.getTime())) return iso;
  return d.toLocaleDateString(undefined, { year: "numeric", month: "short", day: "numeric" });
}

export const ROLE_LABELS = { still: "Still standing", aa: "AA rotation", trial: "Trial", continuous: "Continuous" };

/** Status of a recording as icon + words; colour only reinforces it. */
export function statusInfo(rec) {
  switch (rec.status) {
    case "queued": return { icon: "◷", text: "Queued", cls: "queued" };
    case "processing": return { icon: "⟳", text: `Processing ${Math.round(rec.progress_pct || 0)} %`, cls: "processing" };
    case "done": return { icon: "✓", text: "Done", cls: "done" };
    case "failed": return { icon: "✕", text: "Failed", cls: "failed" };
    default: return { icon: "?", text: String(rec.status || "unknown"), cls: "unknown" };
  }
}

export function statusBadge(rec) {
  const s = statusInfo(rec);
  return h("span", { class: `badge badge-${s.cls}`, "data-status": rec.status },
    h("span", { class: "badge-icon", "aria-hidden": "true" }, s.icon), " ", s.text);
}

/** Progress bar with the percentage written out (never a bar alone). */
export function progressBar(pct, label = "Processing") {
  const value = Math.max(0, Math.min(100, Math.round(pct || 0)));
  return h("div", { class: "progress" },
    h("div", { class: "progress-track", role: "progressbar", "aria-valuemin": 0, "aria-valuemax": 100,
      "aria-valuenow": value, "aria-label": label },
      h("div", { class: "progress-fill", style: `width:${value}%` })),
    h("span", { class: "progress-text" }, `${value} %`));
}

/** Guess a recording's role and motion from its file name ("aa.csv" -> aa). */
export function guessFromFilename(name) {
  const base = String(name).toLowerCase().replace(/\.[a-z0-9]+$/, "");
  const tokens = base.split(/[^a-z0-9]+/).filter(Boolean);
  if (tokens.includes("still") || tokens.includes("static") || tokens.includes("stand")) return { role: "still", motion: "still" };
  if (tokens.includes("aa") || tokens.includes("abduction")) return { role: "aa", motion: "aa" };
  if (tokens.includes("continuous")) return { role: "continuous", motion: "continuous" };
  const known = ["walking", "jogging", "running", "squats", "jumps", "cycling", "stairs"];
  const motion = tokens.find((t) => known.includes(t)) || tokens.filter((t) => !["thigh", "shank", "imu", "left", "right"].includes(t))[0] || "";
  return { role: "trial", motion };
}

/** Is this file a reference (mocap) angle for another file? "walking_truth.csv" -> "walking". */
export function referenceTarget(name) {
  const m = /^(.*?)[_-](truth|reference|mocap|ref)\.csv$/i.exec(String(name));
  return m ? m[1] : null;
}

/** Knee angle series helpers (pure). */
export function meanAndSd(values) {
  const xs = values.filter((v) => typeof v === "number" && Number.isFinite(v));
  if (!xs.length) return { mean: NaN, sd: NaN };
  const mean = xs.reduce((a, b) => a + b, 0) / xs.length;
  const variance = xs.length > 1 ? xs.reduce((a, b) => a + (b - mean) ** 2, 0) / (xs.length - 1) : 0;
  return { mean, sd: Math.sqrt(variance) };
}

/** A message that names a file by a path: show only the file's name (the server sends the names files were uploaded as). */
export function cleanMessage(message) {
  return String(message ?? "").replace(/(?:\/[^\s/:'"]+)+\/([^\s/:'"]+)/g, (m, base) => base);
}
