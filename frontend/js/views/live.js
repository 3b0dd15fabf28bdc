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
import { bothAngleCard, liveFigureBoth, symmetryCard } from "../components/live_both.js";
import { athleteIllustration, BOTH_STEPS, stepsList } from "../components/wizard.js";
import { h, mount } from "../dom.js";
import { date, num } from "../format.js";
import { countdown, decimate, healthView, LiveClient, motionCalibrationNote, phaseView } from "../live.js";
import { clockText, dataFlow, EXPECTS_DATA } from "../live_signal.js";
import { draw, liveFigure, liveYTop } from "../plots.js";
import { href } from "../router.js";

const WINDOW_S = 10;
const DISPLAY_HZ = 100;

export async function liveView(root, route, ctx) {
  const id = route.params.id;
  const session = await api.getSession(id);
  ctx.setCrumbs([{ label: "Athletes", href: href("/athletes") },
    { label: session.athlete_name || "Athlete", href: href(`/athletes/${session.athlete_id}`) },
    { label: `Session ${date(session.date)}`, href: href(`/sessions/${id}`) }, { label: "Live" }]);
  const side = session.side || "right";
  const both = side === "both"; // four sensors: two numbers, two traces, the symmetry, an AA per leg
  const st = { phase: null, snapshot: {}, connected: false, still: {}, aa: {}, motion: {}, result: null, error: null, strides: [], rate: null };

  const banner = h("div", { class: "live-status", id: "live-status", role: "status", "aria-live": "polite" });
  const stepsSlot = h("div", {});
  const panel = h("section", { class: "card live-panel", id: "live-panel", "aria-live": "polite" });
  const errorSlot = h("div", { class: "live-error", id: "live-error", role: "alert" });
  const bothCard = both ? bothAngleCard() : null;
  const symCard = both ? symmetryCard() : null;
  const angleNumber = both ? bothCard.el : h("div", { class: "angle-number", id: "current-angle", "aria-live": "off" }, "–");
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
        both ? angleNumber : h("div", { class: "angle-row" }, angleNumber, h("span", { class: "angle-unit" }, "°")),
        lastSampleLine, liveCounts, healthLine),
      h("div", { class: "card strides-card" }, strideTitle,
        h("p", { class: "hint" }, "Large: swing peak (or a repetition's peak). Newest first."),
        strideBody)));
  const targets = can("live") ? h("section", { class: "card targets-card", "aria-label": "Target for the athlete" },
    targetEditor(session.athlete_id, (t) => { target = t; renderStrides(); })) : null;

  // --- live trace: points are buffered and drawn once per animation frame
  const empty = () => (both ? { t: [], y: [], y2: [] } : { t: [], y: [] });
  let pending = empty(), frame = null, lastAngle = null, lastAngles = null, tLast = null, plotted = false, yTop = 100;
  let health = null, healthText = "";
  // when the page last saw new samples, and since when it waits for them (trouble is said from there)
  let lastDataMs = null, waitSinceMs = Date.now();
  const openedMs = Date.now();
  function flushPlot() {
    frame = null;
    if (!pending.t.length || !window.Plotly) return;
    if (!plotted) { draw(plot, both ? liveFigureBoth(WINDOW_S) : liveFigure(WINDOW_S), { staticPlot: true, responsive: true }); plotted = true; }
    const maxPoints = WINDOW_S * DISPLAY_HZ * 1.2;
    if (both) window.Plotly.extendTraces(plot, { x: [pending.t, pending.t], y: [pending.y, pending.y2] }, [0, 1], maxPoints);
    else window.Plotly.extendTraces(plot, { x: [pending.t], y: [pending.y] }, [0], maxPoints);
    yTop = liveYTop(yTop, both ? pending.y.concat(pending.y2) : pending.y);
    window.Plotly.relayout(plot, { "xaxis.range": [Math.max(0, tLast - WINDOW_S), Math.max(WINDOW_S, tLast)], "yaxis.range": [-10, yTop] });
    pending = empty();
    if (both) bothCard.set(lastAngles[0], lastAngles[1]);
    else angleNumber.textContent = num(lastAngle, 0);
    if (healthLine.textContent !== healthText) healthLine.textContent = healthText;
  }
  function onAngle(msg) {
    if (!msg.t || !msg.t.length) return;
    if (msg.history) { // the last seconds, sent when the page (re)opens: they replace what is drawn
      pending = empty(); plotted = false;
      if (window.Plotly) window.Plotly.purge(plot);
    } else {
      lastDataMs = Date.now();
    }
    const rate = st.rate || st.snapshot.sample_rate_hz;
    const first = both ? msg.knee_flexion_left_deg : msg.knee_flexion_deg;
    const d = decimate(msg.t, first, rate, DISPLAY_HZ);
    pending.t.push(...d.t); pending.y.push(...d.y);
    if (both) pending.y2.push(...decimate(msg.t, msg.knee_flexion_right_deg, rate, DISPLAY_HZ).y);
    tLast = msg.t[msg.t.length - 1];
    lastAngle = first[first.length - 1];
    if (both) lastAngles = [lastAngle, msg.knee_flexion_right_deg[msg.knee_flexion_right_deg.length - 1]];
    ({ health, text: healthText } = healthView(health, msg.flags, tLast));
    if (liveArea.hidden) { liveArea.hidden = false; }
    if (!frame) frame = requestAnimationFrame(flushPlot);
  }
  function renderStrides() {
    const last = st.strides[st.strides.length - 1];
    strideTitle.textContent = last && last.kind === "repetition" ? "Peak flexion per repetition" : "Peak flexion per stride";
    if (both) { // each leg's own list, left then right
      mount(strideBody, ...[["left", "Left"], ["right", "Right"]].map(([leg, label]) => h("div", { class: "strides-leg", id: `strides-${leg}` },
        h("h3", {}, `${label} leg`), ...boutList(st.strides.filter((s) => s.leg === leg), target, 4))));
      return;
    }
    mount(strideBody, boutList(st.strides, target));
  }
  function onStride(msg) {
    if (st.strides.some((s) => s.index === msg.index && s.leg === msg.leg)) return; // sent again when the socket reopens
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
    const aaLeg = st.snapshot.aa_leg || "left"; // both knees: the leg whose AA runs now, or comes next
    const Leg = aaLeg === "left" ? "Left" : "Right";
    mount(stepsSlot, both ? stepsList(pv.step === "aa" ? `aa_${aaLeg}` : pv.step, BOTH_STEPS) : stepsList(pv.step));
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
        focus = btn(both ? `Start: AA rotation of the ${aaLeg} leg (20 s)` : "Start: AA rotation (20 s)", "aa", { primary: true });
        content = [h("div", { class: "wizard" }, athleteIllustration("aa", both ? aaLeg : side),
          h("div", { class: "wizard-text" }, h("h2", { id: "aa-title" }, both ? `${aaLeg === "left" ? 2 : 3} · AA rotation, ${aaLeg} leg` : "2 · AA rotation"),
            h("p", { class: "big-text" }, both
              ? `${Leg} knee straight: standing on the other leg, lift the ${aaLeg} leg out to the side (about 30°) and back, again and again, for 20 seconds.`
              : "Knee straight: lift the measured leg out to the side (about 30°) and back, again and again, for 20 seconds."),
            h("div", { class: "button-row" }, focus, btn("Redo still standing", "redo"))))];
        break;
      case "aa":
        refs.count = h("div", { class: "countdown", id: "countdown", "aria-live": "off" }, String(countdown(st.aa.elapsed_s, st.aa.duration_s ?? 20)));
        refs.amp = h("div", { class: "meter", id: "aa-amplitude" });
        refs.axis = h("div", { class: "meter", id: "aa-axis" });
        refs.hint = h("p", { class: "feedback", id: "aa-hint", "aria-live": "polite" }, "Swing the straight leg sideways…");
        content = [h("div", { class: "wizard" }, athleteIllustration("aa", both ? aaLeg : side),
          h("div", { class: "wizard-text" }, h("h2", { id: "aa-title" }, both ? `AA rotation, ${aaLeg} leg` : "2 · AA rotation"),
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
          ...(both && q && q.left ? [["left", "Left leg"], ["right", "Right leg"]].map(([leg, label]) => h("details",
            { open: true, id: `quality-${leg}` }, h("summary", {}, `Quality report: ${label.toLowerCase()}`), qualityList(q[leg])))
            : [qualityList(q)])];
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

  const sensors = sensorsPanel(id, { both });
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
        tLast = null; lastAngle = null; plotted = false; pending = empty(); st.strides = [];
        renderStrides();
        if (symCard) symCard.clear();
        if (window.Plotly) window.Plotly.purge(plot);
      }
      st.phase = msg.phase;
      // an error comes just before the phase falls back to idle: keep it on screen then
      if (changed) { if (msg.phase !== "idle") { mount(errorSlot); st.lastError = null; } renderPanel(); ctx.announce(phaseView(msg.phase).title); }
      else renderBannerOnly();
    },
    onCalibration: (msg) => {
      if (msg.stage === "still") Object.assign(st.still, msg);
      else if (msg.stage === "aa" && (!both || msg.leg === st.snapshot.aa_leg)) Object.assign(st.aa, msg);
      else if (msg.stage === "motion") Object.assign(st.motion, msg);
      else if (msg.stage === "result") { st.result = msg; if (st.phase === "review" || st.phase === "live") renderPanel(); }
      updateFeedback();
    },
    onAngle,
    onStride,
    onSymmetry: (msg) => { if (symCard) symCard.onSymmetry(msg); },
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
    if (both) bothCard.stale(flow.trouble); else angleNumber.classList.toggle("stale", flow.trouble);
    lastSampleLine.hidden = !flow.trouble;
    if (flow.trouble) lastSampleLine.textContent = lastDataMs === null ? "No sample yet" : `Last sample ${clockText((Date.now() - lastDataMs) / 1000)} ago`;
    const elapsed = st.phase === "live" && typeof st.snapshot.live_t0_s === "number" && tLast !== null ? tLast - st.snapshot.live_t0_s : null;
    const nStrides = both ? st.strides.length || st.snapshot.n_strides || 0
      : st.strides.length ? st.strides[st.strides.length - 1].index + 1 : st.snapshot.n_strides || 0;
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
      h("span", { class: "lede" }, ` · ${date(session.date)} · ${both ? "both knees" : `${side} leg`}`))),
    banner, stepsSlot, errorSlot, panel, liveArea, symCard ? symCard.el : null, sensors.el, targets, control ? gatewayPanel(id, ctx) : null);
  renderPanel();
  client.connect();
}
