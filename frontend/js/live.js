// Live session client: the viewer WebSocket (/ws/sessions/{id}/live), message
// dispatch and the pure mapping from the server's phase to what the wizard shows.
// Messages (docs/protocol.md): phase, calibration, angle, stride, symmetry (both knees), status, error.
import { loginHash } from "./api.js";

/** Wizard steps in order. */
export const STEPS = [
  { key: "still", label: "Stand still", short: "10 s" },
  { key: "aa", label: "AA rotation", short: "20 s" },
  { key: "review", label: "Check result", short: "accept / redo" },
  { key: "live", label: "Live", short: "knee angle" },
];

/**
 * What the page shows for a server phase (pure).
 * Returns {step, state, title, icon}; `state` is one of connecting, waiting,
 * calibrating, review, ready, live, stopped, error.
 */
export function phaseView(phase, { connected = true, gatewayConnected = true, error = null } = {}) {
  if (!connected) return { step: null, state: "connecting", icon: "⟳", title: "Connecting to the server…" };
  if (error) return { step: null, state: "error", icon: "✕", title: "Error" };
  switch (phase) {
    case "idle": return { step: "still", state: gatewayConnected ? "ready" : "waiting", icon: gatewayConnected ? "●" : "◌", title: gatewayConnected ? "Ready to calibrate" : "Waiting for the sensors" };
    case "still": return { step: "still", state: "calibrating", icon: "◔", title: "Calibrating: stand still" };
    case "still_done": return { step: "aa", state: "ready", icon: "●", title: "Still standing recorded" };
    case "aa": return { step: "aa", state: "calibrating", icon: "↔", title: "Calibrating: AA rotation" };
    case "calibrating": return { step: "review", state: "calibrating", icon: "⟳", title: "Computing the calibration…" };
    case "motion_calibrating": return { step: null, state: "calibrating", icon: "⟳", title: "Calibrating from the motion" };
    case "review": return { step: "review", state: "review", icon: "?", title: "Check the calibration" };
    case "ready": return { step: "live", state: "ready", icon: "✓", title: "Calibrated: ready to go live" };
    case "live": return { step: "live", state: "live", icon: "▶", title: "Live" };
    case "stopping": return { step: "live", state: "stopped", icon: "■", title: "Storing the recording…" };
    case "stopped": return { step: "live", state: "stopped", icon: "■", title: "Stopped" };
    default: return { step: null, state: "error", icon: "?", title: `Unknown phase “${phase}”` };
  }
}

/** Seconds left of a timed calibration phase, whole seconds for a big countdown (pure). */
export function countdown(elapsedS, durationS) {
  if (typeof durationS !== "number") return null;
  const left = Math.max(0, durationS - (typeof elapsedS === "number" ? elapsedS : 0));
  return Math.ceil(left - 1e-9);
}

/** Keep every k-th point so the display gets about `targetHz` (pure). */
export function decimate(t, y, sampleRateHz, targetHz = 100) {
  if (!sampleRateHz || sampleRateHz <= targetHz) return { t: [...t], y: [...y] };
  const k = Math.max(1, Math.round(sampleRateHz / targetHz));
  const outT = [], outY = [];
  for (let i = 0; i < t.length; i += k) { outT.push(t[i]); outY.push(y[i]); }
  return { t: outT, y: outY };
}

/**
 * The estimator's health while live (pure). `health` carries {lastRejectT, converging}, updated
 * from each angle message's `flags` (sample counts) with `tLast`, the message's last sample time:
 * returns the new health and the line to show ("" when all is well).
 */
export function healthView(health, flags, tLast, holdS = 1.0) {
  const next = { lastRejectT: health ? health.lastRejectT : null, converging: false };
  if (flags) {
    if (flags.acc_rejected > 0) next.lastRejectT = tLast;
    next.converging = flags.converging > 0;
  }
  const parts = [];
  if (next.converging) parts.push("Filter settling: the first seconds are less accurate");
  if (next.lastRejectT !== null && tLast - next.lastRejectT < holdS) {
    parts.push("Impact or flight: the accelerometer does not see gravity, the gyroscopes carry the angle");
  }
  return { health: next, text: parts.join(" · ") };
}

/**
 * One line about a calibration found from the motion (pure): its confidence and any warning
 * (e.g. no standing at the start, so the zero is the lowest angle so far); "" otherwise.
 */
export function motionCalibrationNote(quality) {
  if (!quality || quality.source !== "motion") return "";
  const conf = typeof quality.confidence === "number" ? ` (confidence ${quality.confidence.toFixed(2)})` : "";
  const warnings = (quality.warnings || []).map((w) => w.charAt(0).toUpperCase() + w.slice(1));
  return [`Calibrated from the motion${conf}.`, ...warnings].join(" ");
}

export const MESSAGE_TYPES = ["phase", "calibration", "angle", "stride", "symmetry", "status", "error"];

// the close code of a WebSocket refused for want of credentials (the HTTP 401 of a socket)
export const UNAUTHORIZED_CLOSE = 4401;

/**
 * A reconnecting viewer socket. `handlers` has one function per message type
 * (onPhase, onCalibration, onAngle, onStride, onSymmetry, onStatus, onError) plus onOpen/onClose and
 * onUnknown for a type this page does not know (an error, reported, not ignored).
 */
export class LiveClient {
  constructor(sessionId, handlers, { url } = {}) {
    this.sessionId = sessionId;
    this.handlers = handlers;
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    this.url = url || `${proto}//${location.host}/ws/sessions/${sessionId}/live`;
    this.closed = false;
    this.retryMs = 500;
    this.ws = null;
  }

  connect() {
    if (this.closed) return;
    const ws = new WebSocket(this.url);
    this.ws = ws;
    ws.addEventListener("open", () => { this.retryMs = 500; this.handlers.onOpen && this.handlers.onOpen(); });
    ws.addEventListener("message", (ev) => this.dispatch(ev.data));
    ws.addEventListener("close", (ev) => {
      if (this.ws !== ws) return;
      this.handlers.onClose && this.handlers.onClose(ev);
      if (ev.code === UNAUTHORIZED_CLOSE) { // not logged in (any more): to the log-in page, like a 401
        this.closed = true;
        location.hash = loginHash(location.hash);
        return;
      }
      if (!this.closed) {
        setTimeout(() => this.connect(), this.retryMs);
        this.retryMs = Math.min(5000, this.retryMs * 2);
      }
    });
  }

  dispatch(raw) {
    let msg;
    try { msg = JSON.parse(raw); } catch {
      this.handlers.onUnknown && this.handlers.onUnknown({ type: "invalid", raw });
      return;
    }
    const h = this.handlers;
    switch (msg.type) {
      case "phase": h.onPhase && h.onPhase(msg); break;
      case "calibration": h.onCalibration && h.onCalibration(msg); break;
      case "angle": h.onAngle && h.onAngle(msg); break;
      case "stride": h.onStride && h.onStride(msg); break;
      case "symmetry": h.onSymmetry && h.onSymmetry(msg); break;
      case "status": h.onStatus && h.onStatus(msg); break;
      case "error": h.onError && h.onError(msg); break;
      default: h.onUnknown && h.onUnknown(msg);
    }
  }

  close() {
    this.closed = true;
    if (this.ws) this.ws.close();
  }
}
