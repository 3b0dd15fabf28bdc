// One session: calibration state, recordings with live status/progress, uploads.
import { api } from "../api.js";
import { can } from "../auth.js";
import { calibrationText } from "../components/calibration.js";
import { confirmDialog } from "../components/dialog.js";
import { editButton } from "../components/edit.js";
import { exportsCard } from "../components/exports.js";
import { qualityList } from "../components/quality.js";
import { coachMessage } from "../coach.js";
import { uploadPanel } from "../components/upload.js";
import { h, mount } from "../dom.js";
import { cleanMessage, date, duration, meanSd, num, progressBar, ROLE_LABELS, statusBadge } from "../format.js";
import { loadMethods } from "../methods.js";
import { href } from "../router.js";

// Reference (mocap) files waiting for their recording to finish processing.
// Kept outside the view so they are still sent if the coach navigates away.
const pendingReferences = new Map(); // recordingId -> {file, onState}
let referenceTimer = null;

export function queueReference(recordingId, file, onState) {
  pendingReferences.set(recordingId, { file, onState, state: "waiting" });
  if (!referenceTimer) referenceTimer = setInterval(sendReadyReferences, 1000);
}

export function referenceState(recordingId) {
  const p = pendingReferences.get(recordingId);
  return p ? p.state : null;
}

async function sendReadyReferences() {
  for (const [id, pending] of pendingReferences) {
    if (pending.state !== "waiting") continue;
    try {
      const rec = await api.getRecording(id);
      if (rec.status === "failed") { pending.state = "failed"; pending.error = "recording failed"; }
      if (rec.status !== "done") continue;
      pending.state = "sending";
      await api.uploadReference(id, pending.file);
      pending.state = "attached";
    } catch (e) {
      // a file the server doubts (the other knee's?) is not used: the recording's page asks whether to use it anyway
      const doubted = e.body && e.body.question === "other_leg";
      pending.state = doubted ? "not used, it looks like the other knee's (attach it on the recording's page to use it anyway)" : "failed";
      pending.error = e.message;
    }
    pending.onState && pending.onState(pending);
  }
  if (![...pendingReferences.values()].some((p) => p.state === "waiting" || p.state === "sending")) {
    clearInterval(referenceTimer); referenceTimer = null;
  }
}

/** The key numbers of a recording in one short cell (pure). */
export function keyMetrics(rec, calibration = null) {
  const s = rec.summary;
  if (calibration && (calibration.still_recording_id === rec.id || calibration.aa_recording_id === rec.id)) {
    return "✓ used for the session's calibration";
  }
  if (!s) return "";
  if (s.side === "both" && s.left && s.right) { // both legs: each knee's swing peak
    const leg = (x) => (x.strides && x.strides.count ? `${num(x.strides.peak_swing_flexion_deg_mean)}°` : "–");
    return `swing peak left ${leg(s.left)} · right ${leg(s.right)}`;
  }
  if (s.strides && s.strides.count) {
    return `${s.strides.count} strides · swing peak ${meanSd(s.strides.peak_swing_flexion_deg_mean, s.strides.peak_swing_flexion_deg_sd)}°`;
  }
  if (s.repetitions && s.repetitions.count) {
    return `${s.repetitions.count} reps · peak ${meanSd(s.repetitions.peak_flexion_deg_mean, s.repetitions.peak_flexion_deg_sd)}°`;
  }
  if (typeof s.min_deg !== "number") return "";
  return `angle ${num(s.min_deg)} to ${num(s.max_deg)}°`;
}

