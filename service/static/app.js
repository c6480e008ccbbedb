// rayduff web page: plain JavaScript over the public API, no build step.
"use strict";

const TERMINAL = ["successful", "failed", "dismissed"];
// Axes a form starts with when the process description names none (small, quick scans).
const FALLBACK_AXES = {
  bifurcation: [["F", 0, 30, 100]],
  lyapunov: [["F", 0, 30, 100]],
  basin: [["x0", -3, 3, 41], ["v0", -3, 3, 41]],
  amplitude: [["F", 0, 10, 100]],
  trajectory: [["F", "5,10,15"]],
};

const state = { model: null, processes: {}, kinds: [], jobTimer: null, listTimer: null, current: null };

function $(sel, root) { return (root || document).querySelector(sel); }
function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k === "text") e.textContent = v; else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children) if (c !== null && c !== undefined) e.append(c);
  return e;
}

// --- sign-in (issue 23) ---------------------------------------------------------------------
// A protected server is signed in to by its form (the form at /sign-in, POST /sign-in): the browser then
// holds an HttpOnly session cookie, sent with every request and <img>, that no script can read.
// The page keeps no token: token() is always empty, and a token an older page kept is removed.
try { localStorage.removeItem("rayduff-token"); } catch (e) { /* private mode */ }
function token() { return ""; }
function authHeaders() { return {}; }
// --- end sign-in ------------------------------------------------------------------------------

// Whether this server wants a token at all, asked once: a request without credentials is refused
// (401) by a protected server. The page cannot tell from its own requests, which may carry the
// sign-in cookie (HttpOnly, so invisible to scripts).
let protectedServer = null;
function isProtected() {
  if (token()) return Promise.resolve(true);
  if (protectedServer === null) {
    protectedServer = fetch("/", { method: "HEAD", credentials: "omit", cache: "no-store" })
      .then(r => r.status === 401, () => false);
  }
  return protectedServer;
}

async function api(method, path, body, retried) {
  const opts = { method, headers: { Accept: "application/json", ...authHeaders() } };
  if (body !== undefined) { opts.body = JSON.stringify(body); opts.headers["Content-Type"] = "application/json"; }
  const r = await fetch(path, opts);
  if (r.status === 401 && !retried) location.assign("/sign-in");  // sign-in (issue 23): no session (or it expired)
  let data = null;
  const text = await r.text();
  try { data = text ? JSON.parse(text) : null; } catch (e) { data = { detail: text }; }
  if (!r.ok) {
    const p = data || {};
    const detail = typeof p.detail === "string" ? p.detail : JSON.stringify(p.detail ?? p);
    const err = new Error(`${p.status || r.status} ${p.title || r.statusText}: ${detail}`);
    err.problem = p; err.status = r.status; throw err;
  }
  return { data, response: r };
}

// ------------------------------------------------------------------ process descriptions

// A {name: {default, description, ...}} map from whatever shape an input is described in.
function fieldsOf(x) {
  if (!x || typeof x !== "object") return {};
  if (x.schema) return fieldsOf(x.schema);
  if (x.properties && typeof x.properties === "object") return x.properties;
  const vals = Object.values(x);
  if (vals.length && vals.every(v => v && typeof v === "object" && ("default" in v || "type" in v || "description" in v))) return x;
  return {};
}

function inputsOf(desc, key) {
  const inputs = (desc && desc.inputs) || {};
  return inputs[key] || (desc && desc[key]) || null;
}

function axisDefaults(kind, desc) {
  const ax = inputsOf(desc, "axes");
  let d = ax && (ax.default || (ax.schema && ax.schema.default));
  if (!d && desc) d = (desc.axes && desc.axes.default) || desc.default_axes;
  if (d && typeof d === "object" && Object.keys(d).length) {
    return Object.entries(d).map(([name, s]) => s.values ? [name, s.values.join(",")] : [name, s.start, s.stop, s.num]);
  }
  return FALLBACK_AXES[kind] || [["F", 0, 30, 100]];
}

