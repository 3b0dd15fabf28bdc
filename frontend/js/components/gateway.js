// The live page's "Gateway tokens" panel: a sensor gateway gets a token for this session's
// ingest only (shown once, as text and as a QR code of the ingest link), listed, revocable.
import { api } from "../api.js";
import { h, mount, svg } from "../dom.js";
import { date } from "../format.js";
import { confirmDialog } from "./dialog.js";

// What a QR code needs; anything else in the server's SVG (scripts, links, styles, handlers) is dropped.
const SVG_ELEMENTS = new Set(["svg", "g", "path", "rect", "title", "desc"]);
const SVG_ATTRIBUTES = new Set(["viewBox", "width", "height", "d", "x", "y", "fill", "stroke", "stroke-width",
  "transform", "class", "fill-rule", "shape-rendering"]);

function copySvg(node) {
  const tag = node.localName;
  if (!SVG_ELEMENTS.has(tag)) return null;
  const attrs = {};
  for (const a of node.attributes) {
    if (SVG_ATTRIBUTES.has(a.name) && !/url\s*\(|javascript:/i.test(a.value)) attrs[a.name] = a.value;
  }
  const children = [];
  for (const child of node.childNodes) {
    if (child.nodeType === Node.TEXT_NODE && (tag === "title" || tag === "desc")) children.push(child.textContent);
    else if (child.nodeType === Node.ELEMENT_NODE) children.push(copySvg(child));
  }
  return svg(tag, attrs, ...children.filter(Boolean));
}

/**
 * The QR code from the server's `qr_svg` text: parsed as image/svg+xml (never as HTML) and
 * rebuilt from an allow-list of SVG elements and attributes; null when it is not an SVG.
 */
export function qrFromSvgText(text) {
  const doc = new DOMParser().parseFromString(String(text || ""), "image/svg+xml");
  const root = doc.documentElement;
  if (!root || root.localName !== "svg" || root.namespaceURI !== "http://www.w3.org/2000/svg" || doc.querySelector("parsererror")) return null;
  const el = copySvg(root);
  const [w, ht] = [parseFloat(el.getAttribute("width")), parseFloat(el.getAttribute("height"))];
  if (!el.hasAttribute("viewBox") && w > 0 && ht > 0) el.setAttribute("viewBox", `0 0 ${w} ${ht}`); // scales with the page
  el.setAttribute("role", "img");
  el.setAttribute("aria-label", "QR code of the gateway's ingest link");
  return el;
}

/** The one-time display of a new token (pure apart from the copy button). */
export function newTokenBox(created) {
  const qr = qrFromSvgText(created.qr_svg);
  const link = `${created.ingest_url}?token=${encodeURIComponent(created.token)}`;
  const copy = h("button", { type: "button", class: "btn btn-small", id: "copy-token" }, "Copy token");
  copy.addEventListener("click", () => navigator.clipboard?.writeText(created.token).then(() => { copy.textContent = "Copied ✓"; }, () => {}));
  return h("div", { class: "token-once", id: "new-token", role: "status" },
    h("strong", {}, "Shown once: copy it into the gateway now."),
    h("div", {}, "Token: ", h("code", { class: "token-text", id: "new-token-text" }, created.token), " ", copy),
    h("div", { class: "hint" }, "Ingest link: ", h("code", { class: "token-text" }, link)),
    qr ? h("div", { class: "qr-code", id: "new-token-qr" }, qr) : null,
    h("details", { class: "raw-details" }, h("summary", {}, "Details: the gateway commands"),
      h("p", { class: "hint" }, "Sensors: ", h("code", { class: "token-text", id: "new-token-gateway-command" },
        `kneetrack gateway ngimu --thigh-port 8001 --shank-port 8002 --url ${created.ingest_url} --token=${created.token}`)),
      h("p", { class: "hint" }, "Or replay a file: ", h("code", {}, `kneetrack stream FILE --url ${created.ingest_url} --token=TOKEN`))));
}

export function gatewayPanel(sessionId, ctx) {
  const listSlot = h("div", { id: "gateway-token-list" });
  const createdSlot = h("div", {});
  const label = h("input", { id: "gateway-token-label", autocomplete: "off", placeholder: "e.g. treadmill phone", maxlength: 100 });
  const err = h("p", { class: "form-error", role: "alert", hidden: true });
  const form = h("form", { class: "inline-form", id: "gateway-token-form", novalidate: true },
    h("label", { for: "gateway-token-label" }, "Label (optional)"), label,
    h("button", { type: "submit", class: "btn" }, "Create token"), err);

  async function refresh() {
    const tokens = await api.listGatewayTokens(sessionId);
    if (!tokens.length) { mount(listSlot, h("p", { class: "hint" }, "No gateway tokens yet.")); return; }
    mount(listSlot, h("table", { class: "table compact", "aria-label": "Gateway tokens" },
      h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "Label"), h("th", { scope: "col" }, "Created"), h("th", { scope: "col" }, "State"),
        h("th", { scope: "col" }, h("span", { class: "visually-hidden" }, "Actions")))),
      h("tbody", {}, tokens.map((t) => {
        const name = t.label || `token #${t.id}`;
        const revoke = t.revoked ? null : h("button", { type: "button", class: "btn btn-small btn-danger-outline", id: `revoke-token-${t.id}` }, "Revoke…");
        revoke?.addEventListener("click", async () => {
          const done = await confirmDialog({
            title: `Revoke the gateway token “${name}”?`,
            message: `A gateway using “${name}” can no longer send to this session.`,
            confirmLabel: "Revoke",
            action: () => api.revokeGatewayToken(t.id),
          });
          if (done) { ctx.toast(`Revoked “${name}”.`); refresh().catch((e) => ctx.toast(e.message, "error")); }
        });
        return h("tr", { "data-token-id": t.id }, h("td", {}, name), h("td", {}, date(t.created_at)),
          h("td", {}, t.revoked ? "revoked" : "active"), h("td", { class: "actions" }, revoke));
      }))));
  }
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    err.hidden = true;
    try {
      const created = await api.createGatewayToken(sessionId, label.value.trim() || undefined);
      label.value = "";
      mount(createdSlot, newTokenBox(created));
      document.dispatchEvent(new CustomEvent("gateway-token-created", { detail: { sessionId, token: created.token } }));
      await refresh();
    } catch (e) { err.textContent = `⚠ ${e.message}`; err.hidden = false; }
  });
  const panel = h("details", { class: "card", id: "gateway-tokens" },
    h("summary", {}, h("strong", {}, "Gateway tokens")),
    h("p", { class: "hint" }, "A sensor gateway needs a token for this session: it can send to this session's ingest and nothing else."),
    form, createdSlot, listSlot);
  // listed when opened
  panel.addEventListener("toggle", () => {
    if (panel.open) refresh().catch((e) => mount(listSlot, h("p", { class: "form-error" }, `⚠ ${e.message}`)));
  });
  return panel;
}
