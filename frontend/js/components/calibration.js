// A session's calibration state as a badge (words and an icon, never colour alone).
import { h } from "../dom.js";

/** "✓ Calibrated" or "○ Not calibrated" for a session's calibration (pure). */
export function calibrationText(calibration) {
  if (calibration && calibration.status === "accepted") {
    return h("span", { class: "badge badge-done" }, h("span", { "aria-hidden": "true" }, "✓"), " Calibrated");
  }
  return h("span", { class: "badge badge-queued" }, h("span", { "aria-hidden": "true" }, "○"), " Not calibrated");
}
