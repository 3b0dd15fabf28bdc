// Samples no sensor measured (lost packets, filled in by interpolation): grey bands on the
// review plot, from the recording's conversion report (`interpolated_intervals_s`).

export const FILLED_COLOR = "rgba(90, 90, 90, 0.12)";
export const FILLED_STRIP_COLOR = "rgba(60, 60, 60, 0.7)";

/**
 * Plotly rectangles per filled-in stretch (pure): a light grey veil over the plot's height (`filled-<k>`) and a
 * dark strip along its top (`filled-<k>-strip`) that stays visible over the bout bands.
 */
export function filledShapes(conversion) {
  const spans = (conversion && conversion.interpolated_intervals_s) || [];
  const rect = (name, t0, t1, y0, fillcolor) => ({ type: "rect", name, xref: "x", yref: "paper", x0: t0, x1: t1, y0, y1: 1,
    layer: "above", line: { width: 0 }, fillcolor });
  return spans.flatMap(([t0, t1], k) => [rect(`filled-${k}`, t0, t1, 0, FILLED_COLOR),
    rect(`filled-${k}-strip`, t0, t1, 0.97, FILLED_STRIP_COLOR)]);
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
  return n ? ` Grey, with a dark strip along the top: ${n} samples filled in where a sensor lost packets.` : "";
}
