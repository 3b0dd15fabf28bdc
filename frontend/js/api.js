// The HTTP client for the kneetrack service (docs/api.md). Every error
// becomes an ApiError whose message is the server's `detail`, ready to show.
// The session is the HttpOnly cookie the server sets at log-in (nothing is kept in
// localStorage); a 401 from any API call sends the browser to the log-in page.

export class ApiError extends Error {
  constructor(status, message, body = null) {
    super(message);
    this.name = "ApiError";
    this.status = status;
    this.body = body; // the answer's JSON (e.g. a 409's `question`), or null
  }
}

/** Turn a FastAPI error body into one readable sentence. */
export function detailMessage(body, status) {
  const detail = body && body.detail;
  if (typeof detail === "string" && detail) return detail;
  if (Array.isArray(detail) && detail.length) {
    // 422 validation errors: [{loc: [...], msg: "..."}]
    return detail.map((d) => {
      const loc = (d.loc || []).filter((p) => p !== "body" && p !== "query").join(".");
      return loc ? `${loc}: ${d.msg}` : d.msg;
    }).join("; ");
  }
  if (status === 413) return "The file is larger than the server accepts.";
  if (status === 404) return "Not found: it may have been deleted.";
  return `The server answered with an error (HTTP ${status}).`;
}

// Answers whose 401 means "wrong password" (shown on the form), not "not logged in".
const OWN_401 = new Set(["/api/auth/login", "/api/auth/setup", "/api/auth/password"]);

/** The log-in page's hash, remembering where the user was going (pure). */
export function loginHash(target) {
  const next = target && target.startsWith("#/") && !/^#\/(login|setup)\b/.test(target) ? target : "";
  return next ? `#/login?next=${encodeURIComponent(next)}` : "#/login";
}

function onUnauthorized(path) {
  if (OWN_401.has(path) || location.hash.startsWith("#/login")) return;
  location.hash = loginHash(location.hash);
}

async function parseBody(response) {
  const type = response.headers.get("content-type") || "";
  if (type.includes("application/json")) return response.json();
  return response.text();
}

const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

/**
 * fetch + JSON + error mapping. `json` is sent as a JSON body, `form` as multipart.
 * A 404 is final: the server commits before it answers a create (api/deps.py), so what is not
 * found is not there, and the page says so at once (no retries).
 */
export function request(method, path, { json, form, query } = {}) {
  return requestOnce(method, path, { json, form, query });
}

async function requestOnce(method, path, { json, form, query } = {}) {
  const qs = query ? new URLSearchParams(
    Object.entries(query).filter(([, v]) => v !== undefined && v !== null && v !== "")).toString() : "";
  const url = qs ? `${path}?${qs}` : path;
  const init = { method, headers: { Accept: "application/json" } };
  if (json !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(json);
  } else if (form !== undefined) {
    init.body = form;
  }
  let response;
  try {
    response = await fetch(url, init);
  } catch (err) {
    throw new ApiError(0, "Cannot reach the kneetrack server. Is it still running?");
  }
  if (response.status === 204) return null;
  const body = await parseBody(response).catch(() => null);
  if (response.status === 401) onUnauthorized(path);
  if (!response.ok) throw new ApiError(response.status, detailMessage(body, response.status), body);
  return body;
}

/** Multipart upload with upload progress (fetch has none): resolves to the JSON body. */
export function uploadForm(path, form, onProgress) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open("POST", path);
    xhr.setRequestHeader("Accept", "application/json");
    xhr.upload.addEventListener("progress", (ev) => {
      if (ev.lengthComputable && onProgress) onProgress(ev.loaded / ev.total);
    });
    xhr.addEventListener("load", () => {
      let body = null;
      try { body = JSON.parse(xhr.responseText); } catch { body = null; }
      if (xhr.status === 401) onUnauthorized(path);
      if (xhr.status >= 200 && xhr.status < 300) resolve(body);
      else reject(new ApiError(xhr.status, detailMessage(body, xhr.status)));
    });
    xhr.addEventListener("error", () => reject(new ApiError(0, "The upload was interrupted: cannot reach the server.")));
    xhr.send(form);
  });
}

/**
 * A 202 answer of GET .../knee-angle?method=: the angle by that method is being computed on the
 * server (docs/api.md, "Comparing methods"), not a series yet (pure).
 */
export function isPending(body) {
  return Boolean(body) && !Array.isArray(body.t) && (body.status === "queued" || body.status === "processing");
}

/**
 * The knee angle of recording `id` by `method`, asking again while the server answers 202
 * (computing it). `onPending(body)` sees each 202; `isCancelled()` stops the wait (the page was left):
 * it then resolves to null.
 */
export async function kneeAngleByMethod(id, method, { maxPoints = 6000, onPending, isCancelled, intervalMs = 800 } = {}) {
  for (;;) {
    const body = await api.kneeAngle(id, maxPoints, method);
    if (!isPending(body)) return body;
    if (onPending) onPending(body);
    await sleep(intervalMs);
    if (isCancelled && isCancelled()) return null;
  }
}

