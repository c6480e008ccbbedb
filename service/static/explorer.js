// The explorer on a job's page: the job's figure drawn from its data (service/routes/data.py),
// and for a 2-D map the pointer's way in: hover reads a point's values, a click computes its
// orbit and offers its continuation and the attractors along an axis, a drag submits a job on
// the window. Its view (job, layer, point, overlays) lives in the page's URL, so a copied link
// opens the same view.
"use strict";

const ex = { id: null, manifest: null, arrays: {}, view: null, grid: null, shownLevel: undefined, busy: null };

// ------------------------------------------------------------------ the view in the URL

// The view's query after "#/jobs/ID?": layer, point (i,j), overlay (ids, comma separated).
function viewQuery() {
  const q = location.hash.split("?")[1] || "";
  return new URLSearchParams(q);
}

function setViewQuery(changes) {
  const q = viewQuery();
  for (const [k, v] of Object.entries(changes)) { if (v === null || v === undefined || v === "") q.delete(k); else q.set(k, v); }
  const base = location.hash.split("?")[0];
  const text = q.toString();
  history.replaceState(null, "", base + (text ? "?" + text : ""));
}

// ------------------------------------------------------------------ reading the data

function isFill(entry, v) {
  const fill = entry.fill_value;
  return Number.isNaN(v) || (fill !== null && fill !== undefined && v === fill);
}

// The flag meaning of a value of a variable with CF flags, or null.
function flagMeaning(entry, v) {
  const a = entry.attrs || {};
  if (!a.flag_values || !a.flag_meanings) return null;
  const k = a.flag_values.indexOf(v);
  return k < 0 ? null : a.flag_meanings.split(" ")[k];
}

// The dimensions of the job's grid of points: those of its `regime` (or first) variable over them.
function gridDims(m) {
  for (const name of ["regime", "lle", "A", "t"]) if (m.variables[name]) return m.variables[name].dims;
  const first = Object.values(m.variables)[0];
  return first ? first.dims : [];
}

async function loadArrays(names, level) {
  const out = {};
  await Promise.all(names.map(async n => { out[n] = await fetchArray(ex.id, n, level); }));
  return out;
}

// A model field's value at the map's point (i, j): its coordinate there, else the job's fixed value.
function fieldAt(name, i, j) {
  const g = ex.grid;
  const k = g.dims.indexOf(name);
  if (k === 0) return g.xs[i];
  if (k === 1) return g.ys[j];
  const v = ex.manifest.attrs[name];
  return typeof v === "number" ? v : null;
}

function modelFields() {
  const m = state.model;
  return m ? m.parameters.concat(m.initial_conditions).map(p => p.name) : [];
}

// Every model parameter and initial condition at (i, j), as a job's params (x0, v0 included).
function paramsAt(i, j, without) {
  const out = {};
  for (const n of modelFields()) { if (n === without) continue; const v = fieldAt(n, i, j); if (v !== null) out[n] = v; }
  return out;
}

// ------------------------------------------------------------------ layers of a 2-D map

// The catalogue of a basin's attractors: id → {name, colour, fraction, stderr}.
function catalogue() {
  const a = ex.arrays, m = ex.manifest;
  if (!a.attractor_kind) return null;
  const out = {};
  const kindEntry = m.variables.attractor_kind;
  for (let k = 0; k < a.attractor_kind.values.length; k++) {
    const kind = a.attractor_kind.values[k];
    if (isFill(kindEntry, kind)) continue;
    const period = a.attractor_period ? a.attractor_period.values[k] : 0;
    const words = kind === 1 ? `period ${period}` : (flagMeaning(kindEntry, kind) || `kind ${kind}`).replace("_", " ");
    out[k] = { name: `A${k}: ${words}`, colour: categorical(k),
      fraction: a.attractor_fraction ? a.attractor_fraction.values[k] : NaN,
      stderr: a.attractor_fraction_stderr ? a.attractor_fraction_stderr.values[k] : NaN };
  }
  return out;
}

function pct(f, se) {
  if (!Number.isFinite(f)) return "";
  const d = f > 0 && f < 1e-3 ? 2 : 1;  // a handful of points reads as such, never "0.0 %"
  return ` (${(100 * f).toFixed(d)} ± ${(100 * se).toFixed(d)} %)`;
}

