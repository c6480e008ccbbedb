// The figures of one-dimensional results, drawn from a job's data: a point's orbit (time series,
// phase portrait with the strobe points), bifurcation diagrams with the LLE below, amplitude
// responses, continuation branches with their bifurcation points, curves of bifurcations,
// attractors along a parameter (fractions with SE); and the lines an overlay draws over a map.
"use strict";

// Rows of a (rows, n) array as arrays (a typed array's views).
function rows(arr) {
  const n = arr.shape[arr.shape.length - 1] || 1, out = [];
  for (let r = 0; r < arr.values.length / n; r++) out.push(arr.values.subarray(r * n, (r + 1) * n));
  return out;
}

// Floats with the manifest's fill values as NaN (an integer variable's reserved value).
function masked(entry, arr) {
  const out = new Float64Array(arr.values.length);
  for (let k = 0; k < out.length; k++) out[k] = isFill(entry, arr.values[k]) ? NaN : Number(arr.values[k]);
  return { ...arr, values: out };
}

async function loadAll(id, m, names) {
  const out = {};
  await Promise.all(names.filter(n => m.variables[n] || m.coords[n]).map(async n => {
    const a = await fetchArray(id, n, m.level);
    out[n] = masked(m.variables[n] || m.coords[n], a);
  }));
  return out;
}

// A figure block: a title, a canvas, and a legend under it.
function figure(parent, title, width, height, id) {
  const box = el("div", { class: "figure" }, el("h4", { text: title }));
  const cv = el("canvas", { width, height, class: "figure-canvas", id });
  box.append(cv);
  parent.append(box);
  return { box, canvas: cv };
}

// ------------------------------------------------------------------ a branch as lines

// A continuation job's branches (its points split into stable and unstable runs) or a curve
// job's curves, in the plane of `dims` (two model parameters, or x0, v0: the orbits' states).
async function overlayLines(id, m, dims) {
  const lines = [];
  if (m.kind === "bifurcation_curve") {
    const [p, q] = [m.attrs.parameter, m.attrs.second_parameter];
    const a = await loadAll(id, m, [p, q]);
    const swap = dims[0] === q;
    for (const [xr, yr] of rows(a[p]).map((r, k) => [r, rows(a[q])[k]])) lines.push({ xs: swap ? yr : xr, ys: swap ? xr : yr, stable: true });
    return lines;
  }
  const p = m.attrs.parameter;
  const inPlane = dims.includes(p);
  const names = inPlane ? [p, "stable", "bifurcation_value"] : ["x", "v", "stable", "bifurcation_x", "bifurcation_v"];
  const other = inPlane ? dims.find(d => d !== p) : null;
  const a = await loadAll(id, m, names.concat(other ? [other] : []));
  const nb = m.dims.branch;
  const otherAt = b => other && a[other] ? a[other].values[a[other].values.length === nb ? b : 0] : m.attrs[other];
  const stab = rows(a.stable);
  const along = inPlane ? rows(a[p]) : rows(a.x), across = inPlane ? null : rows(a.v);
  for (let b = 0; b < nb; b++) {
    const xs = along[b], ys = inPlane ? xs.map(() => otherAt(b)) : across[b];
    // a run per stability: each drawn in its own style, joined at the change
    let start = 0;
    for (let k = 1; k <= xs.length; k++) {
      if (k === xs.length || stab[b][k] !== stab[b][start]) {
        const end = Math.min(k + 1, xs.length);
        const seg = { xs: xs.slice(start, end), ys: ys.slice(start, end), stable: stab[b][start] === 1 };
        if (dims[0] !== (inPlane ? p : "x0")) [seg.xs, seg.ys] = [seg.ys, seg.xs];
        lines.push(seg);
        start = k;
      }
    }
    const bx = inPlane ? rows(a.bifurcation_value)[b] : rows(a.bifurcation_x)[b];
    const by = inPlane ? bx.map(() => otherAt(b)) : rows(a.bifurcation_v)[b];
    lines.push({ xs: [], ys: [], stable: true, bx: dims[0] === (inPlane ? p : "x0") ? bx : by, by: dims[0] === (inPlane ? p : "x0") ? by : bx });
  }
  return lines;
}