export const api = {
  health: () => request("GET", "/health"),
  listAthletes: (q) => request("GET", "/api/athletes", { query: { q } }),
  createAthlete: (body) => request("POST", "/api/athletes", { json: body }),
  getAthlete: (id) => request("GET", `/api/athletes/${id}`),
  listSessions: (athleteId) => request("GET", "/api/sessions", { query: { athlete_id: athleteId } }),
  createSession: (body) => request("POST", "/api/sessions", { json: body }),
  getSession: (id) => request("GET", `/api/sessions/${id}`),
  uploadRecording: (sessionId, form, onProgress) =>
    uploadForm(`/api/sessions/${sessionId}/recordings`, form, onProgress),
  getRecording: (id) => request("GET", `/api/recordings/${id}`),
  methods: () => request("GET", "/api/methods"),
  /** The stored angle; with `method` (another method) a 202 body while it is computed: see kneeAngleByMethod. */
  kneeAngle: (id, maxPoints = 6000, method) =>
    request("GET", `/api/recordings/${id}/knee-angle`, { query: { max_points: maxPoints, method } }),
  kneeAngleCsvUrl: (id) => `/api/recordings/${id}/knee-angle?format=csv`,
  strides: (id) => request("GET", `/api/recordings/${id}/strides`),
  bouts: (id) => request("GET", `/api/recordings/${id}/bouts`),
  correctBouts: (id, body) => request("POST", `/api/recordings/${id}/bouts/corrections`, { json: body }),
  reprocess: (id, method, params) => request("POST", `/api/recordings/${id}/reprocess`, { json: params ? { method, params } : { method } }),
  uploadReference: (id, file) => {
    const form = new FormData();
    form.append("file", file);
    return request("POST", `/api/recordings/${id}/reference`, { form });
  },
  reference: (id) => request("GET", `/api/recordings/${id}/reference`),
  // videos of a recording (docs/api.md, "Videos"); the upload: uploadForm(`/api/recordings/${id}/videos`, ...)
  listVideos: (recordingId) => request("GET", `/api/recordings/${recordingId}/videos`),
  updateVideo: (id, body) => request("PATCH", `/api/videos/${id}`, { json: body }),
  videoSync: (id) => request("GET", `/api/videos/${id}/sync`),
  deleteVideo: (id) => request("DELETE", `/api/videos/${id}`),
  progress: (athleteId, motion, metric) =>
    request("GET", `/api/athletes/${athleteId}/progress`, { query: { motion, metric } }),
  // accounts (docs/api.md, "Accounts")
  authStatus: () => request("GET", "/api/auth/status"),
  login: (username, password) => request("POST", "/api/auth/login", { json: { username, password } }),
  setup: (body) => request("POST", "/api/auth/setup", { json: body }),
  logout: () => request("POST", "/api/auth/logout"),
  me: () => request("GET", "/api/auth/me"),
  changePassword: (currentPassword, newPassword) =>
    request("POST", "/api/auth/password", { json: { current_password: currentPassword, new_password: newPassword } }),
  listUsers: () => request("GET", "/api/users"),
  createUser: (body) => request("POST", "/api/users", { json: body }),
  updateUser: (id, body) => request("PATCH", `/api/users/${id}`, { json: body }),
  deleteUser: (id) => request("DELETE", `/api/users/${id}`),
  audit: (query) => request("GET", "/api/audit", { query }),
  // data rights
  updateAthlete: (id, changes) => request("PATCH", `/api/athletes/${id}`, { json: changes }),
  updateSession: (id, changes) => request("PATCH", `/api/sessions/${id}`, { json: changes }),
  updateRecording: (id, changes) => request("PATCH", `/api/recordings/${id}`, { json: changes }),
  deleteAthlete: (id) => request("DELETE", `/api/athletes/${id}`),
  deleteSession: (id) => request("DELETE", `/api/sessions/${id}`),
  deleteRecording: (id) => request("DELETE", `/api/recordings/${id}`),
  exportUrl: (athleteId) => `/api/athletes/${athleteId}/export`,
  // gateway tokens of a session's ingest
  createGatewayToken: (sessionId, label) =>
    request("POST", `/api/sessions/${sessionId}/gateway-tokens`, { json: label ? { label } : {} }),
  listGatewayTokens: (sessionId) => request("GET", `/api/sessions/${sessionId}/gateway-tokens`),
  revokeGatewayToken: (id) => request("DELETE", `/api/gateway-tokens/${id}`),
  livePhase: (sessionId, phase) => request("POST", `/api/sessions/${sessionId}/live/phase`, { json: { phase } }),
  liveState: (sessionId) => request("GET", `/api/sessions/${sessionId}/live`),
};