function axisLimits(kind, desc) {
  const ax = inputsOf(desc, "axes");
  const s = (ax && (ax.schema || ax)) || {};
  const lo = s.minProperties ?? s.min_axes ?? ax?.minOccurs ?? (kind === "basin" || kind === "trajectory" ? 1 : 1);
  const hi = s.maxProperties ?? s.max_axes ?? ax?.maxOccurs ?? 2;
  return [lo, typeof hi === "number" ? hi : 2];
}

function parameterNames() {
  const m = state.model;
  if (!m) return ["eps", "mu", "beta", "k1", "k2", "gamma", "alpha", "lambda", "F", "Omega", "x0", "v0"];
  return m.parameters.concat(m.initial_conditions).map(p => p.name);
}

function paramInfo(name) {
  const m = state.model;
  if (!m) return null;
  return m.parameters.concat(m.initial_conditions).find(p => p.name === name) || null;
}

// ------------------------------------------------------------------ forms

function axisRow(kind, i, spec, allowed) {
  const names = allowed && allowed.length ? allowed : parameterNames();
  const sel = el("select", { name: `axis${i}.name`, id: `${kind}-axis${i}-name` },
    el("option", { value: "", text: "(none)" }),
    ...names.map(n => el("option", { value: n, text: n, selected: spec && spec[0] === n })));
  const isValues = spec && spec.length === 2;
  const row = el("div", { class: "axisrow" },
    el("label", {}, `axis ${i + 1}`, sel),
    el("label", {}, "start", el("input", { name: `axis${i}.start`, id: `${kind}-axis${i}-start`, value: spec && !isValues ? spec[1] : "" })),
    el("label", {}, "stop", el("input", { name: `axis${i}.stop`, id: `${kind}-axis${i}-stop`, value: spec && !isValues ? spec[2] : "" })),
    el("label", {}, "num", el("input", { name: `axis${i}.num`, id: `${kind}-axis${i}-num`, value: spec && !isValues ? spec[3] : "" })),
    el("label", {}, "or values (comma separated)", el("input", { name: `axis${i}.values`, id: `${kind}-axis${i}-values`, style: "width:14em", value: isValues ? spec[1] : "" })));
  return row;
}

function inputFor(prefix, kind, name, spec) {
  const id = `${kind}-${prefix}-${name}`;
  const title = spec.description || (paramInfo(name) || {}).description || "";
  let input;
  const choices = spec.choices || spec.enum;
  if (choices) {
    input = el("select", { name: `${prefix}.${name}`, id }, ...choices.map(c => el("option", { value: c, text: c, selected: c === spec.default })));
  } else if (spec.type === "boolean") {
    input = el("select", { name: `${prefix}.${name}`, id },
      el("option", { value: "true", text: "true", selected: spec.default === true }),
      el("option", { value: "false", text: "false", selected: spec.default === false }));
  } else {
    input = el("input", { name: `${prefix}.${name}`, id, value: spec.default ?? "", "data-type": spec.type || "number" });
  }
  const bounds = [];
  if (spec.minimum !== undefined) bounds.push((spec.exclusive_minimum || spec.exclusiveMinimum ? "> " : "≥ ") + spec.minimum);
  if (spec.maximum !== undefined) bounds.push("≤ " + spec.maximum);
  return el("label", { title }, `${name}${bounds.length ? " (" + bounds.join(", ") + ")" : ""}`, input);
}

