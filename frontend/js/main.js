// Wiring: hash routing -> views, page-wide helpers (breadcrumbs, toasts, the
// aria-live announcer) and the server status in the top bar.
import { api } from "./api.js";
import { h, mount } from "./dom.js";
import { parseHash } from "./router.js";
import { athletesView, athleteView } from "./views/athletes.js";
import { compareView } from "./views/compare.js";
import { liveView } from "./views/live.js";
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
};

const TITLES = {
  athletes: "Athletes", athlete: "Athlete", progress: "Progress", session: "Session",
  live: "Live", recording: "Recording", compare: "Compare",
};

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

async function render() {
  for (const fn of cleanups) { try { fn(); } catch { /* a view's cleanup must not block the next */ } }
  cleanups = [];
  const route = parseHash(location.hash);
  const root = document.getElementById("app");
  document.querySelectorAll("[data-nav]").forEach((a) => a.toggleAttribute("aria-current",
    ["athletes", "athlete", "session", "recording", "progress", "compare", "live"].includes(route.name)));
  document.title = `${TITLES[route.name] || "Not found"} — kneetrack`;
  const view = VIEWS[route.name];
  if (!view) {
    setCrumbs([{ label: "Not found" }]);
    mount(root, h("section", { class: "card" }, h("h1", {}, "Page not found"),
      h("p", {}, "There is no page at ", h("code", {}, location.hash), ". ", h("a", { href: "#/athletes" }, "Go to the athletes list."))));
    return;
  }
  const ctx = {
    announce, toast, setCrumbs,
    onCleanup: (fn) => cleanups.push(fn),
    rerender: () => render(),
    route,
  };
  root.setAttribute("aria-busy", "true");
  try {
    await view(root, route, ctx);
  } catch (e) {
    mount(root, h("section", { class: "card error-card", role: "alert" },
      h("h1", {}, e.status === 404 ? "Not found" : "Something went wrong"),
      h("p", { class: "error-text" }, e.message || String(e)),
      h("p", {}, h("a", { href: "#/athletes" }, "Back to the athletes list"))));
  } finally {
    root.removeAttribute("aria-busy");
    root.dataset.view = route.name;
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

window.addEventListener("hashchange", () => { render(); document.getElementById("app").focus({ preventScroll: true }); });
window.addEventListener("DOMContentLoaded", () => {
  if (!location.hash) history.replaceState(null, "", "#/athletes");
  render();
  checkServer();
  setInterval(checkServer, 15000);
});
