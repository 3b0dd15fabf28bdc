// Wiring: hash routing -> views, page-wide helpers (breadcrumbs, toasts, the
// aria-live announcer), the logged-in user and the server status in the top bar.
import { api } from "./api.js";
import { can, currentUser, ownAthleteHash, setUser } from "./auth.js";
import { renderUserMenu } from "./components/usermenu.js";
import { h, mount } from "./dom.js";
import { parseHash } from "./router.js";
import { auditView, usersView } from "./views/admin.js";
import { athletesView, athleteView } from "./views/athletes.js";
import { compareView } from "./views/compare.js";
import { liveView } from "./views/live.js";
import { loginView, setupView } from "./views/login.js";
import { progressView } from "./views/progress.js";
import { recordingView } from "./views/recording.js";
import { sessionView } from "./views/session.js";

const VIEWS = {
  athletes: athletesView,
  athlete: athleteView,
  progress: progressView,
  session: sessionView,
  live: liveView,
  recording: recordingView,
  compare: compareView,
  login: loginView,
  setup: setupView,
  users: usersView,
  audit: auditView,
};
// pages anyone may open (the rest needs a logged-in user), and pages a role needs
const OPEN = new Set(["login", "setup"]);
const NEEDS = { users: "users", audit: "audit" };

const TITLES = {
  athletes: "Athletes", athlete: "Athlete", progress: "Progress", session: "Session",
  live: "Live", recording: "Recording", compare: "Compare", login: "Log in", setup: "Set up",
  users: "Users", audit: "Audit log",
};

// GET /api/auth/status, once; GET /api/auth/me until it answers
const auth = { setupRequired: false, userLoaded: false };

async function loadStatus() {
  try {
    auth.setupRequired = Boolean((await api.authStatus()).setup_required);
  } catch { auth.setupRequired = false; /* the pages show the server's own error */ }
}

/** Load the logged-in user; false when not logged in (the API client then opens #/login). */
async function loadUser() {
  try {
    setUser(await api.me());
  } catch (e) {
    if (e.status === 401) return false;
    if (e.status !== 404) throw e;
    setUser(null); // a server without accounts: nobody to show, everything offered
  }
  auth.userLoaded = true;
  renderUserMenu(currentUser(), { onLogout: loggedOut, toast });
  return true;
}

async function loggedIn() {
  auth.setupRequired = false;
  auth.userLoaded = false;
  await loadUser();
}

function loggedOut() {
  setUser(null);
  auth.userLoaded = false;
  renderUserMenu(null, { onLogout: loggedOut, toast });
  location.hash = "#/login";
}

let cleanups = [];
let toastTimer = null;

function announce(message) {
  const el = document.getElementById("announce");
  el.textContent = "";
  setTimeout(() => { el.textContent = message; }, 30);
}

function toast(message, kind = "info") {
  const el = document.getElementById("toast");
  el.className = `toast toast-${kind}`;
  mount(el, h("span", { "aria-hidden": "true" }, kind === "error" ? "⚠ " : "✓ "), message,
    h("button", { type: "button", "aria-label": "Dismiss", onclick: () => { el.hidden = true; } }, "✕"));
  el.hidden = false;
  clearTimeout(toastTimer);
  toastTimer = setTimeout(() => { el.hidden = true; }, kind === "error" ? 8000 : 3500);
}

function setCrumbs(items) {
  const nav = document.getElementById("breadcrumbs");
  mount(nav, h("ol", {}, items.map((item, i) => h("li", {},
    item.href && i < items.length - 1 ? h("a", { href: item.href }, item.label)
      : h("span", { "aria-current": i === items.length - 1 ? "page" : null }, item.label)))));
}

let renders = 0;

/** Render the page of the location's hash; `navigation`: a new page, so the old one goes at once
 * (a re-render after a save keeps it on screen until the new one is ready). */
async function render({ navigation = false } = {}) {
  for (const fn of cleanups) { try { fn(); } catch { /* a view's cleanup must not block the next */ } }
  cleanups = [];
  const mine = ++renders;
  let route = parseHash(location.hash);
  const root = document.getElementById("app");
  if (navigation) mount(root, h("p", { class: "loading" }, "Loading…"));
  if (auth.setupRequired && route.name !== "setup") route = { name: "setup", params: {}, query: {}, path: "/setup" };
  if (!OPEN.has(route.name) && !auth.userLoaded) {
    try {
      if (!(await loadUser())) return; // on its way to #/login
    } catch (e) {
      mount(root, h("section", { class: "card error-card", role: "alert" }, h("h1", {}, "Something went wrong"),
        h("p", { class: "error-text" }, e.message || String(e))));
      return;
    }
  }
  const own = ownAthleteHash();
  if (own && route.name === "athletes") { location.replace(own); return; }
  document.querySelectorAll("[data-nav]").forEach((a) => a.toggleAttribute("aria-current",
    a.dataset.nav === "athletes" ? ["athletes", "athlete", "session", "recording", "progress", "compare", "live"].includes(route.name)
      : a.dataset.nav === route.name));
  document.title = `${TITLES[route.name] || "Not found"} — kneetrack`;
  const view = VIEWS[route.name];
  if (NEEDS[route.name] && !can(NEEDS[route.name])) {
    setCrumbs([{ label: TITLES[route.name] }]);
    mount(root, h("section", { class: "card", id: "not-allowed" }, h("h1", {}, "Not available"),
      h("p", {}, "Your role does not include this page. ", h("a", { href: "#/athletes" }, "Go to the athletes list."))));
    return;
  }
  if (!view) {
    setCrumbs([{ label: "Not found" }]);
    mount(root, h("section", { class: "card" }, h("h1", {}, "Page not found"),
      h("p", {}, "There is no page at ", h("code", {}, location.hash), ". ", h("a", { href: "#/athletes" }, "Go to the athletes list."))));
    return;
  }
  const ctx = {
    announce, toast, setCrumbs, loggedIn,
    setupRequired: auth.setupRequired,
    onCleanup: (fn) => cleanups.push(fn),
    rerender: () => render(),
    route,
  };
  root.setAttribute("aria-busy", "true");
  try {
    await view(root, route, ctx);
  } catch (e) {
    if (mine !== renders) return; // the coach has moved on: this page's error is not theirs
    mount(root, h("section", { class: "card error-card", role: "alert", id: e.status === 404 ? "not-found" : null },
      h("h1", {}, e.status === 404 ? "Not found" : "Something went wrong"),
      h("p", { class: "error-text" }, e.message || String(e)),
      h("p", {}, h("a", { href: "#/athletes" }, "Back to the athletes list"))));
  } finally {
    if (mine === renders) { // (a page the coach has left does not mark the current one done)
      root.removeAttribute("aria-busy");
      root.dataset.view = route.name;
    }
  }
}

async function checkServer() {
  const el = document.getElementById("server-status");
  try {
    const health = await api.health();
    el.className = "server-status ok";
    mount(el, h("span", { "aria-hidden": "true" }, "● "), `Server online · ${health.database || ""}`);
  } catch {
    el.className = "server-status down";
    mount(el, h("span", { "aria-hidden": "true" }, "✕ "), "Server unreachable");
  }
}

window.addEventListener("hashchange", () => { render({ navigation: true }); document.getElementById("app").focus({ preventScroll: true }); });
window.addEventListener("DOMContentLoaded", async () => {
  if (!location.hash) history.replaceState(null, "", "#/athletes");
  await loadStatus();
  render();
  checkServer();
  setInterval(checkServer, 15000);
});