function buildForm(kind, desc) {
  const params = fieldsOf(inputsOf(desc, "params"));
  // options: the kind's own list ({name: {type, default, description, bounds, choices}}), else the schema's
  let options = desc && desc.options && !desc.options.schema ? fieldsOf(desc.options) : {};
  if (!Object.keys(options).length) options = fieldsOf(inputsOf(desc, "options"));
  // parameters: the description's, else the model's (the one source of truth)
  let paramSpecs = params;
  if (!Object.keys(paramSpecs).length && state.model) {
    paramSpecs = {};
    for (const p of state.model.parameters.concat(state.model.initial_conditions))
      paramSpecs[p.name] = { default: p.default, description: p.description, type: "number" };
  }
  const axes = axisDefaults(kind, desc);
  let [, maxAxes] = axisLimits(kind, desc);
  if (desc && desc.axes && typeof desc.axes.max === "number") maxAxes = desc.axes.max;
  const form = el("form", { class: "kind", id: `form-${kind}`, "data-kind": kind, hidden: true });
  form.append(el("p", { class: "muted", text: (desc && (desc.description || desc.title)) || kind }));
  const axFs = el("fieldset", {}, el("legend", { text: "axes (scanned parameters)" }));
  const allowed = (desc && desc.axes && desc.axes.allowed) || null;
  for (let i = 0; i < Math.max(maxAxes, axes.length); i++) axFs.append(axisRow(kind, i, axes[i], allowed));
  form.append(axFs);
  const pFs = el("fieldset", {}, el("legend", { text: "fixed parameters (a scanned one ignores its value here)" }),
    el("div", { class: "grid" }, ...Object.entries(paramSpecs).map(([n, s]) => inputFor("param", kind, n, s))));
  form.append(pFs);
  if (Object.keys(options).length) {
    form.append(el("details", {}, el("summary", { text: "numerical options" }),
      el("div", { class: "grid" }, ...Object.entries(options).map(([n, s]) => inputFor("option", kind, n, s)))));
  }
  form.append(el("p", {}, el("button", { type: "submit", id: `submit-${kind}`, text: `submit ${kind}` })));
  form.addEventListener("submit", ev => { ev.preventDefault(); submitForm(form, kind, paramSpecs, options); });
  return form;
}

function num(v) { const s = String(v).trim(); if (s.includes("/")) { const [a, b] = s.split("/"); return Number(a) / Number(b); } return Number(s); }

function readForm(form, paramSpecs, optionSpecs) {
  const fd = new FormData(form);
  const axes = {};
  for (let i = 0; fd.has(`axis${i}.name`); i++) {
    const name = fd.get(`axis${i}.name`);
    if (!name) continue;
    const values = String(fd.get(`axis${i}.values`) || "").trim();
    if (values) axes[name] = { values: values.split(",").filter(s => s.trim()).map(num) };
    else axes[name] = { start: num(fd.get(`axis${i}.start`)), stop: num(fd.get(`axis${i}.stop`)), num: parseInt(fd.get(`axis${i}.num`), 10) };
  }
  const params = {};
  for (const [n, s] of Object.entries(paramSpecs)) {
    if (n in axes) continue;
    const raw = String(fd.get(`param.${n}`) ?? "").trim();
    if (raw === "" || num(raw) === s.default) continue;   // defaults are left to the server
    params[n] = num(raw);
  }
  const options = {};
  for (const [n, s] of Object.entries(optionSpecs)) {
    const raw = String(fd.get(`option.${n}`) ?? "").trim();
    if (raw === "") continue;
    let v = raw;
    if (s.type === "integer") v = parseInt(raw, 10);
    else if (s.type === "number") v = num(raw);
    else if (s.type === "boolean") v = raw === "true";
    if (v === s.default) continue;
    options[n] = v;
  }
  return { params, axes, options };
}

async function submitForm(form, kind, paramSpecs, optionSpecs) {
  const box = $("#submit-error");
  box.hidden = true;
  const inputs = readForm(form, paramSpecs, optionSpecs);
  try {
    const { data, response } = await api("POST", `/processes/${kind}/execution`, { inputs });
    const id = (data && data.jobID) || (response.headers.get("Location") || "").split("/").pop();
    location.hash = `#/jobs/${id}`;
  } catch (e) {
    box.textContent = e.message;
    box.hidden = false;
  }
}

function showKind(kind) {
  for (const f of document.querySelectorAll("form.kind")) f.hidden = f.dataset.kind !== kind;
  for (const b of document.querySelectorAll("#kind-tabs button")) b.classList.toggle("active", b.dataset.kind === kind);
}

