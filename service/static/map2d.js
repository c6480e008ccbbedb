// A 2-D map on a canvas: one cell per grid point (the first dimension along x, the second along
// y), a layer that colours each cell, marks drawn over it, switchable overlays, and the pointer:
// hover (the cell under it), click (a cell), drag (a rectangle in data coordinates).
"use strict";

class MapView {
  // `xs`, `ys`: the coordinates' values along the two dimensions; labels: the axes' titles.
  constructor(canvas, xs, ys, labels) {
    this.canvas = canvas;
    this.xs = xs; this.ys = ys;
    this.labels = labels;
    this.nx = xs.length; this.ny = ys.length;
    this.dx = this.nx > 1 ? (xs[this.nx - 1] - xs[0]) / (this.nx - 1) : 1;
    this.dy = this.ny > 1 ? (ys[this.ny - 1] - ys[0]) / (this.ny - 1) : 1;
    // the cells tile the plot area evenly, each centred on its grid point (a linspace axis)
    this.frame = new Frame(canvas, [xs[0] - this.dx / 2, xs[this.nx - 1] + this.dx / 2],
      [ys[0] - this.dy / 2, ys[this.ny - 1] + this.dy / 2]);
    this.colourOf = () => null;
    this.marks = [];      // functions (frame, view) drawing over the cells
    this.overlays = [];   // {name, visible, draw(frame)}
    this.selection = null;
    this.point = null;    // the clicked cell, ringed
    this.handlers = { hover: () => {}, leave: () => {}, click: () => {}, drag: () => {} };
    this.listen();
  }

  // The cell under a pointer at client coordinates, [i, j], or null outside the map.
  indexAt(clientX, clientY) {
    const [px, py] = this.canvasPixel(clientX, clientY);
    if (!this.frame.inside(px, py)) return null;
    const a = this.frame.area;
    const i = Math.floor((px - a.left) / a.width * this.nx), j = Math.floor((1 - (py - a.top) / a.height) * this.ny);
    return [Math.min(this.nx - 1, Math.max(0, i)), Math.min(this.ny - 1, Math.max(0, j))];
  }

  // Client coordinates → the canvas's own pixels (its content box: a CSS border is not drawn on).
  canvasPixel(clientX, clientY) {
    const cv = this.canvas, r = cv.getBoundingClientRect();
    const left = r.left + cv.clientLeft, top = r.top + cv.clientTop;
    return [(clientX - left) * cv.width / cv.clientWidth, (clientY - top) * cv.height / cv.clientHeight];
  }

  // The centre of cell (i, j) in canvas pixels (what a test moves the pointer to).
  cellCentre(i, j) {
    const a = this.frame.area;
    return { x: a.left + (i + 0.5) / this.nx * a.width, y: a.top + (1 - (j + 0.5) / this.ny) * a.height };
  }

  // Data coordinates of a canvas pixel.
  dataAt(px, py) { return [this.frame.dataX(px), this.frame.dataY(py)]; }

  draw() {
    const f = this.frame, c = f.ctx, a = f.area;
    f.clear();
    const img = c.createImageData(this.nx, this.ny);
    for (let i = 0; i < this.nx; i++) {
      for (let j = 0; j < this.ny; j++) {
        const rgb = this.colourOf(i, j);
        const k = ((this.ny - 1 - j) * this.nx + i) * 4;
        if (rgb) { img.data[k] = rgb[0]; img.data[k + 1] = rgb[1]; img.data[k + 2] = rgb[2]; img.data[k + 3] = 255; }
        else { img.data[k] = img.data[k + 1] = img.data[k + 2] = 245; img.data[k + 3] = 255; }  // missing: near white
      }
    }
    const cells = document.createElement("canvas");
    cells.width = this.nx; cells.height = this.ny;
    cells.getContext("2d").putImageData(img, 0, 0);
    c.imageSmoothingEnabled = false;  // one flat colour per cell: the values, not an interpolation
    c.drawImage(cells, a.left, a.top, a.width, a.height);
    for (const m of this.marks) m(f, this);
    for (const o of this.overlays) if (o.visible) o.draw(f);
    if (this.point) {
      const p = this.cellCentre(this.point[0], this.point[1]);
      f.clip(ctx => { ctx.strokeStyle = "#fff"; ctx.lineWidth = 2; ctx.beginPath(); ctx.arc(p.x, p.y, 6, 0, 2 * Math.PI); ctx.stroke();
        ctx.strokeStyle = "#000"; ctx.lineWidth = 1; ctx.beginPath(); ctx.arc(p.x, p.y, 7.5, 0, 2 * Math.PI); ctx.stroke(); });
    }
    if (this.selection) {
      const s = this.selection;
      c.strokeStyle = "#fff"; c.lineWidth = 1.5; c.setLineDash([4, 3]);
      c.strokeRect(Math.min(s.x0, s.x1), Math.min(s.y0, s.y1), Math.abs(s.x1 - s.x0), Math.abs(s.y1 - s.y0));
      c.setLineDash([]);
    }
    f.axes(this.labels[0], this.labels[1]);
  }