// The layers a map offers, by the variables it has: name → {label, kind: "continuous"|"classes"}.
function mapLayers() {
  const m = ex.manifest, dims = ex.grid.dims.join(",");
  const out = {};
  if (m.variables.attractor && m.variables.attractor.dims.join(",") === dims) out.attractor = { label: "attractor (basins)", kind: "classes" };
  if (m.variables.regime) out.regime = { label: "regime and period", kind: "classes" };
  for (const [n, v] of Object.entries(m.variables)) {
    if (v.dims.join(",") !== dims || n in out || v.attrs.flag_values || !v.dtype.startsWith("float")) continue;
    out[n] = { label: v.attrs.long_name ? `${n}: ${v.attrs.long_name}` : n, kind: "continuous" };
  }
  for (const [n, v] of Object.entries(m.variables)) if (v.dims.join(",") === dims && v.attrs.flag_values && !(n in out)) out[n] = { label: `${n} (flags)`, kind: "classes" };
  return out;
}

function flat(i, j) { return i * ex.grid.ys.length + j; }

// Colour function and legend of layer `name`.
function layerStyle(name) {
  const m = ex.manifest, entry = m.variables[name], arr = ex.arrays[name];
  const legendBox = $("#map-legend");
  legendBox.replaceChildren();
  if (name === "attractor") {
    const cat = catalogue() || {};
    const counts = {};
    for (const v of arr.values) counts[v] = (counts[v] || 0) + 1;
    const n = arr.values.length;
    const entries = Object.entries(cat).map(([k, c]) => [c.colour, c.name + pct(c.fraction, c.stderr), { "data-attractor": k }]);
    const esc = counts[-1] || 0, uns = counts[-2] || 0;
    entries.push([ESCAPED_COLOUR, `escaped (${esc} of ${n} points)`], [UNSETTLED_COLOUR, `unsettled (${uns} of ${n} points)`]);
    legendBox.append(legend(entries, "attractors (share ± SE of the grid's points)"));
    return (i, j) => {
      const v = arr.values[flat(i, j)];
      if (isFill(entry, v)) return null;
      if (v === -1) return hexRgb(ESCAPED_COLOUR);
      if (v === -2) return hexRgb(UNSETTLED_COLOUR);
      return hexRgb(categorical(v));
    };
  }
  if (name === "regime") {
    const period = ex.arrays.period, pe = m.variables.period;
    const keyOf = k => { const r = arr.values[k]; if (isFill(entry, r)) return null;
      return r === 1 && period && !isFill(pe, period.values[k]) ? `p${period.values[k]}` : `r${r}`; };
    const counts = new Map();
    for (let k = 0; k < arr.values.length; k++) { const key = keyOf(k); if (key) counts.set(key, (counts.get(key) || 0) + 1); }
    const periods = [...counts.keys()].filter(k => k[0] === "p").map(k => Number(k.slice(1))).sort((a, b) => a - b);
    const colour = key => key[0] === "p" ? (periods.length > 1 ? categorical(periods.indexOf(Number(key.slice(1)))) : REGIME_COLOURS[1])
      : REGIME_COLOURS[Number(key.slice(1))] || "#000";
    const total = arr.values.length;
    const entries = [...counts.entries()].sort().map(([key, c]) => [colour(key),
      `${key[0] === "p" ? `periodic, period ${key.slice(1)}` : (flagMeaning(entry, Number(key.slice(1))) || key).replace("_", " ")} (${c} of ${total} points)`]);
    legendBox.append(legend(entries, "regime"));
    return (i, j) => { const key = keyOf(flat(i, j)); return key ? hexRgb(colour(key)) : null; };
  }
  if (entry.attrs.flag_values) {
    const meanings = entry.attrs.flag_meanings.split(" ");
    legendBox.append(legend(entry.attrs.flag_values.map((v, k) => [categorical(k), `${v}: ${meanings[k]}`]), name));
    return (i, j) => { const v = arr.values[flat(i, j)]; const k = entry.attrs.flag_values.indexOf(v); return k < 0 ? null : hexRgb(categorical(k)); };
  }
  const [lo, hi] = extent(arr.values);
  colourBar(legendBox, lo, hi, axisLabel(name, entry));
  return (i, j) => viridis((arr.values[flat(i, j)] - lo) / (hi - lo));
}

