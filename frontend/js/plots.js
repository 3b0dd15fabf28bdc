// Plotly figure builders. The builders are pure (data in, {data, layout} out) so
// they can be tested without drawing; draw() is the only function touching Plotly.

// Colour-blind-safe pair (blue / orange) plus dash styles, so that colour is
// never the only thing telling two traces apart.
export const COLORS = ["#1f5fbf", "#c85a00", "#2b8a3e", "#7a3db8"];
export const DASHES = ["solid", "dash", "dot", "dashdot"];
const REFERENCE_COLOR = "#111111";
const ERROR_COLOR = "#b3261e";

/**
 * Text for a Plotly label (trace name, title, hover): Plotly renders a subset of HTML in text
 * (<a href>, <b>, <br>, entities), so a label typed by a user, e.g. a motion `<a href="…">`,
 * would become markup. Escaped, it is shown as typed. Every label goes through this (pure).
 */
export function plotText(value) {
  // (Plotly decodes &amp; &lt; &gt; but not &quot;: quotes are harmless once no tag can open)
  return String(value ?? "").replace(/&/g, "&amp;").replace(/</g, "&lt;").replace(/>/g, "&gt;");
}

const FONT = { family: "system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif", size: 15, color: "#1b2430" };

export function baseLayout(extra = {}) {
  return {
    font: FONT,
    paper_bgcolor: "#ffffff",
    plot_bgcolor: "#ffffff",
    margin: { l: 64, r: 24, t: 16, b: 48 },
    legend: { orientation: "h", x: 0, y: 1.02, yanchor: "bottom" },
    hovermode: "x unified",
    ...extra,
  };
}

function axis(title, extra = {}) {
  return { title: { text: plotText(title) }, gridcolor: "#e3e7ee", zerolinecolor: "#b8c0cc", ...extra };
}

/**
 * Knee angle over time. `series`: [{name, t, y}] (first is the estimate);
 * `reference`: optional {t, reference_deg, error_deg} drawn as in the paper's
 * Figure 5 (reference with the estimate, error trace in a panel below).
 */
export function angleFigure(series, reference = null) {
  const data = series.map((s, i) => ({
    type: "scatter",
    mode: "lines",
    name: plotText(s.name),
    x: s.t,
    y: s.y,
    line: { color: COLORS[i % COLORS.length], width: 2, dash: DASHES[i % DASHES.length] },
    hovertemplate: `%{y:.1f}°<extra>${plotText(s.name)}</extra>`,
  }));
  const layout = baseLayout({
    xaxis: axis("Time (s)", { rangeslider: { visible: true, thickness: 0.08 } }),
    yaxis: axis("Knee flexion (°)"),
  });
  if (reference) {
    data.push({
      type: "scatter", mode: "lines", name: "Reference (mocap)", x: reference.t, y: reference.reference_deg,
      line: { color: REFERENCE_COLOR, width: 1.5, dash: "dot" },
      hovertemplate: "%{y:.1f}°<extra>reference</extra>",
    });
    data.push({
      type: "scatter", mode: "lines", name: "Error (estimate − reference)", x: reference.t, y: reference.error_deg,
      yaxis: "y2", line: { color: ERROR_COLOR, width: 1.2 },
      hovertemplate: "%{y:.1f}°<extra>error</extra>",
    });
    layout.yaxis = axis("Knee flexion (°)", { domain: [0.34, 1] });
    layout.yaxis2 = axis("Error (°)", { domain: [0, 0.24], zeroline: true, nticks: 4 });
    layout.xaxis.anchor = "y2";
  }
  return { data, layout };
}

/**
 * Bland–Altman plot of the estimate against the reference: the difference (estimate −
 * reference) over the mean of the two, with the bias and the limits of agreement (bias ±
 * 1.96 SD) as lines. `reference`: {reference_deg, estimate_deg, error_deg}; `metrics`: the
 * comparison's {bias_deg, limits_of_agreement_deg}. At most `maxPoints` points are drawn (an
 * even thinning: the lines come from all samples).
 */
