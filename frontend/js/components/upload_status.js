// What happens to an upload after it is sent, shown honestly in the upload list: uploading,
// waiting, processing, done (a link to the recording) or failed (the server's reason); a file
// of several sensors offers its sensors in two pickers (thigh, shank) and tries again with the
// choice, which is remembered on this device (localStorage, per file format + set of sensors)
// and preselected next time.
import { request } from "../api.js";
import { h } from "../dom.js";
import { cleanMessage, ROLE_LABELS } from "../format.js";
import { href } from "../router.js";

const POLL_MS = 1000;
const CHOICE_PREFIX = "kneetrack.sensor-choice:";
const THIGH_WORDS = ["thigh", "femur", "upper", "upleg", "oberschenkel"];
const SHANK_WORDS = ["shank", "tibia", "lower", "lowleg", "shin", "calf", "unterschenkel"];

/** The storage key of a choice: the file's format and its set of sensors (pure). */
export function choiceKey(format, labels) {
  return `${CHOICE_PREFIX}${format || "?"}:${[...labels].sort().join("|")}`;
}

/** The remembered {thigh, shank} for this format + sensors, or null. */
export function rememberedChoice(format, labels, storage = window.localStorage) {
  try {
    const v = JSON.parse(storage.getItem(choiceKey(format, labels)) || "null");
    return v && labels.includes(v.thigh) && labels.includes(v.shank) && v.thigh !== v.shank ? v : null;
  } catch { return null; }
}

export function rememberChoice(format, labels, choice, storage = window.localStorage) {
  try { storage.setItem(choiceKey(format, labels), JSON.stringify({ thigh: choice.thigh, shank: choice.shank })); } catch { /* private mode */ }
}

/** "left", "right" or null: the leg a sensor's label names (LFemur, femur_r_imu, Right Ankle) (pure). */
export function labelSide(label) {
  const tokens = String(label).replace(/^([LR])(?=[A-Z])/, "$1 ").replace(/([a-z])([A-Z])/g, "$1 $2")
    .toLowerCase().split(/[^a-z0-9]+/);
  if (tokens.includes("l") || tokens.includes("left")) return "left";
  if (tokens.includes("r") || tokens.includes("right")) return "right";
  return null;
}

function score(label, words, side) {
  const word = words.some((w) => String(label).toLowerCase().includes(w)) ? 2 : 0;
  const leg = labelSide(label);
  return word + (leg === side ? 1 : leg ? -1 : 0);
}

/** The choice to preselect (pure but for storage): the remembered one, else a guess from the labels' words and the leg. */
export function initialChoice(format, labels, side, storage = window.localStorage) {
  const kept = rememberedChoice(format, labels, storage);
  if (kept) return kept;
  const best = (words, not) => [...labels].filter((l) => l !== not)
    .sort((a, b) => score(b, words, side) - score(a, words, side))[0];
  const thigh = best(THIGH_WORDS, null);
  return { thigh, shank: best(SHANK_WORDS, thigh) };
}

/** An uploaded item's state from its recordings (pure): processing until each is done or failed. */
export function itemState(recordings) {
  if (recordings.some((r) => r.status === "queued" || r.status === "processing")) return "processing";
  return recordings.some((r) => r.status === "failed") ? "failed" : "done";
}

const sleep = (ms) => new Promise((resolve) => { setTimeout(resolve, ms); });

/** Follow the item's recordings until none is pending (or `alive()` says the panel is gone). */
export async function watchItem(item, onChange, alive) {
  while (alive() && item.state === "processing") {
    await sleep(POLL_MS);
    if (!alive()) return;
    item.recordings = await Promise.all(item.recordings.map((r) => request("GET", `/api/recordings/${r.id}`).catch(() => r)));
    item.state = itemState(item.recordings);
    onChange(item);
  }
}