// Marks over the cells: sensitive points (a basin's twins disagreed), inferred points (a refined map).
function markLayers() {
  const out = [];
  const a = ex.arrays;
  if (a.sensitive) out.push({ name: "sensitive", label: "sensitive points (twin reached another outcome)", test: k => a.sensitive.values[k] === 1, colour: "#000" });
  if (a.computed) out.push({ name: "inferred", label: "inferred points (refined map: from a uniform cell)", test: k => a.computed.values[k] === 0, colour: "#fff" });
  return out;
}

// ------------------------------------------------------------------ hover readout

function row(name, value, text, extra) {
  return el("tr", { "data-name": name, "data-value": value, ...(extra || {}) }, el("th", { text: name }), el("td", { text }));
}

// Whether point k of the map is computed or inferred (a running map's other points read as their
// fill value): its regime, an integer variable, is then not the reserved fill value.
function pointKnown(k) {
  const r = ex.arrays.regime;
  return !!r && !isFill(ex.manifest.variables.regime, r.values[k]);
}

// Every value of the dataset at (i, j): the point's fields, then each variable over the grid.
function readout(i, j) {
  const m = ex.manifest, k = flat(i, j);
  const rows = [];
  for (const n of modelFields()) {
    const v = fieldAt(n, i, j);
    if (v === null) continue;
    const scanned = ex.grid.dims.includes(n);
    rows.push(row(n, String(v), `${v}${scanned ? "" : " (fixed)"}`, { class: scanned ? "scanned" : "fixed" }));
  }
  const cat = catalogue();
  for (const [n, entry] of Object.entries(m.variables)) {
    if (entry.dims.join(",") !== ex.grid.dims.join(",") || !ex.arrays[n]) continue;
    const v = ex.arrays[n].values[k];
    if (Number.isNaN(v)) {
      // a NaN escape time at a computed point is a finding (the orbit stayed bounded), not a gap
      if (n === "escape_time" && pointKnown(k)) rows.push(row(n, "NaN", "none (bounded: the orbit did not escape)", { "data-bounded": "true" }));
      else rows.push(row(n, "NaN", `NaN (${entry.attrs.long_name || "missing"})`, { "data-missing": "true" }));
      continue;
    }
    if (isFill(entry, v)) { rows.push(row(n, "missing", "missing (not computed yet)", { "data-missing": "true" })); continue; }
    let text = String(v);
    const meaning = flagMeaning(entry, v);
    if (meaning) text = `${meaning} (${v})`;
    if (n === "regime" && v === 1 && ex.arrays.period) text += `, period ${ex.arrays.period.values[k]}`;
    if (n === "lle" && ex.arrays.lle_stderr) text += ` ± ${ex.arrays.lle_stderr.values[k]} (SE)`;
    if (n === "attractor") text = v === -1 ? "escaped (-1)" : v === -2 ? "unsettled (-2)" : `${(cat && cat[v] && cat[v].name) || "A" + v} (${v})`;
    if (n === "escape_time" && Number.isFinite(v)) {
      const omega = fieldAt("Omega", i, j);
      if (omega) text += ` (${fmt(v * omega / (2 * Math.PI))} forcing periods)`;
    }
    rows.push(row(n, String(v), text));
  }
  $("#readout tbody").replaceChildren(...rows);
  $("#readout").dataset.index = `${i},${j}`;
}

// ------------------------------------------------------------------ the 2-D map

