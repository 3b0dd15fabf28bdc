// Small pieces about one recording that several pages show.
import { ROLE_LABELS } from "../format.js";

/** The recording of the same files processed with another method, if any (pure). */
export function methodTwin(rec, recordings) {
  const key = (r) => (r.files || []).map((f) => f.sha256).sort().join(",");
  const mine = key(rec);
  if (!mine) return null;
  return recordings.find((r) => r.id !== rec.id && r.status === "done" && r.method !== rec.method && key(r) === mine) || null;
}

export function recordingTitle(rec) {
  return `${rec.motion ? rec.motion[0].toUpperCase() + rec.motion.slice(1) : ROLE_LABELS[rec.role] || rec.role} · recording #${rec.id}`;
}