// ------------------------------------------------------------------ a point's orbit (a trajectory job)

// Forcing periods of an orbit's time series drawn (its phase portrait shows them all).
const TIME_SERIES_PERIODS = 20;

async function drawOrbit(id, parent, opts) {
  const m = await fetchManifest(id);
  const a = await loadAll(id, m, ["t", "x", "v", "x_strobe", "v_strobe", "escape_time"]);
  parent.replaceChildren();
  const cases = m.dims.case;
  const row = el("div", { class: "figure-row" });
  parent.append(row);
  for (let c = 0; c < cases; c++) {
    const t = rows(a.t)[c], x = rows(a.x)[c], v = rows(a.v)[c], xs = rows(a.x_strobe)[c], vs = rows(a.v_strobe)[c];
    // the last periods only: 300 periods of an oscillation side by side read as a filled band
    const tail = Math.max(1, Math.floor(t.length * Math.min(1, TIME_SERIES_PERIODS / xs.length)));
    const tt = t.subarray(t.length - tail), xt = x.subarray(x.length - tail);
    const ts = figure(row, `x(t), the last ${Math.min(TIME_SERIES_PERIODS, xs.length)} periods${cases > 1 ? ` (case ${c})` : ""}`, 520, 300);
    const ft = new Frame(ts.canvas, extent(tt), extent(xt));
    ft.clear(); ft.line(tt, xt, { colour: "#1f77b4", width: 1 }); ft.axes("t (time since the initial condition)", "x");
    const ph = figure(row, "phase portrait (strobe points x(nT), v(nT) in red)", 420, 360, c === 0 ? "phase" : undefined);
    const fp = new Frame(ph.canvas, extent(x), extent(v));
    fp.clear(); fp.line(x, v, { colour: "#9ecae1", width: 1 }); fp.points(xs, vs, { colour: "#d62728", radius: 2.5 }); fp.axes("x", "v = x'");
    const esc = a.escape_time.values[c];
    // what the attractor is: the map's label at the point, and the strobe points' own count
    const distinct = new Set(Array.from(xs.slice(-64)).map((xv, k) => `${xv.toPrecision(5)},${vs[xs.length - 64 + k]?.toPrecision(5)}`)).size;
    const words = Number.isFinite(esc) ? `escapes at t = ${fmt(esc)}` : distinct <= 32 ? `${distinct} distinct strobe points over the last 64 periods (period ${distinct})` : `not periodic within the last 64 strobe points`;
    const reach = opts && opts.attractorAt !== undefined && ex.arrays.attractor ? attractorWords(ex.arrays.attractor.values[opts.attractorAt]) : "";
    ph.box.append(el("p", { class: "muted", id: c === 0 ? "orbit-attractor" : undefined, text: `the orbit: ${words}${reach ? "; the map's attractor there: " + reach : ""}` }));
  }
  // the strobe points as the page drew them, for whoever checks them (tests read these)
  parent.dataset.job = id;
  parent.dataset.strobeX = JSON.stringify(Array.from(rows(a.x_strobe)[0]));
  parent.dataset.strobeV = JSON.stringify(Array.from(rows(a.v_strobe)[0]));
}

function attractorWords(v) {
  if (v === -1) return "escaped";
  if (v === -2) return "unsettled";
  const cat = catalogue();
  return (cat && cat[v] && cat[v].name) || `A${v}`;
}

// ------------------------------------------------------------------ the 1-D kinds

// Classes of a regime value for colouring points: its flag's colour.
function regimeColour(r) { return REGIME_COLOURS[r] || "#000"; }

async function drawKind1d(id, m, parent) {
  const kind = m.kind;
  const draw = { bifurcation: drawBifurcation, lyapunov: drawLyapunov1d, basin: drawLyapunov1d, amplitude: drawAmplitude,
    trajectory: (i, mm, p) => drawOrbit(i, p), continuation: drawContinuation, bifurcation_curve: drawCurves, attractors: drawAttractors }[kind];
  if (!draw) { parent.append(el("p", { class: "muted", text: `no interactive figure for kind ${kind}` })); return; }
  await draw(id, m, parent);
}

