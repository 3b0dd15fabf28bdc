// Who is logged in, and what their role may do. The server decides every request; the
// dashboard only leaves out what the user's role may not do (docs/api.md, "Accounts").

let current = null; // GET /api/auth/me: {id, username, role, club: {id, name}, athlete_id}

export function setUser(user) { current = user || null; }
export function currentUser() { return current; }

// What each role may do: admin ⊇ coach; an athlete reads their own data only.
const ABILITIES = {
  admin: ["write", "live", "delete", "export", "users", "audit"],
  coach: ["write", "live", "delete", "export"],
  athlete: ["export"],
};

/**
 * May `user` (default: the logged-in user) do `action` ("write": create, upload, reprocess;
 * "live": control a live session and its gateway tokens; "delete"; "export"; "users"; "audit")?
 * No user (a server without accounts: /api/auth/me absent) -> what a coach may do (pure).
 */
export function can(action, user = current) {
  const role = user ? user.role : "coach";
  return (ABILITIES[role] || []).includes(action);
}

/** The page an athlete may see instead of the athletes list, else null (pure). */
export function ownAthleteHash(user = current) {
  return user && user.role === "athlete" && user.athlete_id != null ? `#/athletes/${user.athlete_id}` : null;
}

export const ROLE_NAMES = { admin: "Admin", coach: "Coach", athlete: "Athlete" };
