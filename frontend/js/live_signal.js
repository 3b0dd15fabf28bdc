// Is the sensors' data flowing? The live page must say so at once when it stops (a gateway that
// drops, a sensor whose battery dies) and recover by itself when it comes back (pure functions).

/** Seconds without a sample, while data is expected, before the page calls it trouble: live, angles
 * come 50 times a second; in the calibration steps the server's counts come twice a second. */
export const STALE_AFTER_S = { live: 1.0, other: 1.5 };

/** Phases in which the sensors must be sending (a timed calibration step, or live). */
export const EXPECTS_DATA = new Set(["still", "aa", "motion_calibrating", "live"]);

/** "0:07", "12:34", "1:02:03" (pure). */
export function clockText(seconds) {
  if (typeof seconds !== "number" || !Number.isFinite(seconds) || seconds < 0) return "–";
  const s = Math.floor(seconds);
  const hh = Math.floor(s / 3600), mm = Math.floor((s % 3600) / 60), ss = s % 60;
  const two = (x) => String(x).padStart(2, "0");
  return hh ? `${hh}:${two(mm)}:${two(ss)}` : `${mm}:${two(ss)}`;
}

/**
 * The data's state for the banner (pure): `lastDataMs` is when the page last saw new samples
 * (an angle, or a server count that grew), `sinceMs` when it started waiting (the page opened, the
 * step began). Returns {trouble: false} or {trouble: true, sinceS, title, advice}.
 */
export function dataFlow({ nowMs, lastDataMs, sinceMs, phase, gatewayConnected }) {
  if (!EXPECTS_DATA.has(phase)) return { trouble: false };
  const ref = typeof lastDataMs === "number" ? Math.max(lastDataMs, sinceMs || 0) : sinceMs;
  const sinceS = typeof ref === "number" ? Math.max(0, (nowMs - ref) / 1000) : 0;
  if (!gatewayConnected && typeof lastDataMs !== "number") {
    return { trouble: true, sinceS, title: "Waiting for the sensors: not connected yet",
      advice: "Start the sensor gateway (its command is below). This step begins by itself once the sensors send data; Cancel leaves it." };
  }
  if (!gatewayConnected) {
    return { trouble: true, sinceS, title: `Sensors disconnected — no data for ${clockText(sinceS)}`,
      advice: "The sensor gateway is not connected. Check that it is running and on the network; the page carries on by itself when it reconnects." };
  }
  if (sinceS >= (phase === "live" ? STALE_AFTER_S.live : STALE_AFTER_S.other)) {
    return { trouble: true, sinceS, title: `No data from the sensors for ${clockText(sinceS)}`,
      advice: "The gateway is connected but no samples arrive: a sensor may be off, out of range or out of battery. The page carries on by itself when data comes back." };
  }
  return { trouble: false };
}
