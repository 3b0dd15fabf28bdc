// The live page's "Sensors" panel: whether the gateway is connected, each sensor's battery,
// signal and rate beside its name (the gateway's `status` message, docs/protocol.md), a warning
// before a battery dies, and the exact `kneetrack gateway ...` command for this session.
import { h, mount } from "../dom.js";
import { num } from "../format.js";

export const LOW_BATTERY_PCT = 15; // warn below this: at treadmill rates a DOT/NGIMU has minutes left
export const ROLES = [["thigh", "Thigh"], ["shank", "Shank"]];
// a both-knees session's four sensors (the status message's roles)
export const BOTH_ROLES = [["left_thigh", "Left thigh"], ["left_shank", "Left shank"], ["right_thigh", "Right thigh"],
  ["right_shank", "Right shank"]];

/** The ingest WebSocket address of a session on this server (pure apart from `loc`). */
export function ingestUrl(sessionId, loc = location) {
  return `${loc.protocol === "https:" ? "wss:" : "ws:"}//${loc.host}/ws/sessions/${sessionId}/ingest`;
}

/** The command a coach runs at the treadmill (pure). Without a token, TOKEN stands in for it. */
export function gatewayCommand(url, token, source = "ngimu", both = false) {
  if (both) {
    const four = "--left-thigh ID --left-shank ID --right-thigh ID --right-shank ID";
    const args = source === "line" ? `line --udp-port 9000 ${four}` : `${source === "ngimu" ? "dot" : source} ${four}`;
    return `kneetrack gateway ${args} --url ${url} --token=${token || "TOKEN"}`;
  }
  const sourceArgs = {
    ngimu: "ngimu --thigh-port 8001 --shank-port 8002",
    dot: "dot --thigh ID --shank ID",
    line: "line --udp-port 9000 --thigh ID --shank ID",
  }[source] || source;
  return `kneetrack gateway ${sourceArgs} --url ${url} --token=${token || "TOKEN"}`;
}

/** One sensor's line: {name, text, low, connected} (pure). */
export function sensorLine(label, s) {
  if (!s) return { name: label, text: "no word from the gateway yet", low: false, connected: false };
  const parts = [];
  parts.push(typeof s.battery_pct === "number" ? `battery ${num(s.battery_pct, 0)} %` : "battery –");
  parts.push(typeof s.signal_pct === "number" ? `signal ${num(s.signal_pct, 0)} %` : "signal –");
  parts.push(typeof s.rate_hz === "number" ? `${num(s.rate_hz, s.rate_hz >= 100 ? 0 : 1)} Hz` : "rate –");
  if (s.connected === false) parts.push("not sending");
  const low = typeof s.battery_pct === "number" && s.battery_pct < LOW_BATTERY_PCT;
  return { name: s.id ? `${label} (${s.id})` : label, text: parts.join(" · "), low, connected: s.connected !== false };
}

/** The warnings to show for a status message: one per sensor whose battery is low (pure). */
export function batteryWarnings(status, roles = ROLES) {
  const sensors = (status && status.sensors) || {};
  return roles.filter(([role]) => {
    const b = sensors[role] && sensors[role].battery_pct;
    return typeof b === "number" && b < LOW_BATTERY_PCT;
  }).map(([role, label]) => `${label} sensor battery ${num(sensors[role].battery_pct, 0)} %: charge it or swap it `
    + "before the next athlete — it stops sending when empty.");
}

/** The line about holes in the stream (the `gap` errors since the page opened) (pure). */
export function gapText(n) {
  return `${n} hole${n === 1 ? "" : "s"} in the stream so far: samples the sensors sent that never arrived `
    + "(left out, not filled in). Many? Move the gateway closer to the sensors.";
}

/** The panel; feed it the viewer socket's `phase` and `status` messages. */
export function sensorsPanel(sessionId, { both = false } = {}) {
  const roles = both ? BOTH_ROLES : ROLES;
  const state = { status: null, connected: false, token: null, gaps: 0 };
  const gatewayLine = h("p", { class: "sensors-gateway", id: "sensors-gateway" });
  const rows = h("ul", { class: "sensor-list", id: "sensor-list" });
  const warn = h("div", { id: "battery-warning", role: "alert" });
  const gapLine = h("p", { class: "hint", id: "sensor-gaps" });
  const command = h("code", { class: "token-text", id: "gateway-command" });
  const commandHint = h("p", { class: "hint", id: "gateway-command-hint" });

  function render() {
    gatewayLine.textContent = state.connected ? "● Gateway connected" : "◌ Gateway not connected";
    gatewayLine.dataset.connected = String(state.connected);
    const sensors = (state.status && state.status.sensors) || {};
    mount(rows, ...roles.map(([role, label]) => {
      const line = sensorLine(label, state.status ? sensors[role] : null);
      return h("li", { class: `sensor${line.low ? " sensor-low" : ""}${line.connected ? "" : " sensor-off"}`, "data-role": role },
        h("strong", {}, line.name), " ", h("span", { class: "sensor-values" }, line.text));
    }));
    mount(warn, ...batteryWarnings(state.status, roles).map((w) => h("p", { class: "form-error battery-warning" }, "⚠ ", w)));
    gapLine.textContent = state.gaps ? gapText(state.gaps) : "";
    command.textContent = gatewayCommand(ingestUrl(sessionId), state.token, both ? "dot" : "ngimu", both);
    commandHint.textContent = state.token
      ? "With the token just created. Other sensors: Movella DOT over Bluetooth, or a stream of text lines (the gateway guide)."
      : "TOKEN: create a gateway token below (Gateway tokens); the command then appears here with it.";
  }
  // a token created in the Gateway tokens panel (components/gateway.js) fills in the command
  const onToken = (ev) => { if (ev.detail && ev.detail.sessionId === sessionId) { state.token = ev.detail.token; render(); } };
  document.addEventListener("gateway-token-created", onToken);

  const el = h("section", { class: "card sensors-panel", id: "sensors-panel", "aria-label": "Sensors" },
    h("h2", { class: "card-title" }, "Sensors"), gatewayLine, rows, warn, gapLine,
    h("p", { class: "hint" }, "No sensors yet? Start the sensor gateway on the computer beside the treadmill."),
    h("details", { class: "raw-details", id: "gateway-setup" }, h("summary", {}, "Details: the gateway command"),
      h("p", {}, command), commandHint));
  render();
  return {
    el,
    onPhase(msg) { if (state.connected !== !!msg.connected_gateway) { state.connected = !!msg.connected_gateway; render(); } },
    onStatus(msg) { state.status = msg; render(); },
    onGap() { state.gaps += 1; render(); },
    close() { document.removeEventListener("gateway-token-created", onToken); },
  };
}
