// Modal dialogs (<dialog>): a confirmation that names what is deleted, optionally asking
// the user to type a name first, and a small form (e.g. a new password).
import { h } from "../dom.js";

function openDialog(dialog) {
  document.body.append(dialog);
  dialog.addEventListener("close", () => dialog.remove());
  dialog.showModal();
}

/**
 * Ask before doing something that cannot be undone. `requireText`: the confirm button stays
 * disabled until exactly this text is typed. `action()` runs on confirm; its error is shown in
 * the dialog (which stays open). Resolves to true when the action ran, false when cancelled.
 */
export function confirmDialog({ title, message, confirmLabel = "Delete", requireText = null, action }) {
  return new Promise((resolve) => {
    let done = false;
    const err = h("p", { class: "form-error", role: "alert", hidden: true });
    const typed = requireText === null ? null : h("input", { id: "confirm-text", autocomplete: "off", spellcheck: "false" });
    const confirm = h("button", { type: "submit", class: "btn btn-danger", id: "confirm-yes", disabled: requireText !== null }, confirmLabel);
    const cancel = h("button", { type: "button", class: "btn", id: "confirm-no" }, "Cancel");
    const form = h("form", { method: "dialog", class: "form" },
      h("h2", { id: "confirm-title" }, title),
      h("p", { id: "confirm-message" }, message),
      typed ? h("div", { class: "field" }, h("label", { for: "confirm-text" }, "Type ", h("strong", {}, requireText), " to confirm"), typed) : null,
      err,
      h("div", { class: "button-row" }, cancel, confirm));
    const dialog = h("dialog", { class: "dialog", id: "confirm-dialog", "aria-labelledby": "confirm-title" }, form);
    if (typed) typed.addEventListener("input", () => { confirm.disabled = typed.value.trim() !== requireText.trim(); });
    cancel.addEventListener("click", () => dialog.close());
    dialog.addEventListener("close", () => { if (!done) resolve(false); });
    form.addEventListener("submit", async (ev) => {
      ev.preventDefault();
      if (confirm.disabled) return;
      confirm.disabled = true;
      err.hidden = true;
      try {
        await action();
        done = true;
        dialog.close();
        resolve(true);
      } catch (e) {
        err.textContent = `⚠ ${e.message}`;
        err.hidden = false;
        confirm.disabled = false;
      }
    });
    openDialog(dialog);
    (typed || cancel).focus();
  });
}

/**
 * A small form in a dialog: `fields` [{id, label, type, autocomplete}]; `submit(values)` runs on
 * submit (its error stays in the dialog). Resolves to true when submitted, false when cancelled.
 * `check(values)`: a message when the values are not acceptable yet, else "".
 */
export function formDialog({ id, title, fields, submitLabel, submit, check = () => "" }) {
  return new Promise((resolve) => {
    let done = false;
    const inputs = fields.map((f) => h("input", { id: f.id, type: f.type || "text", autocomplete: f.autocomplete || "off", required: true }));
    const err = h("p", { class: "form-error", role: "alert", hidden: true });
    const cancel = h("button", { type: "button", class: "btn" }, "Cancel");
    const form = h("form", { method: "dialog", class: "form", novalidate: true },
      h("h2", { id: `${id}-title` }, title),
      fields.map((f, i) => h("div", { class: "field" }, h("label", { for: f.id }, f.label), inputs[i])),
      err,
      h("div", { class: "button-row" }, cancel, h("button", { type: "submit", class: "btn btn-primary" }, submitLabel)));
    const dialog = h("dialog", { class: "dialog", id, "aria-labelledby": `${id}-title` }, form);
    cancel.addEventListener("click", () => dialog.close());
    dialog.addEventListener("close", () => { if (!done) resolve(false); });
    form.addEventListener("submit", async (ev) => {
      ev.preventDefault();
      const values = Object.fromEntries(fields.map((f, i) => [f.id, inputs[i].value]));
      const problem = check(values);
      const fail = (message) => { err.textContent = `⚠ ${message}`; err.hidden = false; };
      if (problem) { fail(problem); return; }
      try {
        await submit(values);
        done = true;
        dialog.close();
        resolve(true);
      } catch (e) { fail(e.message); }
    });
    openDialog(dialog);
    inputs[0].focus();
  });
}