async function drawMap(info) {
  const m = ex.manifest, dims = gridDims(m);
  const xs = m.coords[dims[0]].values, ys = m.coords[dims[1]].values;
  ex.grid = { dims, xs, ys };
  const names = Object.entries(m.variables).filter(([, v]) => v.dims.join(",") === dims.join(",") && !v.dtype.startsWith("|"))
    .map(([n]) => n).concat(["attractor_kind", "attractor_period", "attractor_fraction", "attractor_fraction_stderr"].filter(n => m.variables[n]));
  ex.arrays = await loadArrays(names, m.level);
  const box = $("#explorer");
  const layers = mapLayers();
  const q = viewQuery();
  const chosen = q.get("layer") in layers ? q.get("layer") : Object.keys(layers)[0];
  const select = el("select", { id: "map-layer" }, ...Object.entries(layers).map(([n, l]) => el("option", { value: n, text: l.label, selected: n === chosen })));
  const marks = markLayers();
  const markBoxes = marks.map(mk => el("label", {}, el("input", { type: "checkbox", "data-mark": mk.name, checked: true }), ` ${mk.label}`));
  const canvas = el("canvas", { id: "map", width: 640, height: 520, "data-dims": dims.join(","), "data-nx": xs.length, "data-ny": ys.length });
  const note = m.level ? `level ${m.level} of ${m.levels} (the job is still running; the map sharpens as levels finish)` : "";
  box.replaceChildren(
    el("div", { class: "explorer-controls" }, el("label", {}, "colour by ", select), ...markBoxes, el("span", { id: "overlay-list" })),
    el("p", { class: "muted", id: "map-level", text: note, "data-level": m.level || "" }),
    el("div", { class: "map-row" }, canvas, el("div", { id: "map-legend" }),
      el("div", { class: "readout-box" }, el("h4", { text: "values at the pointer" }),
        el("table", { id: "readout" }, el("tbody"))),
    ),
    el("p", { class: "muted", text: "hover to read a point's values; click a point for its orbit; drag a rectangle for a new job on that window" }),
    el("div", { id: "point-panel" }));
  const view = new MapView(canvas, xs, ys, [axisLabel(dims[0], m.coords[dims[0]]), axisLabel(dims[1], m.coords[dims[1]])]);
  ex.view = view;
  const restyle = () => {
    view.colourOf = layerStyle(select.value);
    view.marks = marks.filter(mk => box.querySelector(`input[data-mark="${mk.name}"]`).checked).map(mk => f => {
      f.clip(c => { c.fillStyle = mk.colour;
        for (let i = 0; i < xs.length; i++) for (let j = 0; j < ys.length; j++) if (mk.test(flat(i, j))) {
          const p = view.cellCentre(i, j); c.fillRect(p.x - 1.5, p.y - 1.5, 3, 3); } });
    });
    view.draw();
  };
  select.addEventListener("change", () => { setViewQuery({ layer: select.value }); restyle(); });
  for (const b of markBoxes) b.addEventListener("change", restyle);
  restyle();
  view.handlers.hover = (i, j) => readout(i, j);
  view.handlers.click = (i, j) => openPoint(i, j);
  view.handlers.drag = (xr, yr) => zoomJob(xr, yr);
  for (const oid of (q.get("overlay") || "").split(",").filter(Boolean)) addOverlay(oid);
  const point = (q.get("point") || "").split(",").map(Number);
  if (point.length === 2 && point.every(Number.isInteger) && point[0] < xs.length && point[1] < ys.length) openPoint(point[0], point[1]);
  box.dataset.ready = "true";
}

// ------------------------------------------------------------------ a point: its orbit and jobs from it

function status(text, isError) {
  const p = $("#point-status");
  if (p) { p.textContent = text; p.classList.toggle("error", !!isError); }
}

// Run a job from the page: submit, wait (a sync answer is already done), return its statusInfo.
async function runJob(kind, inputs, what) {
  const { id } = await submitJob(kind, inputs);
  status(`${what}: job ${id} submitted`);
  const info = await waitJob(id, s => status(`${what}: job ${id} ${s.status} (${Math.round(s.progress || 0)} %)`));
  if (info.status !== "successful") throw new Error(`${what}: job ${id} ended ${info.status}: ${info.message || ""}`);
  return id;
}

// The map's options that a kind of job takes too (its process description's), as the map ran them.
function optionsFor(kind) {
  let mine = {};
  try { mine = JSON.parse(ex.manifest.attrs.options || "{}"); } catch (e) { mine = {}; }
  const desc = state.processes[kind];
  const props = (desc && desc.inputs && desc.inputs.options && desc.inputs.options.schema && desc.inputs.options.schema.properties) || {};
  const out = {};
  for (const n of Object.keys(props)) if (n in mine) out[n] = mine[n];
  return out;
}

