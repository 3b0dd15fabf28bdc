// The upload panel: drag-and-drop (or choose) one file per recording, or a
// thigh + shank pair; role, motion, leg side and method per recording; the
// server's error is shown next to the file it concerns.
import { api } from "../api.js";
import { h, mount } from "../dom.js";
import { bytes, cleanMessage, guessFromFilename, referenceTarget, ROLE_LABELS } from "../format.js";
import { defaultMethod, methodOptions } from "../methods.js";
import { itemStatusView, retryWithSensors, watchItem } from "./upload_status.js";

/**
 * The "method" choices of an upload (pure): the methods that can run in this session — one that needs the
 * still + AA calibration only once the session has it — and all of them at once to compare when more than one can.
 */
export function uploadMethodOptions(methods, calibrated = true) {
  const usable = (methods || []).filter((m) => calibrated || !m.needs_calibration);
  const options = methodOptions(usable);
  if (usable.length > 1) options.both = usable.length === 2 ? "Both (to compare)" : "All (to compare)";
  return options;
}

/** Why a method is not offered (pure): "" when every method can run. */
export function methodsNote(methods, calibrated) {
  const waiting = calibrated ? [] : (methods || []).filter((m) => m.needs_calibration);
  return waiting.map((m) => `${m.label} needs the still-standing and AA recordings of this session: upload them first.`).join(" ");
}

/** Whether a session's still + AA calibration is there (pure). */
export function sessionCalibrated(session) {
  return Boolean(session && session.calibration && session.calibration.status === "accepted");
}

let nextItemId = 1;
const SENT_STATES = ["uploading", "processing", "done", "failed"];

/** A pending upload: {files: {file} | {thigh, shank}, role, motion, side, method, reference?}. */
export function makeItem(files, defaults) {
  const first = files.file || files.thigh || files.shank || files.left_thigh;
  const guess = first ? guessFromFilename(first.name) : { role: "trial", motion: "" };
  return { key: nextItemId++, files, role: guess.role, motion: guess.motion, side: defaults.side || "right",
    method: defaults.method, reference: null, state: "pending", error: null, progressPct: 0, recordings: [] };
}

/** Split dropped files into recordings and reference (mocap) files matched by name. */
export function planDroppedFiles(fileList, defaults) {
  const files = [...fileList];
  const refs = files.filter((f) => referenceTarget(f.name));
  const data = files.filter((f) => !referenceTarget(f.name));
  const items = data.map((f) => makeItem({ file: f }, defaults));
  const unmatched = [];
  for (const ref of refs) {
    const target = referenceTarget(ref.name).toLowerCase();
    const item = items.find((it) => it.files.file.name.toLowerCase().replace(/\.[a-z0-9]+$/, "") === target);
    if (item) item.reference = ref; else unmatched.push(ref);
  }
  return { items, unmatched };
}

/** Form data for one item, as the API expects (file OR thigh + shank). */
export function itemFormData(item, method = item.method) {
  const form = new FormData();
  if (item.files.file) form.append("file", item.files.file);
  else if (item.files.left_thigh) FOUR_SENSORS.forEach(([role]) => form.append(role, item.files[role]));
  else { form.append("thigh", item.files.thigh); form.append("shank", item.files.shank); }
  form.append("role", item.role);
  form.append("motion", item.motion || item.role);
  form.append("side", item.side);
  form.append("method", method);
  form.append("format", "auto");
  return form;
}

// ---- both legs (a session whose leg is "both"): four sensor files, one per field (docs/api.md, "Both legs")
export const FOUR_SENSORS = [["left_thigh", "Left thigh"], ["left_shank", "Left shank"], ["right_thigh", "Right thigh"], ["right_shank", "Right shank"]];

/** The file names and total size of an item's files (pure). */
export function itemFiles(item) {
  const list = item.files.file ? [item.files.file] : item.files.left_thigh ? FOUR_SENSORS.map(([r]) => item.files[r]) : [item.files.thigh, item.files.shank];
  return { names: list.map((f) => f.name).join(" + "), size: list.reduce((n, f) => n + f.size, 0) };
}

function fourSensorZones(state, defaults, render) {
  state.four = state.four || {};
  return h("div", { class: "pair-zones four-zones" }, FOUR_SENSORS.map(([role, label]) => dropzone({ id: `drop-${role}`, multiple: false,
    title: state.four[role] ? `${label}: ${state.four[role].name}` : `Drop the ${label.toLowerCase()} sensor file`,
    hint: state.four[role] ? bytes(state.four[role].size) : `The file recorded by the ${label.toLowerCase()} IMU.`,
    onFiles: (files) => {
      state.four[role] = files[0];
      if (FOUR_SENSORS.every(([r]) => state.four[r])) { state.items.push(makeItem({ ...state.four }, defaults)); state.four = {}; }
      render();
    } })));
}
// ---- end of both legs

