// Samples no sensor measured (lost packets, filled in by interpolation): grey bands on the
// review plot, from the recording's conversion report (`interpolated_intervals_s`).

export const FILLED_COLOR = "rgba(120, 120, 120, 0.28)";

/** Plotly rectangles, one per filled-in stretch, named `filled-<k>` (pure). */
export function filledShapes(conversion) {
  const spans = (conversion && conversion.interpolated_intervals_s) || [];
  return spans.map(([t0, t1], k) => ({
    type: "rect", name: `filled-${k}`, xref: "x", yref: "paper", x0: t0, x1: t1, y0: 0, y1: 1, layer: "below",
    line: { width: 0 }, fillcolor: FILLED_COLOR,
  }));
}

/** `figure` with the filled-in stretches of `conversion` shaded (pure; the figure is not changed). */
export function withFilledBands(figure, conversion) {
  const shapes = filledShapes(conversion);
  if (!shapes.length) return figure;
  return { ...figure, layout: { ...figure.layout, shapes: [...(figure.layout.shapes || []), ...shapes] } };
}

/** The plot's note for the bands, or "" when there are none (pure). */
export function filledNote(conversion) {
  const n = (conversion && conversion.interpolated_samples && conversion.interpolated_samples.n_filled) || 0;
  return n ? ` Grey bands: ${n} samples filled in where a sensor lost packets.` : "";
}