/** Process the item's recordings that asked for the sensors again with the coach's choice. */
export async function retryWithSensors(item, choice) {
  const asking = item.recordings.filter((r) => r.status === "failed" && r.sensor_labels);
  rememberChoice(asking[0].sensor_format, asking[0].sensor_labels, choice);
  for (const r of asking) {
    await request("POST", `/api/recordings/${r.id}/reprocess`,
      { json: { method: r.method, reader_options: { columns: { thigh: choice.thigh, shank: choice.shank } } } });
    Object.assign(r, { status: "queued", error: null, sensor_labels: null });
  }
  item.state = "processing";
}

function sensorPickers(item, base, onRetry) {
  const asking = item.recordings.find((r) => r.status === "failed" && r.sensor_labels);
  const labels = asking.sensor_labels;
  const choice = item.sensorChoice || initialChoice(asking.sensor_format, labels, item.side);
  item.sensorChoice = choice;
  const problem = h("p", { class: "form-error", role: "alert", hidden: choice.thigh !== choice.shank }, "Choose two different sensors.");
  const button = h("button", { type: "button", class: "btn btn-small btn-primary", id: `${base}-retry`, disabled: choice.thigh === choice.shank }, "Try again");
  const picker = (seg, text) => {
    const el = h("select", { id: `${base}-${seg}-sensor` }, labels.map((l) => h("option", { value: l, selected: l === choice[seg] }, l)));
    el.addEventListener("change", () => {
      choice[seg] = el.value;
      button.disabled = choice.thigh === choice.shank;
      problem.hidden = !button.disabled;
    });
    return h("div", { class: "item-field" }, h("label", { for: el.id }, text), el);
  };
  button.addEventListener("click", () => onRetry(item, { ...choice }));
  return h("div", { class: "item-fields sensor-choice" }, picker("thigh", "Thigh sensor"), picker("shank", "Shank sensor"), button, problem);
}

function recordingLinks(item) {
  return h("span", { class: "item-recordings" }, item.recordings.length > 1 ? " Recordings " : " Recording ",
    ...item.recordings.flatMap((r, k) => [k ? " and " : "", h("a", { href: href(`/recordings/${r.id}`) }, `#${r.id}`)]),
    ` · ${ROLE_LABELS[item.role] || item.role}`);
}

/** The status part of an item row once it is sent. */
export function itemStatusView(item, base, onRetry) {
  if (item.state === "uploading") {
    return h("span", { class: "badge badge-processing" }, "⇪ Uploading ", `${Math.round(item.progressPct)} %`);
  }
  if (item.state === "processing") {
    const running = item.recordings.filter((r) => r.status === "processing");
    const text = running.length ? `⟳ Processing… ${Math.round(Math.min(...running.map((r) => r.progress_pct || 0)))} %` : "◷ Waiting to be processed";
    return h("span", {}, h("span", { class: "badge badge-processing" }, text), recordingLinks(item));
  }
  if (item.state === "done") {
    return h("span", {}, h("span", { class: "badge badge-done" }, "✓ Done"), recordingLinks(item));
  }
  const failed = item.recordings.filter((r) => r.status === "failed");
  return h("div", {},
    h("span", { class: "badge badge-failed" }, "✕ Processing failed"), recordingLinks(item),
    ...failed.slice(0, 1).map((r) => h("p", { class: "form-error file-error", role: "alert" }, "⚠ ", cleanMessage(r.error || "Processing failed."))),
    failed.some((r) => r.sensor_labels) ? sensorPickers(item, base, onRetry) : null);
}

/**
 * The Thigh / Shank pickers for one failed recording of several sensors (its own page), or null when it
 * asks for nothing; `onRetried()` once it is queued again with the choice.
 */
export function recordingSensorChoice(rec, side, onRetried) {
  if (rec.status !== "failed" || !rec.sensor_labels) return null;
  const item = { recordings: [{ ...rec }], side, role: rec.role, state: "failed" };
  const error = h("p", { class: "form-error", role: "alert", hidden: true });
  return h("div", {}, sensorPickers(item, `recording-${rec.id}`, async (it, choice) => {
    try { await retryWithSensors(it, choice); onRetried(); } catch (e) { error.textContent = `⚠ ${cleanMessage(e.message)}`; error.hidden = false; }
  }), error);
}
