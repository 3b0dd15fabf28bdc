// The top bar's account part: who is logged in (name, role, club), change password, log out;
// and the admin's links (users, audit log).
import { api } from "../api.js";
import { can, ROLE_NAMES } from "../auth.js";
import { h, mount } from "../dom.js";
import { formDialog } from "./dialog.js";

export const MIN_PASSWORD = 8;

/** The admin pages' nav items for `user` (pure). */
export function adminLinks(user) {
  return user ? [can("users", user) ? ["users", "#/users", "Users"] : null, can("audit", user) ? ["audit", "#/audit", "Audit log"] : null].filter(Boolean) : [];
}

export function changePassword(toast) {
  return formDialog({
    id: "password-dialog", title: "Change password", submitLabel: "Change password",
    fields: [
      { id: "pw-current", label: "Current password", type: "password", autocomplete: "current-password" },
      { id: "pw-new", label: "New password", type: "password", autocomplete: "new-password" },
      { id: "pw-new2", label: "New password again", type: "password", autocomplete: "new-password" },
    ],
    check: (v) => (!v["pw-current"] ? "Please enter your current password."
      : v["pw-new"].length < MIN_PASSWORD ? `The new password needs at least ${MIN_PASSWORD} characters.`
        : v["pw-new"] !== v["pw-new2"] ? "The two new passwords differ." : ""),
    submit: async (v) => {
      await api.changePassword(v["pw-current"], v["pw-new"]);
      toast("Password changed. Your other sessions are logged out.");
    },
  });
}

/** Fill the top bar for `user` (null: nobody logged in, or a server without accounts). */
export function renderUserMenu(user, { onLogout, toast }) {
  const slot = document.getElementById("user-menu");
  const nav = document.querySelector(".nav");
  nav.querySelectorAll("[data-admin]").forEach((li) => li.remove());
  for (const [name, link, label] of adminLinks(user)) {
    nav.append(h("li", { "data-admin": name }, h("a", { href: link, "data-nav": name }, label)));
  }
  if (!user) { mount(slot); return; }
  const logout = h("button", { type: "button", class: "btn btn-small btn-ghost", id: "logout" }, "Log out");
  logout.addEventListener("click", async () => {
    try { await api.logout(); } catch { /* the session may be over already: log out here anyway */ }
    onLogout();
  });
  const pw = h("button", { type: "button", class: "btn btn-small btn-ghost", id: "change-password" }, "Change password");
  pw.addEventListener("click", () => changePassword(toast));
  mount(slot,
    h("span", { class: "user-id", id: "user-id" },
      h("strong", { id: "user-name" }, user.username), " · ",
      h("span", { id: "user-role" }, ROLE_NAMES[user.role] || user.role), " · ",
      h("span", { id: "user-club" }, (user.club && user.club.name) || "")),
    pw, logout);
}
