// The video beside the knee-angle plot (docs/api.md, "Videos"): the recording's video played
// from the server with range requests, a cursor on the plot that follows the video, a click on
// the plot that seeks the video, playback at 0.25×/0.5×/1×, the stride under the cursor marked
// in the strides table, and the synchronisation: go to the landing the sensors saw, step frame
// by frame to the contact in the video, save the offset (video time = recording time + offset).
import { api, uploadForm } from "../api.js";
import { can } from "../auth.js";
import { confirmDialog } from "./dialog.js";
import { h, mount } from "../dom.js";
import { bytes, num } from "../format.js";

export const RATES = [0.25, 0.5, 1];
export const ASSUMED_FPS = 30;
const CURSOR = "video-cursor";
const ACCEPT = "video/mp4,video/webm,video/quicktime,.mp4,.m4v,.mov,.webm";

/** The frame shown at video time `t` (s) at `fps` (pure): frame k covers [k/fps, (k+1)/fps). */
export function frameAt(t, fps) {
  return Math.max(0, Math.floor(t * fps + 1e-6));
}

/** Where to seek to show frame `k` (pure): its middle, so that rounding never shows its neighbour. */
export function frameSeekTime(k, fps) {
  return (Math.max(0, k) + 0.5) / fps;
}

/** Recording time of a video time, and back (pure): video = recording + offset. */
export const toRecording = (videoT, offset) => videoT - offset;
export const toVideo = (recT, offset) => recT + offset;

/** The offset that puts frame `k` at the recording's event time `eventT` (pure): the frame's own time. */
export function offsetFor(k, fps, eventT) {
  return k / fps - eventT;
}

/** The index of the stride or repetition containing recording time `t`, else -1 (pure). */
export function strideAt(items, t) {
  return (items || []).findIndex((s) => s.t_start_s <= t && t < s.t_end_s);
}

/** Add (once) the vertical cursor line to a drawn Plotly plot; returns its index in layout.shapes. */
function addCursor(plot) {
  const shapes = [...((plot.layout && plot.layout.shapes) || [])];
  let i = shapes.findIndex((s) => s.name === CURSOR);
  if (i < 0) {
    shapes.push({ type: "line", name: CURSOR, xref: "x", yref: "paper", x0: 0, x1: 0, y0: 0, y1: 1,
      line: { color: "#b3261e", width: 2 } });
    i = shapes.length - 1;
    window.Plotly.relayout(plot, { shapes });
  }
  return i;
}

/**
 * Mount the video panel in `slot`. `plot`: the angle plot's element (drawn, or `plotReady` resolves
 * when it is); `strides`: GET /strides' body; `tableRoot`: where the strides table's rows are.
 */
export async function videoPanel(slot, { recording, plot, plotReady, strides, tableRoot, ctx }) {
  const list = await api.listVideos(recording.id).catch(() => []);
  if (!list.length) {
    mount(slot, can("write") ? attachForm(recording, ctx) : null);
    return;
  }
  await plotReady;
  mount(slot, player(list[list.length - 1], { plot, strides, tableRoot, ctx }));
  if (window.Plotly && plot.layout) await window.Plotly.Plots.resize(plot); // the plot now shares its row
}

function attachForm(recording, ctx) {
  const input = h("input", { type: "file", id: "video-file", class: "file-input", accept: ACCEPT });
  const status = h("p", { class: "hint", id: "video-upload-status", role: "status" });
  input.addEventListener("change", async () => {
    const file = input.files[0];
    if (!file) return;
    const form = new FormData();
    form.append("file", file);
    try {
      await uploadForm(`/api/recordings/${recording.id}/videos`, form,
        (frac) => { status.textContent = `Uploading ${file.name}: ${Math.round(100 * frac)} % of ${bytes(file.size)}`; });
      ctx.toast("Video attached.");
      ctx.rerender();
    } catch (e) { status.textContent = `⚠ ${file.name}: ${e.message}`; }
  });
  return h("div", { class: "video-attach" }, h("label", { class: "btn file-button" }, "Attach a video…", input),
    h("span", { class: "hint" }, " MP4, MOV or WebM from a phone: it plays beside the angle."), status);
}