function axisOf(m) { return gridDims(m)[0]; }

async function drawBifurcation(id, m, parent) {
  const p = axisOf(m);
  const a = await loadAll(id, m, [p, "x", "lle", "regime"]);
  const P = a[p].values, X = rows(a.x);
  const xs = [], ys = [], cs = [];
  X.forEach((r, k) => r.forEach(v => { xs.push(P[k]); ys.push(v); cs.push(a.regime ? a.regime.values[k] : 1); }));
  const f1 = figure(parent, "bifurcation diagram: strobe points x(nT) per parameter value", 820, 360, "fig-main");
  const fr = new Frame(f1.canvas, extent(P), extent(ys));
  fr.clear(); fr.points(xs, ys, { radius: 1, colourOf: k => regimeColour(cs[k]) }); fr.axes(axisLabel(p, m.coords[p]), "x(nT)");
  f1.box.append(regimeLegend(m));
  const f2 = figure(parent, "largest Lyapunov exponent", 820, 220);
  const fl = new Frame(f2.canvas, extent(P), extent(a.lle.values));
  fl.clear(); fl.line(P, a.lle.values, { colour: "#333", width: 1 }); fl.line(extent(P), [0, 0], { colour: "#aaa", width: 1, dash: [3, 3] });
  fl.axes(axisLabel(p, m.coords[p]), axisLabel("lle", m.variables.lle));
}

function regimeLegend(m) {
  const e = m.variables.regime;
  if (!e) return null;
  return legend(e.attrs.flag_values.map((v, k) => [regimeColour(v), e.attrs.flag_meanings.split(" ")[k].replace("_", " ")]), "regime");
}

async function drawLyapunov1d(id, m, parent) {
  const p = axisOf(m);
  const a = await loadAll(id, m, [p, "lle", "lle2", "lle_stderr", "regime"]);
  const P = a[p].values;
  const f = figure(parent, "Lyapunov exponents (points coloured by regime; bars: SE of the largest)", 820, 380, "fig-main");
  const fr = new Frame(f.canvas, extent(P), extent([...a.lle.values, ...(a.lle2 ? a.lle2.values : [])]));
  fr.clear();
  if (a.lle2) fr.line(P, a.lle2.values, { colour: "#999", width: 1, dash: [4, 3] });
  fr.line(P, a.lle.values, { colour: "#333", width: 1 });
  if (a.lle_stderr) fr.errorBars(P, a.lle.values, a.lle_stderr.values, "#333");
  fr.points(P, a.lle.values, { radius: 3, colourOf: k => regimeColour(a.regime.values[k]) });
  fr.axes(axisLabel(p, m.coords[p]), "exponent (largest solid, second dashed)");
  f.box.append(regimeLegend(m));
}

async function drawAmplitude(id, m, parent) {
  const p = axisOf(m);
  const a = await loadAll(id, m, [p, "A", "stable", "sweep_up_A", "sweep_down_A"]);
  const P = a[p].values;
  const nb = m.dims.branch, np = P.length;
  const per = a.A.values.length / (np * nb);  // families (a second axis) between the axis and the branch
  const f = figure(parent, "amplitude response: harmonic-balance branches (solid stable, dashed unstable), sweeps up ▲ and down ▼", 820, 420, "fig-main");
  const fr = new Frame(f.canvas, extent(P), extent([...a.A.values, ...(a.sweep_up_A ? a.sweep_up_A.values : [])]));
  fr.clear();
  for (let fam = 0; fam < per; fam++) for (let b = 0; b < nb; b++) {
    const col = categorical(fam);
    const A = [], S = [];
    for (let k = 0; k < np; k++) { const idx = (k * per + fam) * nb + b; A.push(a.A.values[idx]); S.push(a.stable ? a.stable.values[idx] : 1); }
    fr.line(P, A.map((v, k) => S[k] === 1 ? v : NaN), { colour: col, width: 2 });
    fr.line(P, A.map((v, k) => S[k] === 0 ? v : NaN), { colour: col, width: 1.5, dash: [5, 4] });
    if (a.sweep_up_A) {
      const up = [], down = [];
      for (let k = 0; k < np; k++) { up.push(a.sweep_up_A.values[k * per + fam]); down.push(a.sweep_down_A.values[k * per + fam]); }
      fr.points(P, up, { colour: col, radius: 2.5, shape: "square" }); fr.points(P, down, { colour: "#000", radius: 1.5 });
    }
  }
  fr.axes(axisLabel(p, m.coords[p]), axisLabel("A", m.variables.A));
}

