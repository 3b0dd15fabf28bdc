// Athletes list (search, create) and one athlete's page (sessions, create session).
import { api } from "../api.js";
import { can } from "../auth.js";
import { calibrationText } from "../components/calibration.js";
import { confirmDialog } from "../components/dialog.js";
import { editButton } from "../components/edit.js";
import { h, mount } from "../dom.js";
import { date } from "../format.js";
import { href } from "../router.js";

/** Table of athletes (pure). */
export function athleteTable(athletes, { searching = false } = {}) {
  if (!athletes.length) {
    const add = can("write") ? ", or add the athlete with the form on the right" : "";
    return h("p", { class: "empty" }, searching ? `No athletes match. Check the spelling${add}.`
      : can("write") ? "No athletes yet. Add the first one with the form on the right." : "No athletes yet.");
  }
  return h("table", { class: "table", "aria-label": "Athletes" },
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "Name"), h("th", { scope: "col" }, "Side"),
      h("th", { scope: "col", class: "num" }, "Sessions"), h("th", { scope: "col" }, "Notes"), h("th", { scope: "col" }, "Added"))),
    h("tbody", {}, athletes.map((a) => h("tr", {},
      h("td", {}, h("a", { href: href(`/athletes/${a.id}`), class: "strong-link" }, a.name)),
      h("td", {}, a.side || "–"),
      h("td", { class: "num" }, String(a.n_sessions ?? 0)),
      h("td", { class: "muted" }, a.notes || ""),
      h("td", {}, date(a.created_at))))));
}

/** Table of sessions (pure). */
export function sessionTable(sessions) {
  if (!sessions.length) return h("p", { class: "empty" }, "No sessions yet. Create the first one with the form.");
  const sorted = [...sessions].sort((a, b) => String(b.date).localeCompare(String(a.date)));
  return h("table", { class: "table", "aria-label": "Sessions" },
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "Date"), h("th", { scope: "col" }, "Side"),
      h("th", { scope: "col", class: "num" }, "Recordings"), h("th", { scope: "col" }, "Calibration"),
      h("th", { scope: "col" }, "Notes"), h("th", { scope: "col" }, h("span", { class: "visually-hidden" }, "Actions")))),
    h("tbody", {}, sorted.map((s) => h("tr", {},
      h("td", {}, h("a", { href: href(`/sessions/${s.id}`), class: "strong-link" }, date(s.date))),
      h("td", {}, s.side || "–"),
      h("td", { class: "num" }, String(s.n_recordings ?? (s.recordings || []).length)),
      h("td", {}, calibrationText(s.calibration)),
      h("td", { class: "muted" }, s.notes || ""),
      h("td", { class: "actions" }, can("live") ? h("a", { class: "btn btn-small", href: href(`/sessions/${s.id}/live`) }, "Live") : null)))));
}

function field(label, input, hint) {
  const id = input.id;
  return h("div", { class: "field" }, h("label", { for: id }, label), input, hint ? h("p", { class: "hint" }, hint) : null);
}

function errorSlot(id) {
  return h("p", { class: "form-error", id, role: "alert", hidden: true });
}

function showError(slot, message) {
  slot.textContent = message ? `⚠ ${message}` : "";
  slot.hidden = !message;
}

/** The three steps of a first session, for a coach who has not used kneetrack before. */
export function gettingStarted() {
  const step = (n, title, text) => h("li", { class: "start-step" }, h("span", { class: "step-num", "aria-hidden": "true" }, String(n)),
    h("div", {}, h("strong", {}, title), h("p", { class: "hint" }, text)));
  return h("section", { class: "getting-started", "aria-label": "How a session works" }, h("ol", {},
    step(1, "Add the athlete", "Name and the leg carrying the thigh and shank sensors."),
    step(2, "Create a session", "Then drop the recordings (still standing, AA rotation, trials) or start a live session."),
    step(3, "Review and compare", "Knee angle, strides, peak flexion, against last week or another method.")));
}

