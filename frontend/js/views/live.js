// The live page: calibration wizard (still 10 s -> AA 20 s -> accept/redo),
// then the live knee angle (moving window), the current angle as a large
// number and per-stride peak flexion as strides complete.
import { api } from "../api.js";
import { can } from "../auth.js";
import { gatewayPanel } from "../components/gateway.js";
import { boutList } from "../components/live_strides.js";
import { beep, checkTarget, loadTarget, targetEditor } from "../components/targets.js";
import { qualityList } from "../components/quality.js";
import { sensorsPanel } from "../components/sensors.js";
import { h, mount, svg } from "../dom.js";
import { date, num } from "../format.js";
import { countdown, decimate, healthView, LiveClient, motionCalibrationNote, phaseView, STEPS } from "../live.js";
import { clockText, dataFlow, EXPECTS_DATA } from "../live_signal.js";
import { draw, liveFigure, liveYTop } from "../plots.js";
import { href } from "../router.js";

const WINDOW_S = 10;
const DISPLAY_HZ = 100;

/** Front-view athlete with the two sensors; in "aa" the measured leg swings sideways. */
export function athleteIllustration(mode, side = "right") {
  const legSign = side === "left" ? 1 : -1; // the athlete's right leg is on the viewer's left
  const hipX = 100 + legSign * 14;
  const otherHipX = 100 - legSign * 14;
  const leg = svg("g", { class: mode === "aa" ? "leg-swing" : "", style: `transform-origin:${hipX}px 150px; --swing:${legSign * 22}deg` },
    svg("line", { x1: hipX, y1: 150, x2: hipX, y2: 215, class: "limb limb-measured" }),
    svg("line", { x1: hipX, y1: 215, x2: hipX, y2: 280, class: "limb limb-measured" }),
    svg("rect", { x: hipX - 9, y: 172, width: 18, height: 22, rx: 3, class: "sensor" }),
    svg("rect", { x: hipX - 9, y: 236, width: 18, height: 22, rx: 3, class: "sensor" }),
    svg("circle", { cx: hipX, cy: 215, r: 5, class: "joint" }));
  const children = [
    svg("title", {}, mode === "aa"
      ? "Keep the knee straight and swing the measured leg sideways (out and back in) for 20 seconds."
      : "Stand upright and still on both legs for 10 seconds."),
    svg("circle", { cx: 100, cy: 40, r: 18, class: "body" }),
    svg("line", { x1: 100, y1: 58, x2: 100, y2: 150, class: "limb" }),
    svg("line", { x1: 100, y1: 78, x2: 66, y2: 140, class: "limb" }),
    svg("line", { x1: 100, y1: 78, x2: 134, y2: 140, class: "limb" }),
    svg("line", { x1: otherHipX, y1: 150, x2: otherHipX, y2: 280, class: "limb" }),
    svg("line", { x1: 86, y1: 150, x2: 114, y2: 150, class: "limb" }),
    leg,
  ];
  if (mode === "aa") {
    const tipX = hipX + legSign * 52;
    children.push(svg("path", { d: `M ${hipX} 292 Q ${hipX + legSign * 30} 294 ${tipX} 274`, class: "arrow" }));
    children.push(svg("path", { d: `M ${tipX} 274 l ${-legSign * 2} 10 M ${tipX} 274 l ${-legSign * 10} 2`, class: "arrow" }));
  }
  return svg("svg", { viewBox: "0 0 200 310", class: `illustration illustration-${mode}`, role: "img",
    "aria-label": mode === "aa" ? "AA rotation: straight leg, out to the side and back" : "Stand still" }, ...children);
}

export function stepsList(currentStep) {
  const idx = STEPS.findIndex((s) => s.key === currentStep);
  return h("ol", { class: "steps", "aria-label": "Calibration steps" }, STEPS.map((s, i) => h("li", {
    class: `step ${i < idx ? "step-done" : ""} ${i === idx ? "step-current" : ""}`, "aria-current": i === idx ? "step" : null },
  h("span", { class: "step-num", "aria-hidden": "true" }, i < idx ? "✓" : String(i + 1)),
  h("span", { class: "step-label" }, s.label, i < idx ? h("span", { class: "visually-hidden" }, " (done)") : null),
  h("span", { class: "step-short" }, s.short))));
}

