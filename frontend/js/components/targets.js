// Targets for the athlete: the coach sets a band for one number of each stride or repetition
// (e.g. peak swing flexion 60–70°, or squat depth ≥ 90°); each one outside it is marked in
// colour on the live page, with an optional beep. Kept in this browser per athlete.
import { h } from "../dom.js";

/** The numbers a target can be set on: which stride kinds have them, and their words. */
export const TARGET_METRICS = {
  peak_swing_flexion_deg: { label: "Peak swing flexion (strides)", short: "swing", kinds: ["gait"] },
  peak_stance_flexion_deg: { label: "Peak stance flexion (strides)", short: "stance", kinds: ["gait"] },
  peak_flexion_deg: { label: "Depth: peak flexion (squats, jumps)", short: "depth", kinds: ["repetition"] },
  range_of_motion_deg: { label: "Range of motion (both)", short: "range", kinds: ["gait", "repetition"] },
};

/** A target from the editor's text fields, or null when it sets no bound (pure). */
export function parseTarget(metric, minText, maxText, sound = false) {
  const parse = (x) => (String(x).trim() === "" ? null : Number(String(x).replace(",", ".")));
  const min = parse(minText), max = parse(maxText);
  if (!(metric in TARGET_METRICS)) return { error: "Choose what the target is on." };
  if ((min !== null && !Number.isFinite(min)) || (max !== null && !Number.isFinite(max))) return { error: "The bounds must be numbers of degrees." };
  if (min === null && max === null) return null;
  if (min !== null && max !== null && min > max) return { error: "The lower bound is above the upper one." };
  return { metric, min, max, sound: !!sound };
}

/** How one stride compares with the target (pure): null when the target does not apply to it. */
export function checkTarget(stride, target) {
  if (!target || !TARGET_METRICS[target.metric]) return null;
  const kind = stride.kind || (typeof stride.peak_swing_flexion_deg === "number" ? "gait" : "repetition");
  if (!TARGET_METRICS[target.metric].kinds.includes(kind)) return null;
  const value = stride[target.metric];
  if (typeof value !== "number") return null;
  const low = target.min !== null && value < target.min;
  const high = target.max !== null && value > target.max;
  return { ok: !low && !high, low, high, value };
}

/** "60–70°", "≥ 90°", "≤ 20°" (pure). */
export function bandText(target) {
  if (!target) return "";
  if (target.min !== null && target.max !== null) return `${target.min}–${target.max}°`;
  return target.min !== null ? `≥ ${target.min}°` : `≤ ${target.max}°`;
}

const key = (athleteId) => `kneetrack.target.${athleteId}`;

export function loadTarget(athleteId) {
  try { return JSON.parse(localStorage.getItem(key(athleteId)) || "null"); } catch { return null; }
}

function saveTarget(athleteId, target) {
  if (target) localStorage.setItem(key(athleteId), JSON.stringify(target));
  else localStorage.removeItem(key(athleteId));
}

let audio = null;
/** A short beep (WebAudio, no file): an off-target stride the athlete can hear on the treadmill. */
export function beep(freqHz = 880, ms = 160) {
  try {
    audio = audio || new AudioContext();
    const osc = audio.createOscillator(), gain = audio.createGain();
    osc.frequency.value = freqHz;
    gain.gain.value = 0.2;
    osc.connect(gain).connect(audio.destination);
    osc.start();
    osc.stop(audio.currentTime + ms / 1000);
  } catch { /* no audio output: the colour still says it */ }
}

/** The target editor: `onChange(target|null)` when the coach sets or clears it. */
export function targetEditor(athleteId, onChange) {
  const current = loadTarget(athleteId);
  const metric = h("select", { id: "target-metric" }, Object.entries(TARGET_METRICS).map(([k, m]) =>
    h("option", { value: k, selected: current ? current.metric === k : k === "peak_swing_flexion_deg" }, m.label)));
  const min = h("input", { id: "target-min", inputmode: "decimal", size: 4, value: current && current.min !== null ? String(current.min) : "", "aria-label": "At least (degrees)" });
  const max = h("input", { id: "target-max", inputmode: "decimal", size: 4, value: current && current.max !== null ? String(current.max) : "", "aria-label": "At most (degrees)" });
  const sound = h("input", { type: "checkbox", id: "target-sound", checked: !!(current && current.sound) });
  const err = h("p", { class: "form-error", role: "alert", hidden: true });
  const summary = h("span", { id: "target-summary" }, current ? `${TARGET_METRICS[current.metric].short} ${bandText(current)}` : "none");
  const apply = (target) => {
    saveTarget(athleteId, target);
    summary.textContent = target ? `${TARGET_METRICS[target.metric].short} ${bandText(target)}` : "none";
    onChange(target);
  };
  const form = h("form", { class: "target-form", id: "target-form", novalidate: true },
    h("label", { for: "target-metric" }, "On"), metric,
    h("label", { for: "target-min" }, "from"), min, h("label", { for: "target-max" }, "to"), max, h("span", {}, "°"),
    h("label", { class: "check" }, sound, " beep when outside"),
    h("button", { type: "submit", class: "btn", id: "target-set" }, "Set target"),
    h("button", { type: "button", class: "btn", id: "target-clear", onclick: () => { min.value = ""; max.value = ""; err.hidden = true; apply(null); } }, "Clear"),
    err);
  form.addEventListener("submit", (ev) => {
    ev.preventDefault();
    const t = parseTarget(metric.value, min.value, max.value, sound.checked);
    if (t && t.error) { err.textContent = `⚠ ${t.error}`; err.hidden = false; return; }
    err.hidden = true;
    apply(t);
  });
  return h("details", { class: "targets", id: "targets" }, h("summary", {}, "Target for the athlete: ", summary), form);
}