  // Pointer events: a press and release within a few pixels is a click, farther a drag.
  listen() {
    const cv = this.canvas;
    const local = ev => this.canvasPixel(ev.clientX, ev.clientY);
    let down = null;
    cv.addEventListener("mousedown", ev => {
      const [x, y] = local(ev);
      if (!this.frame.inside(x, y)) return;
      down = { x, y, ev }; ev.preventDefault();
    });
    cv.addEventListener("mousemove", ev => {
      const at = this.indexAt(ev.clientX, ev.clientY);
      if (at) this.handlers.hover(at[0], at[1]); else this.handlers.leave();
      if (down) {
        const [x, y] = local(ev);
        this.selection = { x0: down.x, y0: down.y, x1: x, y1: y };
        this.draw();
      }
    });
    cv.addEventListener("mouseleave", () => this.handlers.leave());
    window.addEventListener("mouseup", ev => {
      if (!down) return;
      const start = down; down = null;
      const [x, y] = local(ev);
      this.selection = null;
      if (Math.hypot(x - start.x, y - start.y) < 5) {
        const at = this.indexAt(start.ev.clientX, start.ev.clientY);
        this.draw();
        if (at) this.handlers.click(at[0], at[1]);
        return;
      }
      const a = this.frame.area;
      const clampX = v => Math.min(a.left + a.width, Math.max(a.left, v)), clampY = v => Math.min(a.top + a.height, Math.max(a.top, v));
      const [xa, ya] = this.dataAt(clampX(start.x), clampY(start.y)), [xb, yb] = this.dataAt(clampX(x), clampY(y));
      this.draw();
      this.handlers.drag([Math.min(xa, xb), Math.max(xa, xb)], [Math.min(ya, yb), Math.max(ya, yb)]);
    });
  }
}

// A colour bar for viridis over [lo, hi] with its label, on a canvas of its own.
function colourBar(parent, lo, hi, label) {
  const cv = newCanvas(parent, 90, 300, { class: "colourbar" });
  const c = cv.getContext("2d");
  const top = 14, bottom = 256, left = 8, w = 16;
  c.fillStyle = "#fff"; c.fillRect(0, 0, cv.width, cv.height);
  for (let k = 0; k <= bottom - top; k++) {
    const rgb = viridis(1 - k / (bottom - top));
    c.fillStyle = `rgb(${rgb[0]},${rgb[1]},${rgb[2]})`; c.fillRect(left, top + k, w, 1);
  }
  c.strokeStyle = "#333"; c.strokeRect(left + 0.5, top + 0.5, w, bottom - top);
  c.fillStyle = "#222"; c.font = "11px system-ui, sans-serif"; c.textBaseline = "middle"; c.textAlign = "left";
  for (const t of ticks(lo, hi, 5)) {
    const y = top + (1 - (t - lo) / (hi - lo || 1)) * (bottom - top);
    c.fillRect(left + w, y, 3, 1); c.fillText(fmt(t), left + w + 5, y);
  }
  c.textAlign = "left"; c.textBaseline = "top";
  wrapText(c, label, 2, bottom + 8, cv.width - 4, 13);
  return cv;
}

function wrapText(c, text, x, y, width, lineHeight) {
  let line = "";
  for (const word of String(text).split(" ")) {
    const next = line ? line + " " + word : word;
    if (c.measureText(next).width > width && line) { c.fillText(line, x, y); y += lineHeight; line = word; }
    else line = next;
  }
  if (line) c.fillText(line, x, y);
}
