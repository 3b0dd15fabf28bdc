// The admin's pages: the club's users (#/users) and the audit log (#/audit).
import { api } from "../api.js";
import { currentUser, ROLE_NAMES } from "../auth.js";
import { confirmDialog, formDialog } from "../components/dialog.js";
import { MIN_PASSWORD } from "../components/usermenu.js";
import { h, mount } from "../dom.js";
import { date } from "../format.js";
import { href } from "../router.js";

const ROLES = ["admin", "coach", "athlete"];
export const AUDIT_PAGE = 50;

function roleSelect(id, value) {
  return h("select", { id }, ROLES.map((r) => h("option", { value: r, selected: r === value }, ROLE_NAMES[r])));
}

function athleteSelect(id, athletes, value) {
  return h("select", { id }, h("option", { value: "" }, "— none —"),
    athletes.map((a) => h("option", { value: String(a.id), selected: a.id === value }, a.name)));
}

const athleteIdOf = (select) => (select.value ? Number(select.value) : null);

function dateTime(iso) {
  if (!iso) return "–";
  const d = new Date(iso);
  return Number.isNaN(d.getTime()) ? iso : d.toLocaleString();
}

function userRow(u, athletes, ctx, refresh) {
  const role = roleSelect(`role-${u.id}`, u.role);
  const athlete = athleteSelect(`athlete-${u.id}`, athletes, u.athlete_id);
  const sync = () => { athlete.disabled = role.value !== "athlete"; };
  role.addEventListener("change", sync);
  sync();
  const save = h("button", { type: "button", class: "btn btn-small", id: `save-user-${u.id}` }, "Save");
  save.addEventListener("click", async () => {
    try {
      await api.updateUser(u.id, { role: role.value, athlete_id: role.value === "athlete" ? athleteIdOf(athlete) : null });
      ctx.toast(`${u.username}: ${ROLE_NAMES[role.value]}.`);
      await refresh();
    } catch (e) { ctx.toast(e.message, "error"); }
  });
  const reset = h("button", { type: "button", class: "btn btn-small", id: `reset-user-${u.id}` }, "Reset password…");
  reset.addEventListener("click", () => formDialog({
    id: "reset-dialog", title: `New password for ${u.username}`, submitLabel: "Set password",
    fields: [{ id: "reset-password", label: "New password", type: "password", autocomplete: "new-password" }],
    check: (v) => (v["reset-password"].length < MIN_PASSWORD ? `The password needs at least ${MIN_PASSWORD} characters.` : ""),
    submit: async (v) => { await api.updateUser(u.id, { password: v["reset-password"] }); ctx.toast(`Password of ${u.username} set.`); },
  }));
  const me = currentUser();
  const remove = me && me.id === u.id ? null : h("button", { type: "button", class: "btn btn-small btn-danger-outline", id: `remove-user-${u.id}` }, "Remove…");
  if (remove) {
    remove.addEventListener("click", async () => {
      const done = await confirmDialog({
        title: `Remove the user ${u.username}?`,
        message: `${u.username} (${ROLE_NAMES[u.role] || u.role}) can no longer log in. The athletes' data stays.`,
        confirmLabel: "Remove user",
        action: () => api.deleteUser(u.id),
      });
      if (done) { ctx.toast(`Removed ${u.username}.`); await refresh(); }
    });
  }
  return h("tr", { "data-user-id": u.id },
    h("td", {}, h("strong", {}, u.username)),
    h("td", {}, h("label", { for: role.id, class: "visually-hidden" }, `Role of ${u.username}`), role),
    h("td", {}, h("label", { for: athlete.id, class: "visually-hidden" }, `Athlete of ${u.username}`), athlete),
    h("td", {}, date(u.created_at)),
    h("td", { class: "actions" }, save, " ", reset, " ", remove));
}