function select(id, options, value, onChange) {
  const el = h("select", { id }, Object.entries(options).map(([v, text]) =>
    h("option", { value: v, selected: v === value }, text)));
  el.addEventListener("change", () => onChange(el.value));
  return el;
}

function dropzone({ id, title, hint, multiple, onFiles }) {
  const input = h("input", { id: `${id}-input`, type: "file", multiple, class: "file-input", accept: ".csv,.txt,.bin,.cwa,.sto,.mtb,.zip,.json,.parquet,*/*" });
  input.addEventListener("change", () => { if (input.files.length) onFiles(input.files); input.value = ""; });
  const zone = h("div", { id, class: "dropzone" },
    h("div", { class: "dropzone-icon", "aria-hidden": "true" }, "⇪"),
    h("p", { class: "dropzone-title" }, title),
    h("p", { class: "hint" }, hint),
    h("label", { class: "btn file-button" }, multiple ? "Choose files…" : "Choose file…", input));
  for (const type of ["dragenter", "dragover"]) {
    zone.addEventListener(type, (ev) => { ev.preventDefault(); zone.classList.add("dragging"); });
  }
  for (const type of ["dragleave", "drop"]) {
    zone.addEventListener(type, (ev) => { ev.preventDefault(); zone.classList.remove("dragging"); });
  }
  zone.addEventListener("drop", (ev) => { if (ev.dataTransfer && ev.dataTransfer.files.length) onFiles(ev.dataTransfer.files); });
  return zone;
}

/**
 * Build the upload panel for a session. `methods` is GET /api/methods' list; `onUploaded(item, response)`
 * is called after each accepted upload (202).
 */