/** Recordings table (pure apart from the checkbox callback). */
export function recordingsTable(recordings, { selected = new Set(), onSelect, onDelete, calibration = null } = {}) {
  if (!recordings.length) {
    return h("p", { class: "empty" }, can("write") ? "No recordings yet. Drop files in “Add recordings” below or run a live session." : "No recordings yet.");
  }
  return h("div", { class: "table-wrap" }, h("table", { class: "table recordings", "aria-label": "Recordings" },
    h("thead", {}, h("tr", {},
      h("th", { scope: "col" }, h("span", { class: "visually-hidden" }, "Select for comparison")),
      h("th", { scope: "col" }, "#"), h("th", { scope: "col" }, "Role"), h("th", { scope: "col" }, "Motion"),
      h("th", { scope: "col", class: "opt" }, "Method"), h("th", { scope: "col" }, "Status"), h("th", { scope: "col", class: "num opt" }, "Duration"),
      h("th", { scope: "col" }, "Key metrics"), h("th", { scope: "col" }, h("span", { class: "visually-hidden" }, "Actions")))),
    h("tbody", {}, recordings.map((r) => {
      const box = h("input", { type: "checkbox", id: `select-${r.id}`, checked: selected.has(r.id), disabled: r.status !== "done",
        "aria-label": `Select recording ${r.id} (${r.motion || r.role}) for comparison` });
      box.addEventListener("change", () => onSelect && onSelect(r.id, box.checked));
      const refState = referenceState(r.id);
      return h("tr", { "data-recording-id": r.id, "data-status": r.status },
        h("td", {}, box),
        h("td", {}, String(r.id)),
        h("td", {}, ROLE_LABELS[r.role] || r.role),
        h("td", {}, r.motion || "–"),
        h("td", { class: "opt" }, r.method || "–"),
        h("td", { class: "status-cell" }, statusBadge(r),
          r.status === "processing" || r.status === "queued" ? progressBar(r.progress_pct, `Recording ${r.id} processing`) : null,
          r.status === "failed" && r.error ? coachMessage(cleanMessage(r.error), "p", { class: "form-error small" }) : null,
          refState ? h("p", { class: "hint" }, `Reference: ${refState}`) : null),
        h("td", { class: "num opt" }, r.summary ? duration(r.summary.duration_s) : "–"),
        h("td", {}, keyMetrics(r, calibration)),
        h("td", { class: "actions" },
          h("a", { class: "btn btn-small", href: href(`/recordings/${r.id}`), "aria-label": `${r.status === "failed" ? "Details of" : "Review"} recording ${r.id} (${r.motion || r.role})` },
            r.status === "failed" ? "Details" : "Review"),
          onDelete && can("delete") ? h("button", { type: "button", class: "btn btn-small btn-danger-outline", id: `delete-recording-${r.id}`,
            "aria-label": `Delete recording ${r.id} (${r.motion || r.role})`, onclick: () => onDelete(r) }, "Delete…") : null));
    }))));
}

export function calibrationCard(session) {
  const cal = session.calibration;
  const body = [];
  if (cal && cal.status === "accepted") {
    body.push(h("p", {}, "Trials in this session use the calibration from still recording #", String(cal.still_recording_id ?? "–"),
      " and AA recording #", String(cal.aa_recording_id ?? "–"), "."));
    body.push(qualityList(cal.quality));
  } else {
    body.push(h("p", {}, "Upload a still-standing and an AA-rotation recording (or calibrate in a live session). Until then trials are processed without sensor-to-segment calibration."));
  }
  return h("section", { class: "card", "aria-labelledby": "cal-title" },
    h("div", { class: "card-head" }, h("h2", { id: "cal-title" }, "Calibration"), calibrationText(cal)), body);
}