export async function usersView(root, route, ctx) {
  ctx.setCrumbs([{ label: "Users" }]);
  const athletes = await api.listAthletes();
  const listSlot = h("div", {});
  async function refresh() {
    const users = await api.listUsers();
    mount(listSlot, h("div", { class: "table-wrap" }, h("table", { class: "table", id: "users-table", "aria-label": "Users" },
      h("thead", {}, h("tr", {}, ["User name", "Role", "Athlete (for the athlete role)", "Added"].map((c) => h("th", { scope: "col" }, c)),
        h("th", { scope: "col" }, h("span", { class: "visually-hidden" }, "Actions")))),
      h("tbody", {}, users.map((u) => userRow(u, athletes, ctx, refresh))))));
  }
  const name = h("input", { id: "new-user-name", autocomplete: "off", required: true });
  const pass = h("input", { id: "new-user-password", type: "password", autocomplete: "new-password", required: true });
  const role = roleSelect("new-user-role", "coach");
  const athlete = athleteSelect("new-user-athlete", athletes, null);
  const err = h("p", { class: "form-error", id: "new-user-error", role: "alert", hidden: true });
  const field = (label, input, hint) => h("div", { class: "field" }, h("label", { for: input.id }, label), input,
    hint ? h("p", { class: "hint" }, hint) : null);
  const form = h("form", { class: "card form", id: "new-user-form", "aria-labelledby": "new-user-title", novalidate: true },
    h("h2", { id: "new-user-title" }, "Add a user"),
    field("User name", name), field("Password", pass, `At least ${MIN_PASSWORD} characters; tell it to the user.`),
    field("Role", role), field("Athlete (optional)", athlete, "An athlete user sees this athlete's data only."), err,
    h("button", { type: "submit", class: "btn btn-primary" }, "Add user"));
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const fail = (m) => { err.textContent = m ? `⚠ ${m}` : ""; err.hidden = !m; };
    fail("");
    if (!name.value.trim()) { fail("Please enter a user name."); return; }
    if (pass.value.length < MIN_PASSWORD) { fail(`The password needs at least ${MIN_PASSWORD} characters.`); return; }
    const body = { username: name.value.trim(), password: pass.value, role: role.value };
    if (athleteIdOf(athlete) !== null) body.athlete_id = athleteIdOf(athlete);
    try {
      const user = await api.createUser(body);
      ctx.toast(`Added ${user.username}.`);
      name.value = ""; pass.value = "";
      await refresh();
    } catch (e) { fail(e.message); }
  });
  await refresh();
  mount(root,
    h("div", { class: "page-head" }, h("div", {}, h("h1", {}, "Users"),
      h("p", { class: "lede" }, "Who may log in to your club, and as what: admins manage users, coaches work with the athletes, athletes see their own data."))),
    h("div", { class: "grid-2-1" }, h("section", { class: "card", "aria-label": "The club's users" }, listSlot), form));
}

/** The audit log's rows as a table (pure). `athleteNames`: id -> name. */
export function auditTable(events, athleteNames = new Map()) {
  if (!events.length) return h("p", { class: "empty" }, "No entries.");
  return h("div", { class: "table-scroll" }, h("table", { class: "table compact", id: "audit-table", "aria-label": "Audit log" },
    h("thead", {}, h("tr", {}, ["When", "User", "Action", "Athlete", "What", "From", "Detail"].map((c) => h("th", { scope: "col" }, c)))),
    h("tbody", {}, events.map((e) => h("tr", { "data-audit-id": e.id },
      h("td", {}, dateTime(e.at)), h("td", {}, e.username || "–"), h("td", {}, e.action),
      h("td", {}, e.athlete_id == null ? "–" : athleteNames.get(e.athlete_id) || `#${e.athlete_id}`),
      h("td", {}, e.target || ""), h("td", {}, e.address || ""),
      h("td", { class: "muted" }, e.detail == null ? "" : typeof e.detail === "string" ? e.detail : JSON.stringify(e.detail)))))));
}

export async function auditView(root, route, ctx) {
  ctx.setCrumbs([{ label: "Audit log" }]);
  const athletes = await api.listAthletes();
  const names = new Map(athletes.map((a) => [a.id, a.name]));
  const filter = athleteSelect("audit-athlete", athletes, route.query.athlete_id ? Number(route.query.athlete_id) : null);
  filter.options[0].textContent = "All athletes";
  const slot = h("div", { "aria-live": "polite" });
  const newer = h("button", { type: "button", class: "btn btn-small", id: "audit-newer" }, "← Newer");
  const older = h("button", { type: "button", class: "btn btn-small", id: "audit-older" }, "Older →");
  let pages = [null]; // before_id of each page seen (null: the newest)
  let rows = [];
  async function load() {
    const before = pages[pages.length - 1];
    rows = await api.audit({ athlete_id: filter.value || undefined, limit: AUDIT_PAGE, before_id: before ?? undefined });
    mount(slot, auditTable(rows, names));
    newer.disabled = pages.length === 1;
    older.disabled = rows.length < AUDIT_PAGE;
  }
  filter.addEventListener("change", () => {
    pages = [null];
    history.replaceState(null, "", href("/audit", { athlete_id: filter.value }));
    load().catch((e) => ctx.toast(e.message, "error"));
  });
  older.addEventListener("click", () => {
    pages.push(Math.min(...rows.map((r) => r.id)));
    load().catch((e) => ctx.toast(e.message, "error"));
  });
  newer.addEventListener("click", () => { pages.pop(); load().catch((e) => ctx.toast(e.message, "error")); });
  await load();
  mount(root,
    h("div", { class: "page-head" }, h("div", {}, h("h1", {}, "Audit log"),
      h("p", { class: "lede" }, "Who viewed, uploaded, changed, exported or deleted which athlete's data, when and from where."))),
    h("section", { class: "card" },
      h("div", { class: "card-head" }, h("div", { class: "inline-form" }, h("label", { for: "audit-athlete" }, "Athlete"), filter)),
      slot, h("div", { class: "pager" }, newer, older)));
}