// Periods of a clicked point's orbit: enough to see the attractor it reaches.
const ORBIT_PERIODS = 300, ORBIT_POINTS_PER_PERIOD = 32;

async function openPoint(i, j) {
  const view = ex.view, m = ex.manifest, dims = ex.grid.dims;
  view.point = [i, j]; view.draw();
  readout(i, j);
  setViewQuery({ point: `${i},${j}` });
  const params = paramsAt(i, j);
  const continuable = state.model ? state.model.parameters.map(p => p.name) : [];
  const along = dims.find(d => continuable.includes(d)) || "F";
  const panel = $("#point-panel");
  const paramSel = el("select", { id: "along" }, ...continuable.map(n => el("option", { value: n, text: n, selected: n === along })));
  const lo = el("input", { id: "along-lo", size: 8 }), hi = el("input", { id: "along-hi", size: 8 });
  const setRange = () => {
    const n = paramSel.value, k = dims.indexOf(n);
    const vals = k === 0 ? ex.grid.xs : k === 1 ? ex.grid.ys : null;
    const v = params[n];
    const r = vals ? [vals[0], vals[vals.length - 1]] : [v - Math.max(Math.abs(v) * 0.5, 0.5), v + Math.max(Math.abs(v) * 0.5, 0.5)];
    lo.value = r[0]; hi.value = r[1];
  };
  paramSel.addEventListener("change", setRange); setRange();
  panel.replaceChildren(
    el("h3", { text: `point (${dims[0]} = ${fmt(ex.grid.xs[i])}, ${dims[1]} = ${fmt(ex.grid.ys[j])})` }),
    el("p", {}, "along ", paramSel, " from ", lo, " to ", hi, " ",
      el("button", { type: "button", id: "follow", text: "follow this orbit", onclick: () => followOrbit(i, j, paramSel.value, [Number(lo.value), Number(hi.value)]) }), " ",
      el("button", { type: "button", id: "attractors-along", text: "attractors along this axis", onclick: () => attractorsAlong(i, j, paramSel.value, [Number(lo.value), Number(hi.value)]) })),
    el("p", { id: "point-status", class: "muted" }),
    el("div", { id: "orbit" }));
  const t0 = performance.now();
  try {
    const inputs = { params, options: { ...optionsFor("trajectory"), periods: ORBIT_PERIODS, points_per_period: ORBIT_POINTS_PER_PERIOD } };
    const id = await runJob("trajectory", inputs, "orbit");
    if (!view.point || view.point[0] !== i || view.point[1] !== j) return;  // another point was clicked meanwhile
    await drawOrbit(id, $("#orbit"), { attractorAt: flat(i, j) });
    $("#orbit").dataset.ms = String(Math.round(performance.now() - t0));
    status(`orbit: job ${id}, ${ORBIT_PERIODS} periods after the transient`);
  } catch (e) { status(e.message, true); }
}

// The continuation of the point's orbit in `parameter` over `range`, drawn over the map when done.
async function followOrbit(i, j, parameter, range) {
  const params = paramsAt(i, j, parameter);
  delete params.x0; delete params.v0;  // an orbit's state is its own; the initial condition only chose the attractor
  const inputs = { parameter, range, params, seeds: [{ from: "job", job: ex.id, point: flat(i, j) }] };
  try {
    const id = await runJob("continuation", inputs, "follow this orbit");
    $("#point-panel").dataset.continuation = id;
    await addOverlay(id);
    status(`follow this orbit: job ${id} done, drawn over the map (layer switch above)`);
  } catch (e) { status(e.message, true); }
}

// An attractors job along `parameter` through the point (initial conditions: the map's window where it is one over x0, v0).
async function attractorsAlong(i, j, parameter, range) {
  const params = paramsAt(i, j, parameter);
  delete params.x0; delete params.v0;
  const k = ex.grid.dims.indexOf(parameter);
  const num = k === 0 ? ex.grid.xs.length : k === 1 ? ex.grid.ys.length : 24;
  const options = {};
  if (ex.grid.dims.join(",") === "x0,v0") Object.assign(options, { x0_min: ex.grid.xs[0], x0_max: ex.grid.xs[ex.grid.xs.length - 1], v0_min: ex.grid.ys[0], v0_max: ex.grid.ys[ex.grid.ys.length - 1] });
  const inputs = { params, axes: { [parameter]: { start: range[0], stop: range[1], num } }, options };
  try {
    const { id } = await submitJob("attractors", inputs);
    $("#point-panel").dataset.attractors = id;
    status(`attractors along ${parameter}: job ${id} submitted; `);
    $("#point-status").append(el("a", { href: `#/jobs/${id}`, text: "open it" }));
  } catch (e) { status(e.message, true); }
}

