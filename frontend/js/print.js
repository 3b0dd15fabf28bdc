// Printing (print.css, A4): Plotly lays its plots out for the screen's width, wider than a page;
// while printing they are laid out at the width of an A4 page's card, and for the screen after.
const PRINT_WIDTH_PX = 660; // 210 mm less the page's margins and a card's padding, at 96 px per inch

function plots() {
  return window.Plotly ? [...document.querySelectorAll(".js-plotly-plot")] : [];
}

function forPrint() {
  for (const el of plots()) {
    if (el.dataset.printWidth) continue;
    el.dataset.printWidth = "1";
    try { window.Plotly.relayout(el, { width: PRINT_WIDTH_PX, autosize: false }); } catch (e) { /* being removed */ }
  }
}

function forScreen() {
  for (const el of plots()) {
    if (!el.dataset.printWidth) continue;
    delete el.dataset.printWidth;
    try { window.Plotly.relayout(el, { width: null, autosize: true }); } catch (e) { /* being removed */ }
  }
}

const printing = window.matchMedia("print");
printing.addEventListener("change", () => (printing.matches ? forPrint() : forScreen()));
window.addEventListener("beforeprint", forPrint);
window.addEventListener("afterprint", forScreen);
