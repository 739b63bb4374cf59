// Small canvas plots for the Graphics panel: strip charts over time and
// phase-space traces. No library: the page works offline.
"use strict";

const PLOT_COLOURS = ["#1565c0", "#c62828", "#2e7d32"];

function niceRange(lo, hi) {
  if (!isFinite(lo) || !isFinite(hi)) return [-1, 1];
  if (hi - lo < 1e-9) { const m = Math.max(Math.abs(lo) * 0.05, 1e-3); return [lo - m, hi + m]; }
  const pad = (hi - lo) * 0.08;
  return [lo - pad, hi + pad];
}

function axes(ctx, w, h, x0, x1, y0, y1, xlabel) {
  ctx.clearRect(0, 0, w, h);
  ctx.strokeStyle = "#ccc"; ctx.fillStyle = "#555"; ctx.font = "10px sans-serif";
  ctx.lineWidth = 1;
  for (let k = 0; k <= 4; k++) {
    const y = 8 + (h - 24) * k / 4;
    ctx.beginPath(); ctx.moveTo(44, y); ctx.lineTo(w - 4, y); ctx.stroke();
    const v = y1 - (y1 - y0) * k / 4;
    ctx.fillText(Math.abs(v) >= 1000 ? v.toExponential(1) : v.toFixed(3), 2, y + 3);
  }
  ctx.fillText(x0.toFixed(2), 44, h - 3);
  const right = x1.toFixed(2) + (xlabel ? " " + xlabel : "");
  ctx.fillText(right, w - 6 - ctx.measureText(right).width, h - 3);
}

// series: [{xs, ys, colour, dash}]
function stripChart(canvas, series, xlabel) {
  const ctx = canvas.getContext("2d"), w = canvas.width, h = canvas.height;
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const s of series) {
    for (let i = 0; i < s.xs.length; i++) {
      const y = s.ys[i];
      if (y === null || !isFinite(y)) continue;
      x0 = Math.min(x0, s.xs[i]); x1 = Math.max(x1, s.xs[i]);
      y0 = Math.min(y0, y); y1 = Math.max(y1, y);
    }
  }
  if (!isFinite(x0)) { axes(ctx, w, h, 0, 1, -1, 1, xlabel); return; }
  if (x1 - x0 < 1e-9) x1 = x0 + 1;
  [y0, y1] = niceRange(y0, y1);
  axes(ctx, w, h, x0, x1, y0, y1, xlabel);
  const X = x => 44 + (w - 48) * (x - x0) / (x1 - x0);
  const Y = y => 8 + (h - 24) * (y1 - y) / (y1 - y0);
  for (const s of series) {
    ctx.strokeStyle = s.colour; ctx.setLineDash(s.dash ? [4, 3] : []); ctx.lineWidth = 1.3;
    ctx.beginPath();
    let pen = false;
    for (let i = 0; i < s.xs.length; i++) {
      const y = s.ys[i];
      if (y === null || !isFinite(y)) { pen = false; continue; }
      if (pen) ctx.lineTo(X(s.xs[i]), Y(y)); else ctx.moveTo(X(s.xs[i]), Y(y));
      pen = true;
    }
    ctx.stroke();
  }
  ctx.setLineDash([]);
}

function phasePlot(canvas, qs, qds, colour) {
  const ctx = canvas.getContext("2d"), w = canvas.width, h = canvas.height;
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (let i = 0; i < qs.length; i++) {
    if (qs[i] === null || qds[i] === null) continue;
    x0 = Math.min(x0, qs[i]); x1 = Math.max(x1, qs[i]);
    y0 = Math.min(y0, qds[i]); y1 = Math.max(y1, qds[i]);
  }
  [x0, x1] = niceRange(x0, x1); [y0, y1] = niceRange(y0, y1);
  axes(ctx, w, h, x0, x1, y0, y1, "rad");
  const X = x => 44 + (w - 48) * (x - x0) / (x1 - x0);
  const Y = y => 8 + (h - 24) * (y1 - y) / (y1 - y0);
  ctx.strokeStyle = colour; ctx.lineWidth = 1.2; ctx.beginPath();
  let pen = false;
  for (let i = 0; i < qs.length; i++) {
    if (qs[i] === null || qds[i] === null) { pen = false; continue; }
    if (pen) ctx.lineTo(X(qs[i]), Y(qds[i])); else ctx.moveTo(X(qs[i]), Y(qds[i]));
    pen = true;
  }
  ctx.stroke();
  if (qs.length) {
    const i = qs.length - 1;
    if (qs[i] !== null && qds[i] !== null) {
      ctx.fillStyle = colour; ctx.beginPath(); ctx.arc(X(qs[i]), Y(qds[i]), 3, 0, 2 * Math.PI); ctx.fill();
    }
  }
}

window.V15Plots = { PLOT_COLOURS, stripChart, phasePlot };