export async function liveView(root, route, ctx) {
  const id = route.params.id;
  const session = await api.getSession(id);
  ctx.setCrumbs([{ label: "Athletes", href: href("/athletes") },
    { label: session.athlete_name || "Athlete", href: href(`/athletes/${session.athlete_id}`) },
    { label: `Session ${date(session.date)}`, href: href(`/sessions/${id}`) }, { label: "Live" }]);
  const side = session.side || "right";
  const st = { phase: null, snapshot: {}, connected: false, still: {}, aa: {}, motion: {}, result: null, error: null, strides: [], rate: null };

  const banner = h("div", { class: "live-status", id: "live-status", role: "status", "aria-live": "polite" });
  const stepsSlot = h("div", {});
  const panel = h("section", { class: "card live-panel", id: "live-panel", "aria-live": "polite" });
  const errorSlot = h("div", { class: "live-error", id: "live-error", role: "alert" });
  const angleNumber = h("div", { class: "angle-number", id: "current-angle", "aria-live": "off" }, "–");
  const healthLine = h("p", { class: "hint live-health", id: "live-health" }, "");
  const lastSampleLine = h("p", { class: "live-last-sample", id: "last-sample", hidden: true });
  const liveCounts = h("p", { class: "live-counts", id: "live-counts" });
  const strideBody = h("div", { id: "stride-body" });
  const strideTitle = h("h2", { id: "strides-title" }, "Peak flexion per stride");
  let target = loadTarget(session.athlete_id);
  const plot = h("div", { class: "plot plot-live", id: "live-plot", role: "img", "aria-label": "Live knee flexion angle, last 10 seconds" });
  const liveArea = h("section", { class: "live-area", "aria-label": "Live knee angle", hidden: true },
    h("div", { class: "card live-plot-card" }, plot),
    h("div", { class: "live-side" },
      h("div", { class: "card angle-card", id: "angle-card" }, h("div", { class: "metric-label" }, "Knee flexion now"),
        h("div", { class: "angle-row" }, angleNumber, h("span", { class: "angle-unit" }, "°")), lastSampleLine, liveCounts, healthLine),
      h("div", { class: "card strides-card" }, strideTitle,
        h("p", { class: "hint" }, "Large: swing peak (or a repetition's peak). Newest first."),
        strideBody)));
  const targets = can("live") ? h("section", { class: "card targets-card", "aria-label": "Target for the athlete" },
    targetEditor(session.athlete_id, (t) => { target = t; renderStrides(); })) : null;

  // --- live trace: points are buffered and drawn once per animation frame
  let pending = { t: [], y: [] }, frame = null, lastAngle = null, tLast = null, plotted = false, yTop = 100;
  let health = null, healthText = "";
  // when the page last saw new samples, and since when it waits for them (trouble is said from there)
  let lastDataMs = null, waitSinceMs = Date.now();
  const openedMs = Date.now();
  function flushPlot() {
    frame = null;
    if (!pending.t.length || !window.Plotly) return;
    if (!plotted) { draw(plot, liveFigure(WINDOW_S), { staticPlot: true, responsive: true }); plotted = true; }
    const maxPoints = WINDOW_S * DISPLAY_HZ * 1.2;
    window.Plotly.extendTraces(plot, { x: [pending.t], y: [pending.y] }, [0], maxPoints);
    yTop = liveYTop(yTop, pending.y);
    window.Plotly.relayout(plot, { "xaxis.range": [Math.max(0, tLast - WINDOW_S), Math.max(WINDOW_S, tLast)], "yaxis.range": [-10, yTop] });
    pending = { t: [], y: [] };
    angleNumber.textContent = num(lastAngle, 0);
    if (healthLine.textContent !== healthText) healthLine.textContent = healthText;
  }
  function onAngle(msg) {
    if (!msg.t || !msg.t.length) return;
    if (msg.history) { // the last seconds, sent when the page (re)opens: they replace what is drawn
      pending = { t: [], y: [] }; plotted = false;
      if (window.Plotly) window.Plotly.purge(plot);
    } else {
      lastDataMs = Date.now();
    }
    const d = decimate(msg.t, msg.knee_flexion_deg, st.rate || st.snapshot.sample_rate_hz, DISPLAY_HZ);
    pending.t.push(...d.t); pending.y.push(...d.y);
    tLast = msg.t[msg.t.length - 1];
    lastAngle = msg.knee_flexion_deg[msg.knee_flexion_deg.length - 1];
    ({ health, text: healthText } = healthView(health, msg.flags, tLast));
    if (liveArea.hidden) { liveArea.hidden = false; }
    if (!frame) frame = requestAnimationFrame(flushPlot);
  }
  function renderStrides() {
    const last = st.strides[st.strides.length - 1];
    strideTitle.textContent = last && last.kind === "repetition" ? "Peak flexion per repetition" : "Peak flexion per stride";
    mount(strideBody, boutList(st.strides, target));
  }
  function onStride(msg) {
    if (st.strides.some((s) => s.index === msg.index)) return; // sent again when the socket reopens
    st.strides.push(msg);
    renderStrides();
    const verdict = checkTarget(msg, target);
    if (verdict && !verdict.ok && target.sound && Date.now() - openedMs > 1500) beep();
  }

  // --- buttons
  async function request(phase) {
    mount(errorSlot);
    st.lastError = null;
    try {
      await api.livePhase(id, phase);
    } catch (e) {
      showError(e.message);
    }
  }
  function showError(message) {
    st.lastError = message;
    mount(errorSlot, h("p", { class: "form-error big-error" }, "⚠ ", message));
  }
  // a role without live control (an athlete) sees the session, without its buttons
  const control = can("live");
  const btn = (label, phase, { primary = false, id: bid } = {}) => !control ? null : h("button", {
    type: "button", class: `btn btn-large ${primary ? "btn-primary" : ""}`, id: bid || `btn-${phase}`, onclick: () => request(phase),
  }, label);

  // --- panel per phase
  const refs = {};
  function renderPanel() {
    const pv = paintBanner(true);
    mount(stepsSlot, stepsList(pv.step));
    const streaming = ["live", "stopping", "stopped"].includes(st.phase);
    stepsSlot.hidden = streaming || st.phase === "motion_calibrating"; // live: the trace gets the room; no still/AA steps
    panel.classList.toggle("compact", streaming);
    const calibrated = session.calibration && session.calibration.status === "accepted";
    let content;
    let focus = null;
    switch (st.phase) {
      case null:
        content = [h("p", { class: "big-text" }, "Connecting…")];
        break;
      case "idle": {
        focus = btn("Start: stand still (10 s)", "still", { primary: true });
        content = [h("div", { class: "wizard" }, athleteIllustration("still", side),
          h("div", { class: "wizard-text" }, h("h2", {}, "1 · Stand still"),
            h("p", { class: "big-text" }, "Athlete stands upright, legs straight, weight on both feet, and does not move for 10 seconds."),
            !st.snapshot.connected_gateway ? h("div", { class: "hint" }, "Waiting for the sensors: start the sensor gateway (the Sensors panel says how).",
              h("details", { class: "raw-details" }, h("summary", {}, "Details: replay a file instead"),
                h("code", {}, `kneetrack stream FILE --url ws://${location.host}/ws/sessions/${id}/ingest`))) : null,
            h("div", { class: "button-row" }, focus,
              calibrated && control ? h("button", { type: "button", class: "btn btn-large", id: "btn-skip", onclick: () => request("live") }, "Use the session's calibration and go live") : null),
            !control ? null : h("p", { class: "hint" }, "No time for the calibration? ",
              h("button", { type: "button", class: "btn", id: "btn-motion", onclick: () => request("motion") }, "Find it from the motion"),
              " — the athlete stands still for 2 s, then walks, runs or squats; the angles start after about 5 s of motion.")))];
        break;
      }
      case "motion_calibrating":
        refs.motion = h("div", { class: "meter", id: "motion-progress" });
        refs.motionHint = h("p", { class: "feedback", id: "motion-hint", "aria-live": "polite" }, "Stand still for 2 s, then start moving…");
        content = [h("div", { class: "wizard-text" }, h("h2", {}, "Calibration from the motion"),
          h("p", { class: "big-text" }, "Stand still for 2 seconds with straight legs, then walk, run or squat as usual. The knee axis is found from the first seconds of motion; the live angle then starts, from the beginning."),
          refs.motion, refs.motionHint,
          h("div", { class: "button-row" }, btn("Cancel: calibrate with still standing instead", "redo")))];
        break;
      case "still":
        refs.count = h("div", { class: "countdown", id: "countdown", "aria-live": "off" }, String(countdown(st.still.elapsed_s, st.still.duration_s ?? 10)));
        refs.stillFeedback = h("p", { class: "feedback", id: "still-feedback" }, "Hold still…");
        content = [h("div", { class: "wizard" }, athleteIllustration("still", side),
          h("div", { class: "wizard-text" }, h("h2", {}, "1 · Stand still"), refs.count,
            h("p", { class: "big-text" }, "seconds left — don't move"), refs.stillFeedback,
            h("div", { class: "button-row" }, btn("Cancel", "redo", { id: "btn-cancel" }))))];
        break;
      case "still_done":
        focus = btn("Start: AA rotation (20 s)", "aa", { primary: true });
        content = [h("div", { class: "wizard" }, athleteIllustration("aa", side),
          h("div", { class: "wizard-text" }, h("h2", {}, "2 · AA rotation"),
            h("p", { class: "big-text" }, "Knee straight: lift the measured leg out to the side (about 30°) and back, again and again, for 20 seconds."),
            h("div", { class: "button-row" }, focus, btn("Redo still standing", "redo"))))];
        break;
      case "aa":
        refs.count = h("div", { class: "countdown", id: "countdown", "aria-live": "off" }, String(countdown(st.aa.elapsed_s, st.aa.duration_s ?? 20)));
        refs.amp = h("div", { class: "meter", id: "aa-amplitude" });
        refs.axis = h("div", { class: "meter", id: "aa-axis" });
        refs.hint = h("p", { class: "feedback", id: "aa-hint", "aria-live": "polite" }, "Swing the straight leg sideways…");
        content = [h("div", { class: "wizard" }, athleteIllustration("aa", side),
          h("div", { class: "wizard-text" }, h("h2", {}, "2 · AA rotation"),
            h("div", { class: "countdown-row" }, refs.count, h("span", { class: "big-text" }, "seconds left")),
            refs.amp, refs.axis, refs.hint,
            h("div", { class: "button-row" }, btn("Cancel", "redo", { id: "btn-cancel" }))))];
        break;
      case "calibrating":
        content = [h("p", { class: "big-text" }, "⟳ Computing the calibration…")];
        break;
      case "review": {
        const q = st.result && st.result.quality;
        focus = btn("✓ Accept calibration", "accept", { primary: true });
        content = [h("h2", {}, "3 · Check the calibration"),
          h("p", { class: "big-text" }, "Accept if the athlete did both tasks as asked; otherwise redo."),
          h("div", { class: "button-row" }, focus, btn("↺ Redo", "redo")),
          qualityList(q)];
        break;
      }
      case "ready":
        focus = btn("▶ Go live", "live", { primary: true });
        content = [h("h2", {}, "4 · Live"), h("p", { class: "big-text" }, "Calibration accepted. Start the treadmill and go live."),
          h("div", { class: "button-row" }, focus, btn("↺ Redo calibration", "redo"))];
        break;
      case "live": {
        focus = btn("■ Stop and save", "stop", { primary: true });
        const note = motionCalibrationNote(st.result && st.result.quality);
        content = [h("div", { class: "live-controls" }, h("span", { class: "big-text" }, "Streaming. The recording is saved when you stop."), focus),
          note ? h("p", { class: "hint", id: "calibration-note" }, note) : null];
        break;
      }
      case "stopping":
        content = [h("p", { class: "big-text" }, "Storing the recording…")];
        break;
      case "stopped": {
        const rid = st.snapshot.recording_id;
        focus = btn("▶ Go live again", "live", { primary: true });
        content = [h("h2", {}, "Stopped"),
          rid ? h("p", { class: "big-text" }, "Saved as ", h("a", { href: href(`/recordings/${rid}`), id: "stopped-recording" }, `recording #${rid}`), ": review it like an upload.")
            : h("p", { class: "big-text" }, "The stream is stored."),
          h("div", { class: "button-row" }, focus, h("a", { class: "btn btn-large", href: href(`/sessions/${id}`) }, "Back to the session"))];
        break;
      }
      default:
        content = [h("p", { class: "big-text" }, `The server reports the phase “${st.phase}”, which this page does not know.`)];
    }
    mount(panel, content);
    liveArea.hidden = !(st.phase === "live" || st.phase === "stopping" || st.phase === "stopped" || tLast !== null);
    if (focus && panel.contains(document.activeElement) === false && !["INPUT", "SELECT", "TEXTAREA"].includes(document.activeElement?.tagName)) {
      focus.focus({ preventScroll: true });
    }
    updateFeedback();
  }

  function meter(el, label, value, max, text, ok) {
    if (!el) return;
    const pct = Math.max(0, Math.min(100, (100 * (value || 0)) / max));
    mount(el, h("div", { class: "meter-label" }, label, h("strong", {}, ` ${text}`), h("span", { class: ok ? "ok" : "not-ok" }, ok ? " ✓ good" : " ✗ not yet")),
      h("div", { class: "meter-track", role: "meter", "aria-valuemin": 0, "aria-valuemax": max, "aria-valuenow": value || 0, "aria-label": label },
        h("div", { class: `meter-fill ${ok ? "ok" : ""}`, style: `width:${pct}%` })));
  }

  function updateFeedback() {
    if (st.phase === "motion_calibrating" && refs.motion && typeof st.motion.moving_s === "number") {
      meter(refs.motion, "Motion so far", st.motion.moving_s, st.motion.needed_motion_s || 5, `${num(st.motion.moving_s)} s`, (st.motion.progress || 0) >= 1);
      refs.motionHint.textContent = st.motion.hint || "Keep moving…";
    }
    if (st.phase === "still" && refs.count) {
      refs.count.textContent = String(countdown(st.still.elapsed_s, st.still.duration_s ?? 10));
      if (typeof st.still.gyr_rms_deg_s === "number" && refs.stillFeedback) {
        refs.stillFeedback.textContent = `Movement ${num(st.still.gyr_rms_deg_s)} °/s RMS — ${st.still.gyr_rms_deg_s < 3 ? "steady ✓" : "keep still"}`;
      }
    }
    if (st.phase === "aa" && refs.count) {
      refs.count.textContent = String(countdown(st.aa.elapsed_s, st.aa.duration_s ?? 20));
      if (typeof st.aa.amplitude_deg === "number") {
        meter(refs.amp, "Amplitude", st.aa.amplitude_deg, 45, `${num(st.aa.amplitude_deg, 0)}°`, st.aa.amplitude_deg >= 20);
        meter(refs.axis, "Axis consistency", 100 * (st.aa.axis_consistency || 0), 100, `${num(100 * (st.aa.axis_consistency || 0), 0)} %`, (st.aa.axis_consistency || 0) >= 0.8);
        refs.hint.textContent = st.aa.hint === "good" ? "✓ Good — keep going" : `→ ${st.aa.hint || "keep going"}`;
      }
    }
  }

  const sensors = sensorsPanel(id);
  const client = new LiveClient(id, {
    onOpen: () => { st.connected = true; renderPanel(); ctx.announce("Connected to the live session"); },
    onClose: () => { st.connected = false; renderPanel(); },
    onPhase: (msg) => {
      sensors.onPhase(msg);
      const changed = msg.phase !== st.phase;
      if (st.snapshot.n_samples !== undefined && (msg.n_samples > st.snapshot.n_samples || msg.t_s !== st.snapshot.t_s)) lastDataMs = Date.now();
      if (changed && EXPECTS_DATA.has(msg.phase)) waitSinceMs = Date.now();
      st.snapshot = msg;
      st.rate = msg.sample_rate_hz || st.rate;
      if (msg.phase === "still" && changed) st.still = {};
      if (msg.phase === "aa" && changed) st.aa = {};
      if (msg.phase === "motion_calibrating" && changed) st.motion = {};
      if (msg.phase === "live" && changed && st.phase !== "live") {
        tLast = null; lastAngle = null; plotted = false; pending = { t: [], y: [] }; st.strides = [];
        renderStrides();
        if (window.Plotly) window.Plotly.purge(plot);
      }
      st.phase = msg.phase;
      // an error comes just before the phase falls back to idle: keep it on screen then
      if (changed) { if (msg.phase !== "idle") { mount(errorSlot); st.lastError = null; } renderPanel(); ctx.announce(phaseView(msg.phase).title); }
      else renderBannerOnly();
    },
    onCalibration: (msg) => {
      if (msg.stage === "still") Object.assign(st.still, msg);
      else if (msg.stage === "aa") Object.assign(st.aa, msg);
      else if (msg.stage === "motion") Object.assign(st.motion, msg);
      else if (msg.stage === "result") { st.result = msg; if (st.phase === "review" || st.phase === "live") renderPanel(); }
      updateFeedback();
    },
    onAngle,
    onStride,
    onStatus: sensors.onStatus,
    onError: (msg) => { if (msg.code === "gap") { sensors.onGap(msg); return; } showError(msg.message || "The live session reported an error."); ctx.announce(`Error: ${msg.message}`); },
    onUnknown: (msg) => { console.warn("unknown live message", msg); },
  });
  function renderBannerOnly() { paintBanner(false); } // keep the panel (and focus): refresh the banner

  /** The banner: the phase, or, louder, the trouble when the sensors' data stops; the counts. */
  let lastTrouble = false;
  function paintBanner(full) {
    const pv = phaseView(st.phase, { connected: st.connected, gatewayConnected: st.snapshot.connected_gateway !== false });
    const flow = st.connected ? dataFlow({ nowMs: Date.now(), lastDataMs, sinceMs: waitSinceMs, phase: st.phase,
      gatewayConnected: !!st.snapshot.connected_gateway }) : { trouble: false };
    const state = flow.trouble ? "trouble" : pv.state;
    if (banner.dataset.state !== state || full || flow.trouble) {
      banner.className = `live-status state-${state}`;
      banner.dataset.state = state;
      mount(banner, h("span", { class: "live-icon", "aria-hidden": "true" }, flow.trouble ? "⚠" : pv.icon),
        h("span", { class: "live-title" }, flow.trouble ? flow.title : pv.title),
        flow.trouble ? h("span", { class: "live-message", id: "trouble-advice" }, flow.advice)
          : st.snapshot.message && st.snapshot.message !== "Live." && st.snapshot.message !== st.lastError
            ? h("span", { class: "live-message" }, st.snapshot.message) : null,
        h("span", { class: "live-gateway" }, st.snapshot.connected_gateway ? "Sensors connected" : "Sensors not connected"),
        h("span", { class: "live-samples", id: "samples-received" }, samplesText()));
    } else {
      const n = banner.querySelector(".live-samples");
      if (n) n.textContent = samplesText();
    }
    if (flow.trouble !== lastTrouble) { lastTrouble = flow.trouble; ctx.announce(flow.trouble ? flow.title : "Sensor data flowing again"); }
    angleNumber.classList.toggle("stale", flow.trouble);
    lastSampleLine.hidden = !flow.trouble;
    if (flow.trouble) lastSampleLine.textContent = lastDataMs === null ? "No sample yet" : `Last sample ${clockText((Date.now() - lastDataMs) / 1000)} ago`;
    const elapsed = st.phase === "live" && typeof st.snapshot.live_t0_s === "number" && tLast !== null ? tLast - st.snapshot.live_t0_s : null;
    const nStrides = st.strides.length ? st.strides[st.strides.length - 1].index + 1 : st.snapshot.n_strides || 0;
    liveCounts.textContent = elapsed === null ? "" : `Elapsed ${clockText(elapsed)} · ${nStrides} ${st.strides.length && st.strides[st.strides.length - 1].kind === "repetition" ? "repetitions" : "strides"}`;
    return pv;
  }
  function samplesText() {
    const n = st.snapshot.n_samples || 0;
    return n ? `${n.toLocaleString()} samples received since ${st.snapshot.recording_id ? "the last recording" : "the start"}` : "";
  }
  const troubleTimer = setInterval(() => paintBanner(false), 250);
  ctx.onCleanup(() => { client.close(); sensors.close(); clearInterval(troubleTimer); if (frame) cancelAnimationFrame(frame); });

  mount(root,
    h("div", { class: "page-head page-head-compact" }, h("h1", {}, `Live — ${session.athlete_name || "athlete"}`,
      h("span", { class: "lede" }, ` · ${date(session.date)} · ${side} leg`))),
    banner, stepsSlot, errorSlot, panel, liveArea, sensors.el, targets, control ? gatewayPanel(id, ctx) : null);
  renderPanel();
  client.connect();
}
