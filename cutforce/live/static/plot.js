// cutforce live: a small canvas plotter written for the page (no library, nothing loaded).
// Everything is drawn in device pixels: one envelope column per device pixel.
"use strict";

const Plot = (() => {
  const css = getComputedStyle(document.documentElement);
  const color = (name) => css.getPropertyValue(name).trim();
  const FONT = "DejaVu Sans, system-ui, sans-serif";

  // Nice tick values covering [lo, hi], about `count` of them.
  function ticks(lo, hi, count) {
    if (!(hi > lo)) return [lo];
    const raw = (hi - lo) / Math.max(count, 1);
    const mag = Math.pow(10, Math.floor(Math.log10(raw)));
    const step = [1, 2, 2.5, 5, 10].map((m) => m * mag).find((s) => s >= raw) || 10 * mag;
    const out = [];
    for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) {
      out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
    }
    return out;
  }

  function label(v) {
    const a = Math.abs(v);
    if (a >= 1000) return v.toFixed(0);
    if (a >= 10 || a === 0) return String(+v.toFixed(1));
    return String(+v.toPrecision(3));
  }

  // Size the canvas to its box in device pixels; return the drawing context and frame.
  function frame(canvas, margin) {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
    const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    const ctx = canvas.getContext("2d");
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, w, h);
    const m = margin.map((v) => Math.round(v * dpr));
    return { ctx, dpr, w, h, x0: m[3], y0: m[0], x1: w - m[1], y1: h - m[2] };
  }

  function plotWidth(canvas, margin) {
    const dpr = window.devicePixelRatio || 1;
    return Math.max(16, Math.round(canvas.clientWidth * dpr) - Math.round((margin[1] + margin[3]) * dpr));
  }

  // Axes with grid, tick labels and axis titles. xr, yr: [lo, hi]; xfmt formats x ticks.
  function axes(f, xr, yr, opts) {
    const { ctx, dpr } = f;
    ctx.font = `${11 * dpr}px ${FONT}`;
    ctx.lineWidth = 1;
    ctx.strokeStyle = color("--line");
    ctx.fillStyle = color("--dim");
    const sx = (x) => f.x0 + (x - xr[0]) / (xr[1] - xr[0]) * (f.x1 - f.x0);
    const sy = (y) => f.y1 - (y - yr[0]) / (yr[1] - yr[0]) * (f.y1 - f.y0);
    ctx.textAlign = "right"; ctx.textBaseline = "middle";
    for (const t of ticks(yr[0], yr[1], Math.max(2, (f.y1 - f.y0) / (38 * dpr)))) {
      const y = Math.round(sy(t)) + 0.5;
      ctx.beginPath(); ctx.moveTo(f.x0, y); ctx.lineTo(f.x1, y); ctx.stroke();
      ctx.fillText(label(t), f.x0 - 5 * dpr, y);
    }
    ctx.textAlign = "center"; ctx.textBaseline = "top";
    const xfmt = opts.xfmt || label;
    for (const t of ticks(xr[0], xr[1], Math.max(2, (f.x1 - f.x0) / (90 * dpr)))) {
      const x = Math.round(sx(t)) + 0.5;
      ctx.beginPath(); ctx.moveTo(x, f.y0); ctx.lineTo(x, f.y1); ctx.stroke();
      ctx.fillText(xfmt(t), x, f.y1 + 4 * dpr);
    }
    ctx.strokeStyle = color("--dim");
    ctx.strokeRect(f.x0 + 0.5, f.y0 + 0.5, f.x1 - f.x0 - 1, f.y1 - f.y0 - 1);
    if (opts.ylabel) {
      ctx.save(); ctx.translate(11 * dpr, (f.y0 + f.y1) / 2); ctx.rotate(-Math.PI / 2);
      ctx.textAlign = "center"; ctx.textBaseline = "middle"; ctx.fillText(opts.ylabel, 0, 0);
      ctx.restore();
    }
    if (opts.xlabel) {
      ctx.textAlign = "center"; ctx.textBaseline = "bottom";
      ctx.fillText(opts.xlabel, (f.x0 + f.x1) / 2, f.h - 1);
    }
    return { sx, sy };
  }

  // A y range that grows at once and shrinks only after it has been too wide for a while.
  class Range {
    constructor(min) { this.lo = -min; this.hi = min; this.min = min; this.since = 0; }
    update(lo, hi, now) {
      if (!isFinite(lo) || !isFinite(hi)) return [this.lo, this.hi];
      lo = Math.min(lo, 0); hi = Math.max(hi, 0);
      const pad = Math.max((hi - lo) * 0.08, this.min);
      lo -= pad; hi += pad;
      if (lo < this.lo || hi > this.hi) { this.lo = Math.min(lo, this.lo); this.hi = Math.max(hi, this.hi); this.since = now; }
      else if ((hi - lo) < 0.6 * (this.hi - this.lo)) {
        if (now - this.since > 1500) { this.lo = lo; this.hi = hi; this.since = now; }
      } else { this.since = now; }
      return [this.lo, this.hi];
    }
  }

  // Min/max envelope, one column per device pixel; consecutive columns joined so that
  // the trace is continuous; invalid columns grey; empty columns (NaN) left blank.
  function envelope(f, s, lo, hi, valid) {
    const { ctx } = f;
    const n = lo.length;
    const good = new Path2D(), bad = new Path2D();
    let pmin = NaN, pmax = NaN;
    for (let i = 0; i < n; i++) {
      let a = lo[i], b = hi[i];
      if (!(a === a)) { pmin = pmax = NaN; continue; }
      if (pmax === pmax) { a = Math.min(a, pmax); b = Math.max(b, pmin); }
      pmin = lo[i]; pmax = hi[i];
      const yTop = Math.round(s.sy(b)), yBot = Math.round(s.sy(a));
      (valid[i] >= 0.5 ? good : bad).rect(f.x0 + i, yTop, 1, Math.max(1, yBot - yTop + 1));
    }
    ctx.fillStyle = color("--invalid"); ctx.fill(bad);
    ctx.fillStyle = color("--force"); ctx.fill(good);
  }

  function vline(f, x, style, dash, text) {
    const { ctx, dpr } = f;
    if (x < f.x0 || x > f.x1) return;
    ctx.save();
    ctx.strokeStyle = style; ctx.fillStyle = style; ctx.lineWidth = 1.5 * dpr;
    ctx.setLineDash(dash.map((d) => d * dpr));
    ctx.beginPath(); ctx.moveTo(x, f.y0); ctx.lineTo(x, f.y1); ctx.stroke();
    if (text) {
      ctx.setLineDash([]);
      ctx.font = `${10.5 * dpr}px ${FONT}`; ctx.textAlign = "left"; ctx.textBaseline = "top";
      ctx.fillText(text, x + 3 * dpr, f.y0 + 2 * dpr);
    }
    ctx.restore();
  }

  // Largest value per pixel of a regularly spaced series (no peak lost when bins > pixels).
  function peaks(f, s, values, step, xmax, style) {
    const { ctx } = f;
    const cols = f.x1 - f.x0;
    const top = new Float32Array(cols).fill(NaN);
    for (let k = 0; k < values.length; k++) {
      const x = Math.floor((k * step) / xmax * cols);
      if (x >= 0 && x < cols && !(top[x] >= values[k])) top[x] = values[k];
    }
    ctx.strokeStyle = style; ctx.lineWidth = 1.2 * f.dpr;
    ctx.beginPath();
    let pen = false;
    for (let x = 0; x < cols; x++) {
      if (!(top[x] === top[x])) continue;
      const y = s.sy(top[x]);
      if (pen) ctx.lineTo(f.x0 + x, y); else { ctx.moveTo(f.x0 + x, y); pen = true; }
    }
    ctx.stroke();
  }

  return { ticks, label, frame, plotWidth, axes, Range, envelope, vline, peaks, color };
})();
