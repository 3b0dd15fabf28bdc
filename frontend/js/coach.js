// Coach language: a message from the server (a warning, a failed recording, a refused file, a
// quality check) as one sentence a coach can act on, with the raw text kept behind a "Details"
// toggle. Known messages get their own sentence; any other is cleaned of command-line flags,
// kneetrack commands, server paths and raw keys.
import { h } from "./dom.js";

/** [pattern, sentence or (match) => sentence]: the messages a coach meets, first match wins. */
const KNOWN = [
  [/matches better with its t moved by ([+-]?\d+) ms/i, (m) =>
    `The reference is about ${Math.abs(Number(m[1]) / 1000).toFixed(1)} s out of step with the recording: ` +
    "it was not started on the sensors' clock. Check that it belongs to this recording, cut its start so both begin together, and upload it again."],
  [/reference and the estimate run in opposite directions/i,
    "The reference counts flexion the other way round (some mocap models count it negative). Flip the reference's sign and upload it again, or check the session's leg."],
  [/reference hardly follows the estimate/i,
    "The reference hardly follows this recording: check that it is the same leg and the same trial, started at the same moment."],
  [/must say which columns belong to which segment|which sensor of a multi-sensor file|thigh=LABEL,shank=LABEL/i,
    "This file does not say which of its columns are the thigh sensor's and which the shank's. Upload it again and choose the thigh and the shank columns."],
  [/non-finite samples/i,
    "Some samples in this file are missing or broken (a logger that stopped mid-line?). Cut the file before the broken part and upload it again."],
  [/no standing period/i,
    "There is no moment of still standing to set the zero: the angle's zero may be off by a few degrees. Start recordings with two seconds of standing still."],
  [/(?:other|wrong) (?:leg|side)|the session's leg to (left|right)/i, (m) =>
    `The angle looks like the other knee's. ${m[1] ? `Set the session's leg to ${m[1]}` : "Check the session's leg"} and process again.`],
  [/swap the two files|look swapped/i,
    "The thigh and shank sensors look swapped. Upload the files again with the thigh and shank the other way round."],
];

// flags that have a dashboard equivalent; any other flag's sentence is dropped from the coach's text
const FLAG_WORDS = { side: "the session's leg", method: "the method", thigh: "the thigh file", shank: "the shank file",
  still: "a still recording", aa: "an AA recording" };

const SENTENCE = /[^.!?]+[.!?]*\s*/g;
const PAREN_CLI = /\s*\([^()]*(?:kneetrack [a-z]|--[a-z])[^()]*\)/g;
const FLAG = /(?<![\w-])--([a-z][a-z-]*)(?:\s+[A-Z_]+\b)?/g;
const PATH = /(?:\/[\w.+@-]+){2,}\/([\w.+@-]+)/g;
const STORED_NAME = /\b(?:\d{3}|[a-z]+)__(?=[\w.])/g;
const RAW_KEY = /\b([a-z]+)_([a-z0-9_]+)\b(?!\.[a-z0-9]+\b)/g; // not a file name (walking_truth.csv)
const KEPT_KEYS = new Set(["knee_flexion_deg", "knee_angle_r", "knee_angle_l"]); // reference columns, named on purpose

/** A raw key as words: "hinge_fit_rms_deg_s" -> "hinge fit rms (°/s)" (pure). */
export function keyWords(key) {
  if (KEPT_KEYS.has(key)) return key;
  const units = [[/_deg_s$/, " (°/s)"], [/_m_s2$/, " (m/s²)"], [/_deg$/, " (°)"], [/_s$/, " (s)"], [/_hz$/, " (Hz)"], [/_m$/, " (m)"]];
  for (const [re, unit] of units) if (re.test(key)) return key.replace(re, "").replace(/_/g, " ") + unit;
  return key.replace(/_/g, " ");
}

/** A message without command lines, flags, paths and raw keys (pure); whole sentences that only
 * make sense on the command line are left out. */
export function plainWords(raw) {
  let text = String(raw ?? "").replace(PATH, "$1").replace(STORED_NAME, "").replace(PAREN_CLI, "");
  const sentences = text.match(SENTENCE) || [text];
  text = sentences.filter((s) => !/\bkneetrack [a-z]/.test(s) && !(/--[a-z]/.test(s) && ![...s.matchAll(FLAG)].every((f) => FLAG_WORDS[f[1]])))
    .join("").replace(FLAG, (m, flag) => FLAG_WORDS[flag]).trim();
  text = text.replace(RAW_KEY, (m) => keyWords(m)).replace(/\bits t\b/g, "its time column");
  return text ? text.charAt(0).toUpperCase() + text.slice(1) : "";
}

/** The coach's sentence for a server message (pure). */
export function coachSentence(raw) {
  const text = String(raw ?? "");
  for (const [pattern, sentence] of KNOWN) {
    const m = pattern.exec(text);
    if (m) return typeof sentence === "function" ? sentence(m) : sentence;
  }
  return plainWords(text) || "Something in this file could not be used (the details below say what).";
}

/** A message as the coach's sentence, the raw text behind a closed "Details" toggle when it differs. */
export function coachMessage(raw, tag = "span", attrs = {}) {
  const text = String(raw ?? "");
  const sentence = coachSentence(text);
  const same = sentence.replace(/[.\s]+$/, "").toLowerCase() === text.replace(/[.\s]+$/, "").toLowerCase();
  return h(tag, { class: "coach-message", ...attrs }, h("span", { class: "coach-text" }, sentence),
    same ? null : h("details", { class: "raw-details" }, h("summary", {}, "Details"), h("code", { class: "raw-text" }, text)));
}
