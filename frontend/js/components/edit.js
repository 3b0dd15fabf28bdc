// "Edit…" for an athlete, a session or a recording: a dialog with the record's fields, sending
// only what the coach changed (PATCH). What the change means (a new leg reprocesses the
// session, a new motion label analyses the recording again) is said before saving.
import { api } from "../api.js";
import { h } from "../dom.js";

const SIDES = [["right", "Right leg"], ["left", "Left leg"], ["both", "Both legs"]];

/** The fields of each kind of record: [key, label, kind, options]. */
export const EDITABLE = {
  athlete: [["name", "Name", "text"], ["side", "Usual leg (new sessions start with it)", "select", SIDES], ["notes", "Notes", "textarea"]],
  session: [["date", "Date", "date"], ["side", "Leg", "select", SIDES], ["notes", "Notes", "textarea"]],
  recording: [["motion", "Motion (e.g. walking, running, squats)", "text"], ["notes", "Notes", "textarea"]],
};

const NOTICE = {
  session: { side: "Changing the leg calibrates the session again and processes every recording again." },
  recording: { motion: "A new motion label analyses this recording again (the uploaded file stays as it is)." },
};

/** The fields whose value differs from the record's (pure). */
export function changedFields(record, values) {
  const out = {};
  for (const [key, value] of Object.entries(values)) {
    const before = record[key] === null || record[key] === undefined ? "" : String(record[key]);
    if (value.trim() !== before.trim()) out[key] = value.trim();
  }
  return out;
}

function control(id, kind, options, value) {
  if (kind === "textarea") return h("textarea", { id, rows: 3, maxlength: 10000 }, value);
  if (kind === "select") return h("select", { id }, options.map(([v, label]) => h("option", { value: v, selected: v === value }, label)));
  return h("input", { id, type: kind, value, autocomplete: "off", required: kind !== "text" || id.endsWith("name") });
}

const SAVE = { athlete: api.updateAthlete, session: api.updateSession, recording: api.updateRecording };

/** Open the dialog; resolves to the updated record, or null when cancelled or unchanged. */
export function editDialog(kind, record) {
  return new Promise((resolve) => {
    let result = null;
    const fields = EDITABLE[kind];
    const inputs = fields.map(([key, , type, options]) => control(`edit-${key}`, type, options, record[key] ?? ""));
    const notice = h("p", { class: "hint", id: "edit-notice", hidden: true });
    const err = h("p", { class: "form-error", role: "alert", hidden: true });
    const values = () => Object.fromEntries(fields.map(([key], i) => [key, inputs[i].value]));
    const showNotice = () => {
      const lines = Object.keys(changedFields(record, values())).map((k) => (NOTICE[kind] || {})[k]).filter(Boolean);
      notice.textContent = lines.join(" ");
      notice.hidden = !lines.length;
    };
    inputs.forEach((el) => el.addEventListener("input", showNotice));
    const cancel = h("button", { type: "button", class: "btn", id: "edit-cancel" }, "Cancel");
    const form = h("form", { method: "dialog", class: "form", novalidate: true },
      h("h2", { id: "edit-title" }, `Edit ${kind}`),
      fields.map(([key, label], i) => h("div", { class: "field" }, h("label", { for: `edit-${key}` }, label), inputs[i])),
      notice, err,
      h("div", { class: "button-row" }, cancel, h("button", { type: "submit", class: "btn btn-primary", id: "edit-save" }, "Save")));
    const dialog = h("dialog", { class: "dialog", id: "edit-dialog", "aria-labelledby": "edit-title" }, form);
    cancel.addEventListener("click", () => dialog.close());
    dialog.addEventListener("close", () => { dialog.remove(); resolve(result); });
    form.addEventListener("submit", async (ev) => {
      ev.preventDefault();
      const changes = changedFields(record, values());
      if (!Object.keys(changes).length) { dialog.close(); return; }
      if (changes.name === "") { err.textContent = "⚠ The athlete needs a name."; err.hidden = false; return; }
      try {
        result = await SAVE[kind](record.id, changes);
        dialog.close();
      } catch (e) { err.textContent = `⚠ ${e.message}`; err.hidden = false; }
    });
    document.body.append(dialog);
    dialog.showModal();
    inputs[0].focus();
  });
}

/** An "Edit…" button that opens the dialog and calls `onSaved(updated)`. */
export function editButton(kind, record, onSaved) {
  return h("button", { type: "button", class: "btn", id: `edit-${kind}`,
    onclick: async () => { const updated = await editDialog(kind, record); if (updated) onSaved(updated); } }, "Edit…");
}