async function loadForms() {
  try { state.model = (await api("GET", "/model")).data; $("#equation").textContent = state.model.equation; } catch (e) { /* labels only */ }
  const { data } = await api("GET", "/processes");
  const list = Array.isArray(data) ? data : (data.processes || []);
  state.kinds = list.map(p => p.id || p.processID || p.name);
  const tabs = $("#kind-tabs"), forms = $("#forms");
  for (const kind of state.kinds) {
    let desc = null;
    try { desc = (await api("GET", `/processes/${kind}`)).data; } catch (e) { desc = null; }
    state.processes[kind] = desc;
    tabs.append(el("button", { type: "button", "data-kind": kind, id: `tab-${kind}`, text: kind, onclick: () => showKind(kind) }));
    forms.append(buildForm(kind, desc));
  }
  if (state.kinds.length) showKind(state.kinds[0]);
  document.body.dataset.ready = "true";
}

// ------------------------------------------------------------------ job list

function fmtTime(s) { if (!s) return ""; const d = new Date(s); return isNaN(d) ? s : d.toLocaleString(); }

async function refreshJobs() {
  try {
    const { data } = await api("GET", "/jobs?limit=50");
    const jobs = Array.isArray(data) ? data : (data.jobs || []);
    const tbody = $("#jobs tbody");
    tbody.replaceChildren(...jobs.map(j => el("tr", { "data-job": j.jobID, class: `status-${j.status}` },
      el("td", {}, el("a", { href: `#/jobs/${j.jobID}` }, el("code", { text: String(j.jobID).slice(0, 12) }))),
      el("td", { text: j.processID || "" }),
      el("td", { class: `status status-${j.status}`, text: j.status }),
      el("td", {}, el("progress", { max: 100, value: j.progress ?? 0 }), ` ${Math.round(j.progress ?? 0)}%`),
      el("td", { text: fmtTime(j.created) }),
      el("td", { text: j.message || "" }),
      el("td", {}, TERMINAL.includes(j.status) ? "" : el("button", { type: "button", text: "cancel", onclick: () => cancel(j.jobID) })))));
    $("#jobs-empty").hidden = jobs.length > 0;
  } catch (e) { /* the server may be restarting; try again */ }
}

async function cancel(id) {
  try { await api("DELETE", `/jobs/${id}`); } catch (e) { alert(e.message); }
  refreshJobs();
  if (state.current === id) refreshJob(id);
}

// ------------------------------------------------------------------ job page

function linkItems(doc) {
  const out = [];
  if (!doc) return out;
  for (const l of doc.links || []) if (l && l.href) out.push(l);
  for (const [k, v] of Object.entries(doc)) if (k !== "links" && v && typeof v === "object" && v.href) out.push({ rel: k, ...v });
  return out;
}

function renderLinks(info, results) {
  const seen = new Set();
  const items = [];
  for (const l of linkItems(info).concat(linkItems(results))) {
    const href = new URL(l.href, location.href).href;
    if (seen.has(href)) continue;
    seen.add(href);
    items.push(el("li", {}, el("a", { href, text: l.title || l.rel || href }), ` `, el("span", { class: "muted", text: [l.rel, l.type].filter(Boolean).join(" · ") })));
  }
  $("#job-links").replaceChildren(...items);
}

async function refreshJob(id) {
  let info;
  try { info = (await api("GET", `/jobs/${id}`)).data; }
  catch (e) { $("#job-status").textContent = "unknown"; $("#job-message").textContent = e.message; return true; }
  if (state.current !== id) return true;
  $("#job-kind").textContent = info.processID || "";
  const st = $("#job-status");
  st.textContent = info.status; st.dataset.status = info.status; st.className = `status-${info.status}`;
  const pct = info.status === "successful" ? 100 : (info.progress ?? 0);
  $("#job-progress").value = pct;
  $("#job-progress-text").textContent = `${Math.round(pct)}%`;
  $("#job-message").textContent = info.message || "";
  $("#job-cancel").hidden = TERMINAL.includes(info.status);
  if (info.request || info.inputs) $("#job-request").textContent = JSON.stringify(info.request || info.inputs, null, 2);
  const done = TERMINAL.includes(info.status);
  let results = null;
  // a refined map comes in levels: while it runs, the plot of its last level done (it sharpens)
  const levels = info.levels || 0, level = info.level || 0;
  const lvl = $("#job-level");
  lvl.hidden = !levels;
  if (levels) lvl.textContent = info.status === "successful" ? `refined map: all ${levels} levels done`
    : `refined map: level ${level} of ${levels} done` + (level ? " (the plot shows it; it sharpens as levels complete)" : "");
  if (info.status === "successful") {
    try { results = (await api("GET", `/jobs/${id}/results`)).data; } catch (e) { results = null; }
    showPlot(id, "final");
  } else if (info.status === "running" && levels && level) {
    showPlot(id, `level ${level}`, `?level=${level}`);
  }
  renderLinks(info, results);
  return done;
}

