// The figures' frame: a canvas with a plot area, data ranges, ticks and axis labels. Plain
// canvas (no plotting library): the figures are maps of cells, point clouds and lines, which a
// frame of a hundred lines draws, and the page keeps working with no internet and nothing to vendor.
"use strict";

const MARGIN = { left: 64, right: 16, top: 14, bottom: 44 };

// About `n` round tick values over [lo, hi].
function ticks(lo, hi, n) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / Math.max(1, n);
  const mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 2.5, 5, 10].map(f => f * mag).find(s => s >= raw) || 10 * mag;
  const out = [];
  for (let v = Math.ceil(lo / step - 1e-9) * step; v <= hi + step * 1e-9; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return out;
}

function fmt(v) {
  if (!Number.isFinite(v)) return String(v);
  const a = Math.abs(v);
  return a !== 0 && (a < 1e-3 || a >= 1e5) ? v.toExponential(2) : String(Number(v.toPrecision(4)));
}

// "long_name (units)" of a coordinate or variable entry of the manifest (units "1" left out).
function axisLabel(name, entry) {
  const a = (entry && entry.attrs) || {};
  const long = a.long_name || name;
  return a.units && a.units !== "1" ? `${long} (${a.units})` : `${long}`;
}

// The finite extent of some numbers, widened where it is a single value.
function extent(values) {
  let lo = Infinity, hi = -Infinity;
  for (const v of values) if (Number.isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; }
  if (lo === Infinity) return [0, 1];
  if (lo === hi) { const d = Math.abs(lo) * 0.05 || 0.5; return [lo - d, hi + d]; }
  return [lo, hi];
}

class Frame {
  // `canvas`: the element; x, y: [lo, hi] data ranges; the plot area is inside MARGIN.
  constructor(canvas, x, y, opts) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.x = x; this.y = y;
    this.opts = opts || {};
    this.area = { left: MARGIN.left, top: MARGIN.top, width: canvas.width - MARGIN.left - MARGIN.right,
      height: canvas.height - MARGIN.top - MARGIN.bottom };
  }
  px(x) { return this.area.left + (x - this.x[0]) / (this.x[1] - this.x[0]) * this.area.width; }
  py(y) { return this.area.top + (1 - (y - this.y[0]) / (this.y[1] - this.y[0])) * this.area.height; }
  dataX(px) { return this.x[0] + (px - this.area.left) / this.area.width * (this.x[1] - this.x[0]); }
  dataY(py) { return this.y[0] + (1 - (py - this.area.top) / this.area.height) * (this.y[1] - this.y[0]); }
  inside(px, py) {
    const a = this.area;
    return px >= a.left && px < a.left + a.width && py >= a.top && py < a.top + a.height;
  }
  clear() {
    const c = this.ctx;
    c.fillStyle = "#fff"; c.fillRect(0, 0, this.canvas.width, this.canvas.height);
  }
  axes(xlabel, ylabel) {
    const c = this.ctx, a = this.area;
    c.strokeStyle = "#333"; c.lineWidth = 1; c.strokeRect(a.left + 0.5, a.top + 0.5, a.width, a.height);
    c.fillStyle = "#222"; c.font = "12px system-ui, sans-serif";
    c.textAlign = "center"; c.textBaseline = "top";
    for (const t of ticks(this.x[0], this.x[1], Math.max(2, Math.floor(a.width / 80)))) {
      const p = this.px(t);
      c.beginPath(); c.moveTo(p, a.top + a.height); c.lineTo(p, a.top + a.height + 4); c.stroke();
      c.fillText(fmt(t), p, a.top + a.height + 6);
    }
    c.fillText(xlabel || "", a.left + a.width / 2, a.top + a.height + 24);
    c.textAlign = "right"; c.textBaseline = "middle";
    for (const t of ticks(this.y[0], this.y[1], Math.max(2, Math.floor(a.height / 50)))) {
      const p = this.py(t);
      c.beginPath(); c.moveTo(a.left, p); c.lineTo(a.left - 4, p); c.stroke();
      c.fillText(fmt(t), a.left - 6, p);
    }
    c.save(); c.translate(14, a.top + a.height / 2); c.rotate(-Math.PI / 2);
    c.textAlign = "center"; c.textBaseline = "middle"; c.fillText(ylabel || "", 0, 0); c.restore();
  }
  clip(draw) {
    const c = this.ctx, a = this.area;
    c.save(); c.beginPath(); c.rect(a.left, a.top, a.width, a.height); c.clip(); draw(c); c.restore();
  }
  // A polyline through (xs[i], ys[i]), broken where a value is missing.
  line(xs, ys, style) {
    this.clip(c => {
      c.strokeStyle = style.colour || "#000"; c.lineWidth = style.width || 1.5;
      c.setLineDash(style.dash || []);
      c.beginPath();
      let on = false;
      for (let i = 0; i < xs.length; i++) {
        if (!Number.isFinite(xs[i]) || !Number.isFinite(ys[i])) { on = false; continue; }
        const X = this.px(xs[i]), Y = this.py(ys[i]);
        if (on) c.lineTo(X, Y); else c.moveTo(X, Y);
        on = true;
      }
      c.stroke(); c.setLineDash([]);
    });
  }
  points(xs, ys, style) {
    const r = style.radius || 1.5;
    this.clip(c => {
      c.fillStyle = style.colour || "#000";
      for (let i = 0; i < xs.length; i++) {
        if (!Number.isFinite(xs[i]) || !Number.isFinite(ys[i])) continue;
        const col = style.colourOf ? style.colourOf(i) : null;
        if (col) c.fillStyle = col;
        if (style.shape === "square") c.fillRect(this.px(xs[i]) - r, this.py(ys[i]) - r, 2 * r, 2 * r);
        else { c.beginPath(); c.arc(this.px(xs[i]), this.py(ys[i]), r, 0, 2 * Math.PI); c.fill(); }
        if (style.stroke) { c.strokeStyle = style.stroke; c.lineWidth = 1; c.stroke(); }
      }
    });
  }
  // Vertical error bars (ys[i] +- es[i]).
  errorBars(xs, ys, es, colour) {
    this.clip(c => {
      c.strokeStyle = colour; c.lineWidth = 1;
      for (let i = 0; i < xs.length; i++) {
        if (![xs[i], ys[i], es[i]].every(Number.isFinite)) continue;
        const X = this.px(xs[i]);
        c.beginPath(); c.moveTo(X, this.py(ys[i] - es[i])); c.lineTo(X, this.py(ys[i] + es[i])); c.stroke();
      }
    });
  }
}

// A legend: a list of (colour, text) entries, each with its swatch, as HTML beside a figure.
function legend(entries, title) {
  return el("div", { class: "legend" }, title ? el("div", { class: "legend-title", text: title }) : null,
    ...entries.map(([colour, text, attrs]) => el("div", { class: "legend-entry", ...(attrs || {}) },
      el("span", { class: "swatch", style: `background:${colour}` }), el("span", { text }))));
}

// A canvas of `width` x `height` CSS pixels in `parent`.
function newCanvas(parent, width, height, attrs) {
  const c = el("canvas", { width, height, ...(attrs || {}) });
  parent.append(c);
  return c;
}
