// The log-in page (#/login?next=...) and the first-run set-up page (#/setup?token=...).
import { api } from "../api.js";
import { h, mount } from "../dom.js";

function field(label, input) {
  return h("div", { class: "field" }, h("label", { for: input.id }, label), input);
}

function errorSlot(id) {
  return h("p", { class: "form-error", id, role: "alert", hidden: true });
}

function showError(slot, message) {
  slot.textContent = message ? `⚠ ${message}` : "";
  slot.hidden = !message;
}

/** Where to go after logging in: the remembered hash when it is a page of this app (pure). */
export function nextHash(query) {
  const next = (query && query.next) || "";
  return next.startsWith("#/") && !/^#\/(login|setup)\b/.test(next) ? next : "#/athletes";
}

export async function loginView(root, route, ctx) {
  ctx.setCrumbs([{ label: "Log in" }]);
  const user = h("input", { id: "login-username", name: "username", autocomplete: "username", required: true });
  const pass = h("input", { id: "login-password", name: "password", type: "password", autocomplete: "current-password", required: true });
  const err = errorSlot("login-error");
  const submit = h("button", { type: "submit", class: "btn btn-primary", id: "login-submit" }, "Log in");
  const form = h("form", { class: "card form auth-card", id: "login-form", "aria-labelledby": "login-title", novalidate: true },
    h("h1", { id: "login-title" }, "Log in to kneetrack"),
    field("User name", user), field("Password", pass), err, submit);
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    showError(err, "");
    if (!user.value.trim() || !pass.value) { showError(err, "Please enter your user name and password."); return; }
    submit.disabled = true;
    try {
      await api.login(user.value.trim(), pass.value);
      await ctx.loggedIn();
      location.hash = nextHash(route.query);
    } catch (e) {
      showError(err, e.message);
      pass.value = "";
      pass.focus();
    } finally { submit.disabled = false; }
  });
  mount(root, form);
  user.focus();
}

export async function setupView(root, route, ctx) {
  ctx.setCrumbs([{ label: "Set up" }]);
  const token = route.query.token || "";
  if (!ctx.setupRequired) {
    mount(root, h("section", { class: "card auth-card", id: "setup-done" }, h("h1", {}, "kneetrack is set up"),
      h("p", {}, "The first administrator exists already. ", h("a", { href: "#/login" }, "Log in"), ".")));
    return;
  }
  if (!token) {
    mount(root, h("section", { class: "card auth-card", id: "setup-needed" }, h("h1", {}, "Set up kneetrack"),
      h("p", {}, "This server has no users yet. Open the one-time set-up link that ", h("code", {}, "kneetrack serve"),
        " printed in its terminal when it started: it creates the first administrator."),
      h("p", { class: "hint" }, "No link at hand? Stop the server and start ", h("code", {}, "kneetrack serve"), " again: it prints a new one.")));
    return;
  }
  const club = h("input", { id: "setup-club", autocomplete: "organization", required: true });
  const user = h("input", { id: "setup-username", autocomplete: "username", required: true });
  const pass = h("input", { id: "setup-password", type: "password", autocomplete: "new-password", required: true });
  const pass2 = h("input", { id: "setup-password2", type: "password", autocomplete: "new-password", required: true });
  const err = errorSlot("setup-error");
  const form = h("form", { class: "card form auth-card", id: "setup-form", "aria-labelledby": "setup-title", novalidate: true },
    h("h1", { id: "setup-title" }, "Set up kneetrack"),
    h("p", { class: "lede" }, "Create the club and its first administrator."),
    field("Club name", club), field("Your user name", user), field("Password", pass), field("Password again", pass2), err,
    h("button", { type: "submit", class: "btn btn-primary", id: "setup-submit" }, "Create administrator"));
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    showError(err, "");
    if (!club.value.trim() || !user.value.trim() || !pass.value) { showError(err, "Please fill in every field."); return; }
    if (pass.value !== pass2.value) { showError(err, "The two passwords differ."); pass2.focus(); return; }
    try {
      await api.setup({ token, username: user.value.trim(), password: pass.value, club: club.value.trim() });
      await ctx.loggedIn();
      ctx.toast(`Welcome, ${user.value.trim()}: add your coaches and athletes under “Users”.`);
      location.hash = "#/athletes";
    } catch (e) { showError(err, e.message); }
  });
  mount(root, form);
  club.focus();
}
