// The live stride list, per bout: consecutive strides (or repetitions) of one kind, with no long
// pause between them, are one bout; the list shows the current bout, all its lines alike, and a
// count of the earlier ones. Each stride is marked against the coach's target, when one is set.
import { h } from "../dom.js";
import { num } from "../format.js";
import { checkTarget, TARGET_METRICS } from "./targets.js";

/** A pause longer than this between two strides starts a new bout. */
export const BOUT_PAUSE_S = 4.0;
const KIND_WORDS = { gait: ["stride", "strides"], repetition: ["repetition", "repetitions"] };

/** Strides (stride messages) grouped into bouts (pure): [{kind, strides: [...]}], oldest first. */
export function groupBouts(strides, pauseS = BOUT_PAUSE_S) {
  const bouts = [];
  for (const s of strides) {
    const kind = s.kind || (typeof s.peak_swing_flexion_deg === "number" ? "gait" : "repetition");
    const last = bouts[bouts.length - 1];
    const prev = last && last.strides[last.strides.length - 1];
    if (!last || last.kind !== kind || (prev && s.t_start_s - prev.t_end_s > pauseS)) bouts.push({ kind, strides: [s] });
    else last.strides.push(s);
  }
  return bouts;
}

/** The big number of a stride: the swing peak of a stride, the peak of a repetition (pure). */
export function mainValue(s) {
  return typeof s.peak_swing_flexion_deg === "number" ? s.peak_swing_flexion_deg : (s.peak_flexion_deg ?? s.range_of_motion_deg);
}

/** One line's words (pure): the same form for every line of a bout. */
export function strideLine(s, nInBout) {
  if ((s.kind || "gait") === "gait" && typeof s.peak_swing_flexion_deg === "number") {
    return `Stride ${nInBout}: swing peak ${num(s.peak_swing_flexion_deg)}°, stance peak ${num(s.peak_stance_flexion_deg)}°`;
  }
  return `Repetition ${nInBout}: peak ${num(mainValue(s))}°`;
}

function item(s, nInBout, target) {
  const verdict = checkTarget(s, target);
  const mark = verdict === null ? null : verdict.ok ? "✓" : verdict.low ? "▼" : "▲";
  const gait = (s.kind || "gait") === "gait";
  const words = verdict === null ? "" : verdict.ok ? " — on target" : verdict.low ? " — below target" : " — above target";
  return h("li", { class: `stride-item ${verdict === null ? "" : verdict.ok ? "on-target" : "off-target"}`,
    "aria-label": strideLine(s, nInBout) + words, dataset: { index: String(s.index) } },
  h("span", { class: "stride-n", "aria-hidden": "true" }, `#${nInBout}`),
  h("span", { class: "stride-peak", "aria-hidden": "true" }, `${num(verdict && verdict.value !== null ? verdict.value : mainValue(s))}°`),
  h("span", { class: "stride-detail", "aria-hidden": "true" },
    verdict ? `${TARGET_METRICS[target.metric].short} ` : "", gait && !verdict ? `stance ${num(s.peak_stance_flexion_deg)}°` : "",
    mark ? h("span", { class: "target-mark" }, ` ${mark}`) : null));
}

/** The card's content for the strides so far (newest first), at most `maxItems` lines. */
export function boutList(strides, target, maxItems = 8) {
  const bouts = groupBouts(strides);
  if (!bouts.length) return [h("p", { class: "hint", id: "stride-empty" }, "Strides appear here as they complete.")];
  const current = bouts[bouts.length - 1];
  const [one, many] = KIND_WORDS[current.kind] || KIND_WORDS.gait;
  const n = current.strides.length;
  const earlier = bouts.slice(0, -1);
  const shown = current.strides.slice(-maxItems).reverse();
  const onTarget = target ? current.strides.filter((s) => checkTarget(s, target)?.ok).length : null;
  return [
    h("p", { class: "bout-head", id: "bout-head" }, h("strong", {}, `Bout ${bouts.length}: ${n} ${n === 1 ? one : many}`),
      onTarget !== null && current.strides.some((s) => checkTarget(s, target) !== null) ? ` · ${onTarget} of ${n} on target` : ""),
    h("ol", { class: "stride-list", id: "stride-list", "aria-label": `The newest ${many} of this bout` },
      shown.map((s) => item(s, current.strides.indexOf(s) + 1, target))),
    earlier.length ? h("p", { class: "hint", id: "bouts-earlier" }, `Earlier: ${earlier.map((b) => `${b.strides.length} ${b.strides.length === 1 ? KIND_WORDS[b.kind][0] : KIND_WORDS[b.kind][1]}`).join(", ")}`) : null,
  ];
}