async function drawContinuation(id, m, parent) {
  const p = m.attrs.parameter;
  const a = await loadAll(id, m, [p, "amplitude", "stable", "bifurcation_value", "bifurcation_amplitude", "bifurcation_kind"]);
  const f = figure(parent, "continuation: branches (solid stable, dashed unstable), bifurcation points marked", 820, 420, "fig-main");
  const fr = new Frame(f.canvas, extent(a[p].values), extent(a.amplitude.values));
  fr.clear();
  const P = rows(a[p]), A = rows(a.amplitude), S = rows(a.stable);
  P.forEach((xs, b) => {
    fr.line(xs, A[b].map((v, k) => S[b][k] === 1 ? v : NaN), { colour: categorical(b), width: 2 });
    fr.line(xs, A[b].map((v, k) => S[b][k] === 0 ? v : NaN), { colour: categorical(b), width: 1.5, dash: [5, 4] });
  });
  const kinds = m.variables.bifurcation_kind.attrs;
  const bk = a.bifurcation_kind.values;
  fr.points(a.bifurcation_value.values, a.bifurcation_amplitude.values, { radius: 5, stroke: "#000", colourOf: k => categorical(kinds.flag_values.indexOf(bk[k]) + 3) });
  fr.axes(axisLabel(p, m.variables[p]), axisLabel("amplitude", m.variables.amplitude));
  f.box.append(legend(kinds.flag_values.map((v, k) => [categorical(k + 3), kinds.flag_meanings.split(" ")[k].replace("_", " ")]), "bifurcations"));
}

async function drawCurves(id, m, parent) {
  const [p, q] = [m.attrs.parameter, m.attrs.second_parameter];
  const a = await loadAll(id, m, [p, q]);
  const f = figure(parent, `curves of ${m.attrs.bifurcation_kind || "bifurcation"} points`, 820, 420, "fig-main");
  const fr = new Frame(f.canvas, extent(a[p].values), extent(a[q].values));
  fr.clear();
  rows(a[p]).forEach((xs, c) => fr.line(xs, rows(a[q])[c], { colour: categorical(c), width: 2 }));
  fr.axes(axisLabel(p, m.variables[p]), axisLabel(q, m.variables[q]));
}

async function drawAttractors(id, m, parent) {
  const p = m.attrs.parameter || axisOf(m);
  const a = await loadAll(id, m, [p, "attractor_fraction", "attractor_fraction_stderr", "escaped_fraction", "escaped_fraction_stderr"]);
  const P = a[p].values, n = P.length;
  const f = figure(parent, "attractors along the parameter: share of the initial conditions per attractor (bars: SE)", 820, 420, "fig-main");
  const fr = new Frame(f.canvas, extent(P), [0, 1]);
  fr.clear();
  const entries = [];
  if (a.attractor_fraction) {
    const nid = a.attractor_fraction.values.length / n;
    for (let k = 0; k < nid; k++) {
      const fs = [], es = [];
      for (let i = 0; i < n; i++) { fs.push(a.attractor_fraction.values[i * nid + k]); es.push(a.attractor_fraction_stderr.values[i * nid + k]); }
      if (!fs.some(v => v > 0)) continue;
      fr.line(P, fs, { colour: categorical(k), width: 1.5 }); fr.errorBars(P, fs, es, categorical(k)); fr.points(P, fs, { colour: categorical(k), radius: 2.5 });
      entries.push([categorical(k), `A${k}`]);
    }
  }
  if (a.escaped_fraction) { fr.line(P, a.escaped_fraction.values, { colour: ESCAPED_COLOUR, width: 1.5, dash: [4, 3] }); entries.push([ESCAPED_COLOUR, "escaped"]); }
  fr.axes(axisLabel(p, m.coords[p]), "share of initial conditions");
  f.box.append(legend(entries, "attractor ids"));
}