export function blandAltmanFigure(reference, metrics, maxPoints = 4000) {
  const n = reference.error_deg.length;
  const step = Math.max(1, Math.ceil(n / maxPoints));
  const x = [], y = [];
  for (let i = 0; i < n; i += step) {
    const e = reference.estimate_deg[i], r = reference.reference_deg[i];
    if (typeof e !== "number" || typeof r !== "number") continue; // a reference gap (null)
    x.push((e + r) / 2);
    y.push(e - r);
  }
  const lo = Math.min(...x), hi = Math.max(...x);
  const line = (value, name, dash) => ({
    type: "scatter", mode: "lines", name: plotText(`${name} ${value.toFixed(2)}°`), x: [lo, hi], y: [value, value],
    line: { color: name === "Bias" ? ERROR_COLOR : REFERENCE_COLOR, width: 1.5, dash }, hoverinfo: "skip",
  });
  const data = [{
    type: "scatter", mode: "markers", name: "Samples", x, y,
    marker: { color: COLORS[0], size: 4, opacity: 0.35 },
    hovertemplate: "mean %{x:.1f}°, difference %{y:.1f}°<extra></extra>",
  }];
  if (metrics && typeof metrics.bias_deg === "number") {
    const [l, u] = metrics.limits_of_agreement_deg;
    data.push(line(metrics.bias_deg, "Bias", "solid"), line(l, "Lower limit", "dash"), line(u, "Upper limit", "dash"));
  }
  const layout = baseLayout({
    hovermode: "closest",
    xaxis: axis("Mean of estimate and reference (°)"),
    yaxis: axis("Estimate − reference (°)", { zeroline: true }),
  });
  return { data, layout };
}

/** Band trace pair for mean ± SD (upper then lower, filled between). */
export function bandTraces(pct, mean, sd, name, color) {
  const upper = mean.map((m, i) => m + sd[i]);
  const lower = mean.map((m, i) => m - sd[i]);
  return [
    { type: "scatter", mode: "lines", x: pct, y: upper, line: { width: 0 }, hoverinfo: "skip", showlegend: false, name: plotText(`${name} +SD`) },
    { type: "scatter", mode: "lines", x: pct, y: lower, line: { width: 0 }, fill: "tonexty",
      fillcolor: hexToRgba(color, 0.18), hoverinfo: "skip", name: plotText(`${name} ± SD`) },
  ];
}

export function hexToRgba(hex, alpha) {
  const v = hex.replace("#", "");
  const r = parseInt(v.slice(0, 2), 16), g = parseInt(v.slice(2, 4), 16), b = parseInt(v.slice(4, 6), 16);
  return `rgba(${r},${g},${b},${alpha})`;
}

/**
 * Strides on a 0–100 % cycle. `cycles`: [{name, pct, mean_deg, sd_deg, curves_deg}].
 * Individual strides are thin lines, the mean is bold, ± SD a shaded band.
 */
export function cycleFigure(cycles, { showCurves = true, xTitle = "Gait cycle (%)" } = {}) {
  const data = [];
  cycles.forEach((c, i) => {
    const color = COLORS[i % COLORS.length];
    if (showCurves) {
      (c.curves_deg || []).forEach((curve, k) => data.push({
        type: "scatter", mode: "lines", x: c.pct, y: curve, name: plotText(`${c.name} strides`),
        legendgroup: `curves${i}`, showlegend: k === 0, hoverinfo: "skip",
        line: { color: hexToRgba(color, 0.25), width: 1 },
      }));
    }
    data.push(...bandTraces(c.pct, c.mean_deg, c.sd_deg, c.name, color));
    data.push({
      type: "scatter", mode: "lines", x: c.pct, y: c.mean_deg, name: plotText(`${c.name} mean`),
      line: { color, width: 3, dash: DASHES[i % DASHES.length] },
      hovertemplate: `%{x:.0f} %: %{y:.1f}°<extra>${plotText(c.name)}</extra>`,
    });
  });
  return { data, layout: baseLayout({ xaxis: axis(xTitle, { range: [0, 100] }), yaxis: axis("Knee flexion (°)") }) };
}