export async function sessionView(root, route, ctx) {
  const id = route.params.id;
  let session = await api.getSession(id);
  const methods = await loadMethods();
  ctx.setCrumbs([{ label: "Athletes", href: href("/athletes") },
    { label: session.athlete_name || `Athlete ${session.athlete_id}`, href: href(`/athletes/${session.athlete_id}`) },
    { label: `Session ${date(session.date)}` }]);
  const selected = new Set();
  const tableSlot = h("div", {});
  const compareButton = h("button", { type: "button", class: "btn", id: "compare-selected", disabled: true }, "Compare selected (0/2)");
  compareButton.addEventListener("click", () => {
    const [a, b] = [...selected];
    location.hash = href("/compare", { a, b });
  });
  const calSlot = h("div", {});

  function renderTable() {
    mount(tableSlot, recordingsTable(session.recordings || [], {
      selected,
      calibration: session.calibration,
      onDelete: async (r) => {
        if (await deleteRecording(r)) { selected.delete(r.id); ctx.toast(`Deleted recording #${r.id}.`); poll(); }
      },
      onSelect: (rid, on) => {
        if (on) selected.add(rid); else selected.delete(rid);
        while (selected.size > 2) selected.delete([...selected][0]);
        compareButton.disabled = selected.size !== 2;
        compareButton.textContent = `Compare selected (${selected.size}/2)`;
        renderTable();
      },
    }));
    mount(calSlot, calibrationCard(session));
  }

  let lastStatuses = "";
  async function poll() {
    try {
      session = await api.getSession(id);
      const statuses = (session.recordings || []).map((r) => `${r.id}:${r.status}:${Math.round(r.progress_pct || 0)}:${referenceState(r.id)}`).join(",")
        + `|cal:${session.calibration ? `${session.calibration.status}:${session.calibration.still_recording_id}:${session.calibration.aa_recording_id}` : "none"}`;
      if (statuses !== lastStatuses) {
        const before = lastStatuses;
        lastStatuses = statuses;
        renderTable();
        if (before) ctx.announce(describeStatuses(session.recordings || []));
      }
    } catch (e) { ctx.toast(e.message, "error"); }
  }
  // Poll every second while something is queued/processing, else every 5 s
  // (another device may upload, or the calibration may settle after the last job).
  let ticks = 0;
  const timer = setInterval(() => {
    ticks += 1;
    const busy = (session.recordings || []).some((r) => r.status === "queued" || r.status === "processing") ||
      (session.recordings || []).some((r) => ["waiting", "sending"].includes(referenceState(r.id)));
    if (busy || ticks % 5 === 0) poll();
  }, 1000);
  ctx.onCleanup(() => clearInterval(timer));

  const upload = can("write") ? uploadPanel(session, {
    methods,
    onUploaded: (item, response) => {
      if (item.reference) queueReference(response.id, item.reference, () => poll());
      poll();
    },
  }) : null;
  const deleteButton = can("delete") ? h("button", { type: "button", class: "btn btn-danger-outline", id: "delete-session" }, "Delete session…") : null;
  deleteButton?.addEventListener("click", async () => {
    const n = (session.recordings || []).length;
    const what = `the session of ${date(session.date)} of ${session.athlete_name || "the athlete"}`;
    const done = await confirmDialog({
      title: `Delete ${what}?`,
      message: `This deletes ${what} with its ${n} recording${n === 1 ? "" : "s"}, their stored files and live stream. It cannot be undone.`,
      confirmLabel: "Delete session",
      action: () => api.deleteSession(id),
    });
    if (done) { ctx.toast(`Deleted the session of ${date(session.date)}.`); location.hash = href(`/athletes/${session.athlete_id}`); }
  });
  lastStatuses = "";
  renderTable();
  mount(root,
    h("div", { class: "page-head" },
      h("div", {}, h("h1", {}, `${session.athlete_name || "Athlete"} — ${date(session.date)}`),
        h("p", { class: "lede" }, `${{ left: "Left leg", both: "Both legs" }[session.side] || "Right leg"}${session.notes ? ` · ${session.notes}` : ""}`)),
      h("div", { class: "head-actions" }, can("write") ? editButton("session", session, (s) => {
        ctx.toast(s.side !== session.side ? `Saved: the session is for the ${s.side} leg now; its recordings are processed again.` : "Saved.");
        ctx.rerender();
      }) : null, !upload ? null : [
        h("button", { type: "button", class: "btn btn-large", id: "goto-upload", onclick: () => {
          const zone = document.getElementById("upload");
          zone.scrollIntoView({ behavior: "smooth", block: "start" });
          zone.querySelector("input[type=file]")?.focus({ preventScroll: true });
        } }, "⇪ Add recordings"),
        h("a", { class: "btn btn-primary btn-large", href: href(`/sessions/${id}/live`) }, "▶ Start live session")], deleteButton)),
    h("section", { class: "card", "aria-labelledby": "recordings-title" },
      h("div", { class: "card-head" }, h("h2", { id: "recordings-title" }, "Recordings"), compareButton),
      tableSlot),
    exportsCard(session, ctx),
    upload ? h("div", { class: "grid-2-1" }, upload, calSlot) : calSlot);
}

/** Ask, then delete recording `r` (resolves to true when deleted). */
export function deleteRecording(r) {
  const what = `recording #${r.id} (${ROLE_LABELS[r.role] || r.role}${r.motion ? `, ${r.motion}` : ""})`;
  return confirmDialog({
    title: `Delete ${what}?`,
    message: `This deletes ${what}, its uploaded files and results. It cannot be undone.`,
    confirmLabel: "Delete recording",
    action: () => api.deleteRecording(r.id),
  });
}

export function describeStatuses(recordings) {
  const count = (st) => recordings.filter((r) => r.status === st).length;
  const parts = [];
  if (count("processing")) parts.push(`${count("processing")} processing`);
  if (count("queued")) parts.push(`${count("queued")} queued`);
  if (count("done")) parts.push(`${count("done")} done`);
  if (count("failed")) parts.push(`${count("failed")} failed`);
  return `Recordings: ${parts.join(", ") || "none"}.`;
}