export function uploadPanel(session, { methods, onUploaded }) {
  const defaults = { side: session.side || "right", method: defaultMethod(methods) };
  const bothLegs = session.side === "both";
  const state = { mode: "single", items: [], pair: { thigh: null, shank: null }, notice: "", calibrated: sessionCalibrated(session) };
  const methodNote = h("p", { class: "hint", id: "upload-method-note" });
  const itemsSlot = h("div", { class: "upload-items", "aria-live": "polite" });
  const zoneSlot = h("div", { class: "zone-slot" });
  const uploadButton = h("button", { type: "button", class: "btn btn-primary", id: "upload-all", disabled: true }, "Upload");

  function renderZones() {
    if (state.mode === "four") mount(zoneSlot, fourSensorZones(state, defaults, render));
    else if (state.mode === "single") {
      mount(zoneSlot, dropzone({ id: "drop-single", multiple: true, title: "Drop recording files here",
        hint: "One file per recording with both sensors (e.g. still.csv, aa.csv, walking.csv). A matching walking_truth.csv is attached as the reference angle.",
        onFiles: (files) => {
          const { items, unmatched } = planDroppedFiles(files, defaults);
          state.items.push(...items);
          state.notice = unmatched.length ? `No recording matches ${unmatched.map((f) => f.name).join(", ")}; add reference files on the recording's page.` : "";
          render();
        } }));
    } else {
      const slot = (seg) => dropzone({ id: `drop-${seg}`, multiple: false,
        title: state.pair[seg] ? `${seg === "thigh" ? "Thigh" : "Shank"}: ${state.pair[seg].name}` : `Drop the ${seg} sensor file`,
        hint: state.pair[seg] ? bytes(state.pair[seg].size) : `The file recorded by the ${seg} IMU.`,
        onFiles: (files) => {
          state.pair[seg] = files[0];
          if (state.pair.thigh && state.pair.shank) {
            state.items.push(makeItem({ thigh: state.pair.thigh, shank: state.pair.shank }, defaults));
            state.pair = { thigh: null, shank: null };
          }
          render();
        } });
      mount(zoneSlot, h("div", { class: "pair-zones" }, slot("thigh"), slot("shank")));
    }
  }

  function itemRow(item) {
    const { names, size } = itemFiles(item);
    const base = `item-${item.key}`;
    const fileLine = h("div", { class: "item-file" }, h("span", { class: "file-name" }, names), h("span", { class: "muted" }, ` ${bytes(size)}`),
      item.reference ? h("span", { class: "chip" }, "+ reference ", item.reference.name) : null);
    if (SENT_STATES.includes(item.state)) {
      return h("li", { class: `upload-item compact state-${item.state}`, "data-file": names, "data-state": item.state }, fileLine,
        h("div", { class: "item-status", id: `${base}-status` }, itemStatusView(item, base, retry)));
    }
    const offered = uploadMethodOptions(methods, state.calibrated);
    if (!(item.method in offered)) item.method = defaults.method;
    const labelled = (label, control) => h("div", { class: "item-field" }, h("label", { for: control.id }, label), control);
    const motion = h("input", { id: `${base}-motion`, value: item.motion, placeholder: "walking", size: 10 });
    motion.addEventListener("input", () => { item.motion = motion.value.trim(); });
    return h("li", { class: `upload-item state-${item.state}`, "data-file": names, "aria-describedby": `${base}-status` },
      fileLine,
      h("div", { class: "item-fields" },
        labelled("Role", select(`${base}-role`, ROLE_LABELS, item.role, (v) => { item.role = v; })),
        labelled("Motion", motion),
        labelled("Leg", select(`${base}-side`, bothLegs ? { both: "Both" } : { right: "Right", left: "Left" }, item.side, (v) => { item.side = v; })),
        labelled("Method", select(`${base}-method`, offered, item.method, (v) => { item.method = v; })),
        h("button", { type: "button", class: "btn btn-small btn-ghost item-remove", "aria-label": `Remove ${names}`,
          onclick: () => { state.items = state.items.filter((x) => x !== item); render(); } }, "✕ Remove")),
      h("div", { class: "item-status", id: `${base}-status` },
        item.state === "error" ? h("p", { class: "form-error file-error", role: "alert" }, "⚠ ", names, ": ", item.error) : null));
  }

  function render() {
    renderZones();
    const pending = state.items.filter((it) => it.state === "pending" || it.state === "error");
    uploadButton.disabled = pending.length === 0;
    uploadButton.textContent = pending.length > 1 ? `Upload ${pending.length} recordings` : "Upload";
    const finished = state.items.filter((it) => it.state === "done" || it.state === "failed");
    methodNote.textContent = methodsNote(methods, state.calibrated);
    methodNote.hidden = !methodNote.textContent;
    mount(itemsSlot,
      state.notice ? h("p", { class: "hint" }, state.notice) : null,
      state.items.length ? h("ul", { class: "upload-list" }, state.items.map(itemRow)) : null,
      finished.length ? h("button", { type: "button", class: "btn btn-small btn-ghost", id: "clear-finished",
        onclick: () => { state.items = state.items.filter((it) => !finished.includes(it)); render(); } }, `Clear ${finished.length} finished`) : null);
  }

  async function uploadAll() {
    uploadButton.disabled = true;
    for (const item of state.items.filter((it) => it.state === "pending" || it.state === "error")) {
      item.state = "uploading"; item.error = null; render();
      try {
        // "both" uploads the same files once per method, so they can be compared.
        const names = item.method === "both" ? methods.map((m) => m.name) : [item.method];
        const ids = [];
        for (const [k, method] of names.entries()) {
          const response = await api.uploadRecording(session.id, itemFormData(item, method),
            (f) => { item.progressPct = (100 * (k + f)) / names.length; render(); });
          ids.push({ id: response.id, status: response.status, method });
          onUploaded && onUploaded(item, response);
        }
        item.recordings = ids; item.state = "processing";
        follow(item);
      } catch (e) {
        item.state = "error"; item.error = cleanMessage(e.message);
      }
      render();
    }
  }

  // After the upload: the item follows its recordings to done or failed (never "uploaded" alone).
  function follow(item) {
    watchItem(item, async (it) => {
      if (it.state === "done" && ["still", "aa"].includes(it.role) && !state.calibrated) {
        state.calibrated = sessionCalibrated(await api.getSession(session.id).catch(() => null));
      }
      render();
    }, () => panel.isConnected);
  }

  async function retry(item, choice) {
    try { await retryWithSensors(item, choice); } catch (e) { item.recordings[0].error = cleanMessage(e.message); }
    render();
    follow(item);
  }
  uploadButton.addEventListener("click", uploadAll);

  const modeName = `upload-mode-${session.id}`;
  const modeRadio = (value, label) => {
    const input = h("input", { type: "radio", name: modeName, id: `${modeName}-${value}`, value, checked: state.mode === value });
    input.addEventListener("change", () => { state.mode = value; render(); });
    return h("label", { class: "radio", for: `${modeName}-${value}` }, input, " ", label);
  };
  render();
  const panel = h("section", { class: "card", "aria-labelledby": "upload-title", id: "upload" },
    h("h2", { id: "upload-title" }, "Add recordings"),
    h("fieldset", { class: "segmented" }, h("legend", {}, "Files"),
      modeRadio("single", "One file per recording"), bothLegs ? modeRadio("four", "Four sensor files (both legs)") : modeRadio("pair", "Thigh + shank pair")),
    zoneSlot, itemsSlot,
    h("div", { class: "form-actions" }, uploadButton,
      h("p", { class: "hint" }, "Upload a still and an AA recording first: trials then use the session's calibration."), methodNote));
  return panel;
}
