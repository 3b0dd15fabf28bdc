// The session's hand-outs: the report (PDF, made on the server in the background: asked again
// until it is ready) and the tables (CSV, Excel) and the whole session (zip) as plain downloads.
import { ApiError, detailMessage } from "../api.js";
import { h } from "../dom.js";

export const sessionFiles = {
  report: (id) => `/api/sessions/${id}/report.pdf`,
  stridesCsv: (id) => `/api/sessions/${id}/strides.csv`,
  summaryCsv: (id) => `/api/sessions/${id}/summary.csv`,
  tablesXlsx: (id) => `/api/sessions/${id}/tables.xlsx`,
  zip: (id) => `/api/sessions/${id}/export.zip`,
};

const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

/** GET the report until it is made (202 while the server makes it); resolves to the PDF blob. */
export async function fetchReport(sessionId, { timeoutMs = 180000, onWaiting } = {}) {
  const deadline = Date.now() + timeoutMs;
  for (;;) {
    let response;
    try {
      response = await fetch(sessionFiles.report(sessionId), { headers: { Accept: "application/pdf" } });
    } catch (err) {
      throw new ApiError(0, "Cannot reach the kneetrack server. Is it still running?");
    }
    if (response.status === 200) return response.blob();
    if (response.status !== 202) {
      const body = await response.json().catch(() => null);
      throw new ApiError(response.status, detailMessage(body, response.status));
    }
    onWaiting?.();
    if (Date.now() > deadline) throw new ApiError(504, "The report is taking unusually long; try again in a minute.");
    await sleep(1000);
  }
}

function save(blob, filename) {
  const url = URL.createObjectURL(blob);
  const a = h("a", { href: url, download: filename, hidden: true });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60000);
}

export function reportButton(session, ctx) {
  const label = "↓ Report (PDF)";
  const button = h("button", { type: "button", class: "btn btn-primary", id: "session-report" }, label);
  button.addEventListener("click", async () => {
    button.disabled = true;
    button.textContent = "Making the report…";
    ctx.announce?.("Making the report; it downloads when it is ready.");
    try {
      save(await fetchReport(session.id), `report-${session.date}-session-${session.id}.pdf`);
      ctx.toast?.("Report ready.");
    } catch (e) {
      ctx.toast?.(e.message, "error");
    } finally {
      button.disabled = false;
      button.textContent = label;
    }
  });
  return button;
}

/** The card of the session page: the report and the exports. */
export function exportsCard(session, ctx) {
  const id = session.id;
  const link = (key, text, elId) => h("a", { class: "btn", id: elId, href: sessionFiles[key](id), download: "" }, text);
  return h("section", { class: "card no-print", "aria-labelledby": "exports-title" },
    h("div", { class: "card-head" }, h("h2", { id: "exports-title" }, "Report and exports")),
    h("div", { class: "head-actions" },
      reportButton(session, ctx),
      link("tablesXlsx", "↓ Tables (Excel)", "export-xlsx"),
      link("stridesCsv", "↓ Strides (CSV)", "export-strides-csv"),
      link("summaryCsv", "↓ Summary (CSV)", "export-summary-csv"),
      link("zip", "↓ Whole session (zip)", "export-session-zip")),
    h("p", { class: "hint" }, "The report is a few pages to hand to the athlete: the knee angle, the average cycle, "
      + "every stride or repetition, the calibration and the progress over earlier sessions. The tables open in "
      + "Excel or any spreadsheet; the zip holds everything, as uploaded."));
}