// The job's plot, fetched again only when what it shows changes (`shown`: "final", "level 2", ...).
function showPlot(id, shown, query) {
  const img = $("#job-plot");
  if (img.dataset.shown === shown) return;
  img.dataset.shown = shown;
  const url = `/jobs/${id}/plot.png${query || ""}`;  // a level's own URL: never the cached plot of another
  if (token()) {  // an <img> cannot send the header: fetch the PNG and show it as a blob
    if (!img.getAttribute("src")) img.src = "data:,";
    fetch(url, { headers: authHeaders() }).then(r => r.blob()).then(b => { img.src = URL.createObjectURL(b); });
  } else img.src = url;
  $("#job-plot-box").hidden = false;
}

// Python that opens a job's store with xarray over HTTP; a protected server's store wants the
// bearer token too, sent by fsspec as a header (the token itself is not written into the page).
function zarrSnippet(store, needsToken) {
  if (!needsToken) return `import xarray as xr\n\nds = xr.open_zarr("${store}")\nprint(ds)`;
  return "import os\n\nimport xarray as xr\n\n"
    + "# the server's bearer token, e.g. from the environment\n"
    + 'headers = {"Authorization": "Bearer " + os.environ["RAYDUFF_TOKEN"]}\n'
    + `ds = xr.open_zarr("${store}", storage_options={"headers": headers})\nprint(ds)`;
}

function showJob(id) {
  state.current = id;
  $("#home-view").hidden = true; $("#job-view").hidden = false;
  $("#job-id").textContent = id;
  $("#job-plot").removeAttribute("src");
  delete $("#job-plot").dataset.shown;
  $("#job-level").hidden = true;
  $("#job-plot-box").hidden = true;
  $("#job-links").replaceChildren();
  $("#job-request").textContent = "";
  const store = new URL(`/jobs/${id}/zarr`, location.href).href;
  $("#job-snippet").textContent = zarrSnippet(store, false);
  isProtected().then(p => { if (p && state.current === id) $("#job-snippet").textContent = zarrSnippet(store, true); });
  $("#job-cancel").onclick = () => cancel(id);
  clearTimeout(state.jobTimer);
  const tick = async () => {
    const done = await refreshJob(id);
    if (!done && state.current === id) state.jobTimer = setTimeout(tick, 500);
  };
  tick();
}

function showHome() {
  state.current = null;
  clearTimeout(state.jobTimer);
  $("#home-view").hidden = false; $("#job-view").hidden = true;
  refreshJobs();
}

function route() {
  const m = location.hash.match(/^#\/jobs\/([^/?#]+)/);
  if (m) showJob(decodeURIComponent(m[1])); else showHome();
}

async function health() {
  try { const { data } = await api("GET", "/health"); $("#health").textContent = `server ${data.status || "ok"}`; }
  catch (e) { $("#health").textContent = "server unreachable"; }
}

window.addEventListener("hashchange", route);
window.addEventListener("DOMContentLoaded", () => {
  route();
  loadForms().catch(e => { const b = $("#submit-error"); b.textContent = "could not load the scan kinds: " + e.message; b.hidden = false; });
  health();
  state.listTimer = setInterval(() => { if (!state.current) refreshJobs(); }, 1000);
});