function player(video, { plot, strides, tableRoot, ctx }) {
  let offset = video.offset_s;
  const fps = video.frame_rate_hz || ASSUMED_FPS;
  const fpsKnown = Boolean(video.frame_rate_hz);
  let cursorIndex = null;
  let pending = false;
  let sync = null; // GET /sync's body once asked
  const items = (strides && strides.items) || [];
  const el = h("video", { id: "review-video", src: video.content_url, preload: "metadata", controls: true,
    playsinline: true, muted: true, "aria-label": `Video ${video.name}` });
  const readout = h("p", { class: "video-readout", id: "video-readout", "aria-live": "off" });
  const fpsNote = h("span", { id: "video-fps" });
  const offsetNote = h("span", { id: "video-offset" });
  const syncBox = h("div", { class: "video-sync", id: "video-sync" });

  const showOffset = () => {
    offsetNote.textContent = `Offset ${num(offset, 3)} s${video.synced_at ? "" : " (not synchronised yet)"}`;
    fpsNote.textContent = fpsKnown ? `${num(fps, 2)} fps` : `frame rate unknown (${ASSUMED_FPS} fps assumed)`;
  };
  const update = () => {
    pending = false;
    const t = toRecording(el.currentTime, offset);
    readout.textContent = `Video ${num(el.currentTime, 3)} s · frame ${frameAt(el.currentTime, fps)} · recording ${num(t, 3)} s`;
    if (cursorIndex !== null) { // found by name: another layer (the bout bands) may have redrawn the shapes
      cursorIndex = addCursor(plot);
      window.Plotly.relayout(plot, { [`shapes[${cursorIndex}].x0`]: t, [`shapes[${cursorIndex}].x1`]: t });
    }
    const i = strideAt(items, t);
    for (const row of (tableRoot || document).querySelectorAll("tr[data-stride-index]")) {
      const on = Number(row.dataset.strideIndex) === i;
      row.classList.toggle("current", on);
      if (on) row.setAttribute("aria-current", "true"); else row.removeAttribute("aria-current");
    }
  };
  const schedule = () => { if (!pending) { pending = true; requestAnimationFrame(update); } };
  const seekVideo = (t) => { el.currentTime = Math.min(Math.max(0, t), Number.isFinite(el.duration) ? el.duration : t); };
  const step = (n) => { el.pause(); seekVideo(frameSeekTime(frameAt(el.currentTime, fps) + n, fps)); };

  // the cursor follows every frame shown while playing (requestVideoFrameCallback), and every seek
  const onFrame = () => { schedule(); el.requestVideoFrameCallback(onFrame); };
  if (el.requestVideoFrameCallback) el.requestVideoFrameCallback(onFrame);
  for (const ev of ["seeked", "timeupdate", "loadedmetadata", "ratechange"]) el.addEventListener(ev, schedule);

  cursorIndex = window.Plotly && plot.layout ? addCursor(plot) : null;
  if (plot.on) {
    plot.on("plotly_click", (ev) => {
      const x = ev && ev.points && ev.points.length ? Number(ev.points[0].x) : NaN;
      if (!Number.isFinite(x)) return;
      const vt = toVideo(x, offset);
      if (Number.isFinite(el.duration) && (vt < 0 || vt > el.duration)) {
        ctx.toast(`The video does not show t = ${num(x, 2)} s of the recording.`, "error");
        return;
      }
      el.pause();
      seekVideo(vt);
    });
  }

  const pressRate = (rate) => rateButtons.forEach((b) => b.setAttribute("aria-pressed", Number(b.dataset.rate) === rate ? "true" : "false"));
  // the button shows the new rate at once (the "ratechange" event comes later; it also covers other changes)
  const rateButtons = RATES.map((r) => h("button", { type: "button", class: "btn btn-small", "data-rate": String(r),
    "aria-pressed": r === 1 ? "true" : "false", onclick: () => { el.playbackRate = r; pressRate(r); } }, `${r}×`));
  el.addEventListener("ratechange", () => pressRate(el.playbackRate));
  const stepBack = h("button", { type: "button", class: "btn btn-small", id: "frame-back", title: "One frame back (,)",
    "aria-label": "One frame back", onclick: () => step(-1) }, "◀ 1 frame");
  const stepFwd = h("button", { type: "button", class: "btn btn-small", id: "frame-forward", title: "One frame forward (.)",
    "aria-label": "One frame forward", onclick: () => step(1) }, "1 frame ▶");

  const panel = h("div", { class: "video-panel has-video", tabindex: "0", "aria-label": "Video of the recording" },
    el, readout,
    h("div", { class: "video-controls" }, stepBack, stepFwd, h("span", { class: "video-rates", role: "group", "aria-label": "Playback speed" }, rateButtons)),
    h("p", { class: "hint" }, video.name, " · ", fpsNote, " · ", offsetNote, ". Click the plot to see that moment; keys , and . step one frame."),
    can("write") ? syncBox : null,
    can("delete") ? h("p", {}, h("button", { type: "button", class: "btn btn-danger-outline btn-small", id: "delete-video",
      onclick: async () => {
        const done = await confirmDialog({ title: `Remove the video ${video.name}?`,
          message: "This deletes the video and its synchronisation from the server; the recording stays. It cannot be undone.",
          confirmLabel: "Remove video", action: () => api.deleteVideo(video.id) });
        if (done) { ctx.toast("Video removed."); ctx.rerender(); }
      } }, "Remove video…")) : null);
  panel.addEventListener("keydown", (ev) => {
    if (ev.target instanceof HTMLInputElement || ev.target instanceof HTMLSelectElement) return;
    if (ev.key === "," || (ev.key === "ArrowLeft" && ev.target !== el)) { step(-1); ev.preventDefault(); }
    if (ev.key === "." || (ev.key === "ArrowRight" && ev.target !== el)) { step(1); ev.preventDefault(); }
  });

  // synchronisation: the impacts in the sensors' data, the contact frame chosen by the coach
  const syncStatus = h("p", { class: "hint", id: "sync-status", role: "status" });
  const eventSelect = h("select", { id: "sync-event", "aria-label": "Impact to synchronise on" });
  const goButton = h("button", { type: "button", class: "btn", id: "sync-go" }, "Find the landing");
  const saveButton = h("button", { type: "button", class: "btn btn-primary", id: "sync-save", disabled: true }, "Save offset");
  const chosen = () => sync && sync.impacts[Number(eventSelect.value)];
  const goToEvent = () => {
    const imp = chosen();
    el.pause();
    seekVideo(frameSeekTime(frameAt(toVideo(imp.contact_t_s, offset), fps), fps));
    syncStatus.textContent = `The sensors felt the contact at ${num(imp.contact_t_s, 3)} s (${num(imp.peak_m_s2 / 9.81, 1)} g). `
      + "Step frame by frame to the first frame where the foot touches the ground, then save.";
    saveButton.disabled = false;
  };
  goButton.addEventListener("click", async () => {
    if (!sync) {
      try { sync = await api.videoSync(video.id); } catch (e) { syncStatus.textContent = `⚠ ${e.message}`; return; }
      mount(eventSelect, sync.impacts.map((imp, i) => h("option", { value: String(i), selected: i === sync.best },
        `${imp.landing ? "Landing" : "Impact"} at ${num(imp.contact_t_s, 2)} s (${num(imp.peak_m_s2 / 9.81, 1)} g)`)));
      eventSelect.hidden = false;
      goButton.textContent = "Go to the impact";
    }
    goToEvent();
  });
  eventSelect.addEventListener("change", goToEvent);
  saveButton.addEventListener("click", async () => {
    const imp = chosen();
    const next = offsetFor(frameAt(el.currentTime, fps), fps, imp.contact_t_s);
    try {
      const saved = await api.updateVideo(video.id, { offset_s: Math.round(next * 1e6) / 1e6 });
      offset = saved.offset_s; video.synced_at = saved.synced_at;
      showOffset(); schedule();
      syncStatus.textContent = `Saved: the video is ${num(offset, 3)} s ahead of the recording.`;
      ctx.toast("Video synchronised.");
    } catch (e) { syncStatus.textContent = `⚠ ${e.message}`; }
  });
  eventSelect.hidden = true;
  mount(syncBox, h("h3", {}, "Synchronise with the sensors"),
    h("div", { class: "inline-form" }, goButton, eventSelect, saveButton), syncStatus);
  showOffset();
  schedule();
  return panel;
}