/** Progress of one metric across sessions: mean with ± SD error bars. */
const DAY_MS = 86400000;
const isoDay = (ms) => new Date(ms).toISOString().slice(0, 10);

/** A date axis for session dates ("YYYY-MM-DD"), one session or many: at least two weeks wide,
 * padded either side, whole-day ticks labelled as dates, never as times of day (pure). */
export function sessionDateAxis(dates) {
  const days = dates.map((d) => Date.parse(`${String(d).slice(0, 10)}T00:00:00Z`)).filter(Number.isFinite);
  if (!days.length) return { type: "date", tickformat: "%-d %b %Y" };
  const lo = Math.min(...days), hi = Math.max(...days);
  const pad = Math.max(3 * DAY_MS, (hi - lo) * 0.08, (14 * DAY_MS - (hi - lo)) / 2);
  const spanDays = (hi - lo + 2 * pad) / DAY_MS;
  const stepDays = [1, 2, 7, 14, 30.4375, 91.3125, 182.625, 365.25].find((k) => spanDays / k <= 8) || 365.25;
  const dtick = stepDays >= 30 ? `M${Math.round(stepDays / 30.4375)}` : stepDays * DAY_MS;
  return { type: "date", range: [isoDay(lo - pad), isoDay(hi + pad)], dtick, tickformat: "%-d %b %Y", hoverformat: "%-d %b %Y" };
}

export function progressFigure(points, metricLabel) {
  const sorted = [...points].sort((a, b) => String(a.date).localeCompare(String(b.date)));
  return {
    data: [{
      type: "scatter", mode: "lines+markers", name: plotText(metricLabel),
      x: sorted.map((p) => p.date), y: sorted.map((p) => p.mean),
      error_y: { type: "data", array: sorted.map((p) => p.sd ?? 0), visible: true, color: COLORS[0] },
      marker: { size: 11, color: COLORS[0], symbol: "circle" }, line: { color: COLORS[0], width: 2 },
      text: sorted.map((p) => `n = ${p.n}`),
      hovertemplate: "%{x}: %{y:.1f} (%{text})<extra></extra>",
    }],
    layout: baseLayout({ xaxis: axis("Session date", sessionDateAxis(sorted.map((p) => p.date))), yaxis: axis(metricLabel), hovermode: "closest" }),
  };
}

/** The live plot's layout (one knee, or both: `extra` adds the legend). */
export function baseLayoutLive(windowS = 10, extra = {}) {
  return baseLayout({
    xaxis: axis("Time (s)", { range: [0, windowS] }),
    yaxis: axis("Knee flexion (°)", { range: [-10, 100] }),
    showlegend: false, hovermode: false, margin: { l: 64, r: 16, t: 8, b: 44 }, ...extra,
  });
}

/** The live plot's top (°): 100, raised in steps of 10 to keep the highest angle seen in view
 * (a running swing or a deep squat goes past 100°); it never comes down, so the axis stays still (pure). */
export function liveYTop(top, values) {
  let hi = -Infinity;
  for (const v of values) if (Number.isFinite(v) && v > hi) hi = v;
  return Math.max(top, 100, Number.isFinite(hi) ? Math.ceil((hi + 5) / 10) * 10 : 100);
}

/** Empty live trace, filled with Plotly.extendTraces. */
export function liveFigure(windowS = 10) {
  return {
    data: [{ type: "scatter", mode: "lines", name: "Knee flexion", x: [], y: [], line: { color: COLORS[0], width: 3 } }],
    layout: baseLayoutLive(windowS),
  };
}

export const PLOT_CONFIG = { responsive: true, displaylogo: false, modeBarButtonsToRemove: ["lasso2d", "select2d"] };

/** Draw (or redraw) a figure in `el`. Shows a readable message when Plotly is missing. */
export function draw(el, figure, config = PLOT_CONFIG) {
  if (!window.Plotly) {
    el.textContent = "Plotting library not loaded (/vendor/plotly.min.js); the numbers below are still valid.";
    return null;
  }
  return window.Plotly.react(el, figure.data, figure.layout, config);
}