export async function athletesView(root, route, ctx) {
  ctx.setCrumbs([{ label: "Athletes" }]);
  const listSlot = h("div", { class: "list-slot", "aria-live": "polite" }, h("p", { class: "loading" }, "Loading athletes…"));
  const search = h("input", { id: "athlete-search", type: "search", placeholder: "Search by name…", autocomplete: "off", value: route.query.q || "" });
  const nameInput = h("input", { id: "athlete-name", name: "name", required: true, autocomplete: "off", maxlength: 200 });
  const sideSelect = h("select", { id: "athlete-side", name: "side" },
    h("option", { value: "right" }, "Right"), h("option", { value: "left" }, "Left"), h("option", { value: "both" }, "Both (four sensors)"));
  const notesInput = h("textarea", { id: "athlete-notes", name: "notes", rows: 2 });
  const err = errorSlot("athlete-error");

  let timer = null;
  async function refresh() {
    try {
      const athletes = await api.listAthletes(search.value.trim() || undefined);
      mount(listSlot, athleteTable(athletes, { searching: Boolean(search.value.trim()) }));
      ctx.announce(`${athletes.length} athlete${athletes.length === 1 ? "" : "s"} shown`);
    } catch (e) {
      mount(listSlot, h("p", { class: "form-error" }, `⚠ ${e.message}`));
    }
  }
  search.addEventListener("input", () => { clearTimeout(timer); timer = setTimeout(refresh, 200); });

  const form = h("form", { class: "card form", "aria-labelledby": "new-athlete-title", novalidate: true },
    h("h2", { id: "new-athlete-title" }, "Add an athlete"),
    field("Name", nameInput),
    field("Measured leg", sideSelect, "The leg carrying the thigh and shank sensors."),
    field("Notes (optional)", notesInput),
    err,
    h("button", { type: "submit", class: "btn btn-primary" }, "Add athlete"));
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    showError(err, "");
    const name = nameInput.value.trim();
    if (!name) { showError(err, "Please enter the athlete's name."); nameInput.focus(); return; }
    try {
      const athlete = await api.createAthlete({ name, side: sideSelect.value, notes: notesInput.value.trim() || undefined });
      ctx.toast(`Added ${athlete.name}.`);
      location.hash = href(`/athletes/${athlete.id}`);
    } catch (e) { showError(err, e.message); }
  });

  const writer = can("write");
  mount(root,
    h("div", { class: "page-head" }, h("h1", {}, "Athletes"),
      h("p", { class: "lede" }, writer ? "Pick an athlete to see their sessions, upload recordings or start a live session."
        : "Pick an athlete to see their sessions.")),
    writer ? gettingStarted() : null,
    h("div", { class: writer ? "grid-2-1" : "" },
      h("section", { class: "card", "aria-labelledby": "athletes-title" },
        h("div", { class: "card-head" }, h("h2", { id: "athletes-title" }, "All athletes"),
          h("div", { class: "search" }, h("label", { for: "athlete-search", class: "visually-hidden" }, "Search athletes"), search)),
        listSlot),
      writer ? form : null));
  await refresh();
}

export async function athleteView(root, route, ctx) {
  const athlete = await api.getAthlete(route.params.id);
  ctx.setCrumbs([{ label: "Athletes", href: href("/athletes") }, { label: athlete.name }]);
  const today = new Date().toISOString().slice(0, 10);
  const dateInput = h("input", { id: "session-date", type: "date", required: true, value: today });
  const sideSelect = h("select", { id: "session-side" },
    h("option", { value: "right", selected: athlete.side !== "left" && athlete.side !== "both" }, "Right"),
    h("option", { value: "left", selected: athlete.side === "left" }, "Left"),
    h("option", { value: "both", selected: athlete.side === "both" }, "Both (four sensors)"));
  const notesInput = h("input", { id: "session-notes", placeholder: "e.g. treadmill, new shoes", autocomplete: "off" });
  const err = errorSlot("session-error");
  const form = h("form", { class: "card form", "aria-labelledby": "new-session-title", novalidate: true },
    h("h2", { id: "new-session-title" }, "New session"),
    field("Date", dateInput), field("Measured leg", sideSelect), field("Notes (optional)", notesInput), err,
    h("button", { type: "submit", class: "btn btn-primary" }, "Create session"));
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    showError(err, "");
    if (!dateInput.value) { showError(err, "Please choose the session's date."); dateInput.focus(); return; }
    try {
      const session = await api.createSession({ athlete_id: athlete.id, date: dateInput.value, side: sideSelect.value,
        notes: notesInput.value.trim() || undefined });
      ctx.toast(`Session of ${date(session.date)} created.`);
      location.hash = href(`/sessions/${session.id}`);
    } catch (e) { showError(err, e.message); }
  });
  const deleteButton = can("delete") ? h("button", { type: "button", class: "btn btn-danger-outline", id: "delete-athlete" }, "Delete athlete…") : null;
  deleteButton?.addEventListener("click", async () => {
    const n = (athlete.sessions || []).length;
    const done = await confirmDialog({
      title: `Delete ${athlete.name} and all their data?`,
      message: `This deletes the athlete ${athlete.name}, their ${n} session${n === 1 ? "" : "s"} with every recording, stored file and live stream. It cannot be undone; export the data first if it is needed.`,
      confirmLabel: "Delete athlete",
      requireText: athlete.name,
      action: () => api.deleteAthlete(athlete.id),
    });
    if (done) { ctx.toast(`Deleted ${athlete.name}.`); location.hash = href("/athletes"); }
  });
  const writer = can("write");
  mount(root,
    h("div", { class: "page-head" },
      h("div", {}, h("h1", {}, athlete.name),
        h("p", { class: "lede" }, `${athlete.side ? ({ both: "Both legs" }[athlete.side] || `${athlete.side[0].toUpperCase()}${athlete.side.slice(1)} leg`) : ""}${athlete.notes ? ` · ${athlete.notes}` : ""}`)),
      h("div", { class: "head-actions" },
        h("a", { class: "btn", href: href(`/athletes/${athlete.id}/progress`) }, "↗ Progress across sessions"),
        writer ? editButton("athlete", athlete, (a) => { ctx.toast(`Saved ${a.name}.`); ctx.rerender(); }) : null,
        can("export") ? h("a", { class: "btn", id: "export-athlete", href: api.exportUrl(athlete.id), download: "" }, "↓ Export all data") : null,
        deleteButton)),
    h("div", { class: writer ? "grid-2-1" : "" },
      h("section", { class: "card", "aria-labelledby": "sessions-title" }, h("h2", { id: "sessions-title" }, "Sessions"),
        sessionTable(athlete.sessions || [])),
      writer ? form : null));
}