// A new job of the map's kind on the dragged window, at the map's resolution.
async function zoomJob(xr, yr) {
  let request = {};
  try { request = JSON.parse(ex.manifest.attrs.request || "{}"); } catch (e) { request = {}; }
  const inputs = JSON.parse(JSON.stringify(request.inputs || {}));
  const [dx, dy] = ex.grid.dims;
  inputs.axes = { [dx]: { start: xr[0], stop: xr[1], num: ex.grid.xs.length }, [dy]: { start: yr[0], stop: yr[1], num: ex.grid.ys.length } };
  const panel = $("#point-panel");
  try {
    const { id } = await submitJob(ex.manifest.kind, inputs);
    panel.dataset.zoom = id;
    panel.replaceChildren(el("p", { id: "zoom-job" }, `zoom: a new ${ex.manifest.kind} job on ${dx} ∈ [${fmt(xr[0])}, ${fmt(xr[1])}], ${dy} ∈ [${fmt(yr[0])}, ${fmt(yr[1])}]: `,
      el("a", { href: `#/jobs/${id}`, text: id })));
  } catch (e) { panel.replaceChildren(el("p", { class: "error", text: e.message })); }
}

// ------------------------------------------------------------------ overlays

// Another job's branches (continuation) or curves (bifurcation_curve) over the map, switchable.
async function addOverlay(id) {
  if (ex.view.overlays.some(o => o.id === id)) return;
  const m = await fetchManifest(id);
  const lines = await overlayLines(id, m, ex.grid.dims);
  const o = { id, name: `${m.kind} ${id.slice(0, 8)}`, visible: true, draw: f => {
    for (const ln of lines) f.line(ln.xs, ln.ys, { colour: ln.stable ? "#fff" : "#ff4081", width: 2.5, dash: ln.stable ? [] : [5, 4] });
    for (const ln of lines) f.points(ln.bx || [], ln.by || [], { radius: 4, colour: "#ff4081", stroke: "#000" });
  } };
  ex.view.overlays.push(o);
  const ids = ex.view.overlays.map(v => v.id).join(",");
  setViewQuery({ overlay: ids });
  const box = el("label", { "data-overlay": id }, el("input", { type: "checkbox", checked: true, onchange: ev => { o.visible = ev.target.checked; ex.view.draw(); } }), ` ${o.name}`);
  $("#overlay-list").append(box);
  ex.view.draw();
}

// ------------------------------------------------------------------ the job page's figure

function resetExplorer(id) {
  ex.id = id; ex.manifest = null; ex.arrays = {}; ex.view = null; ex.grid = null; ex.shownLevel = undefined;
  const box = $("#explorer");
  if (box) { box.replaceChildren(); delete box.dataset.ready; delete box.dataset.kind; }
}

// Draw job `id`'s figure once per state it shows ("final", "level 2", ...): a 2-D map with its
// pointer tools, or the kind's 1-D figure.
async function showExplorer(id, shown) {
  if (ex.id !== id || ex.shownLevel === shown) return;
  ex.shownLevel = shown;
  const box = $("#explorer");
  try {
    const m = await fetchManifest(id);
    if (ex.id !== id) return;
    ex.manifest = m;
    const dims = gridDims(m);
    box.dataset.kind = m.kind;
    if (dims.length === 2 && dims.every(d => m.coords[d] && m.coords[d].values) && m.variables.regime) await drawMap();
    else { box.replaceChildren(); await drawKind1d(id, m, box); box.dataset.ready = "true"; }
  } catch (e) {
    box.replaceChildren(el("p", { class: "error", text: `the figure could not be drawn: ${e.message}` }));
  }
}
