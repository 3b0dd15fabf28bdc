// Sending a reference (mocap) angle file for a recording. A file the server doubts (it looks like
// the other knee's: 409 with `question: "other_leg"`) is not used: the coach reads why and either
// uses it anyway (sent again with confirm_other_leg) or keeps the previous reference.
import { ApiError, request } from "../api.js";
import { h, mount } from "../dom.js";

function post(recordingId, file, confirmed) {
  const form = new FormData();
  form.append("file", file);
  if (confirmed) form.append("confirm_other_leg", "yes");
  return request("POST", `/api/recordings/${recordingId}/reference`, { form });
}

/** Send `file`; `onUsed()` once it is the recording's reference, `onError(message)` if refused. */
export async function sendReference(recordingId, file, { questionSlot, onUsed, onError }, confirmed = false) {
  mount(questionSlot);
  try {
    await post(recordingId, file, confirmed);
    onUsed();
  } catch (e) {
    if (!(e instanceof ApiError && e.status === 409 && e.body && e.body.question === "other_leg")) { onError(e.message); return; }
    const use = h("button", { type: "button", class: "btn btn-small", id: "reference-use-anyway" }, "Use it anyway");
    const keep = h("button", { type: "button", class: "btn btn-small btn-ghost", id: "reference-keep" }, "Don't use it");
    use.addEventListener("click", () => sendReference(recordingId, file, { questionSlot, onUsed, onError }, true));
    keep.addEventListener("click", () => mount(questionSlot));
    mount(questionSlot, h("div", { class: "reference-question", role: "alert" },
      h("p", { class: "form-error" }, `⚠ ${e.message}`), h("p", {}, use, " ", keep)));
  }
}
