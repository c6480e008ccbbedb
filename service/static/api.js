// The page's access to the public API: DOM helpers, the bearer token, JSON requests, a job's
// data (the manifest and its arrays, service/routes/data.py) and waiting on a job.
"use strict";

const TERMINAL = ["successful", "failed", "dismissed"];

// The service's root as this page was served from it: behind a reverse proxy under a prefix
// (RAYDUFF_ROOT_PATH) "/rayduff", else "". Read off this script's own URL (ROOT/ui/api.js), so that
// every API path ("/jobs", ...) is the service's, whatever the prefix: at(path).
const ROOT = new URL("..", document.currentScript.src).pathname.replace(/\/+$/, "");
function at(path) { return path.startsWith("/") ? ROOT + path : path; }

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

// Whether this server wants a token at all, asked once: /health (open to everyone) says so. The
// page cannot tell from its own requests, which carry the sign-in cookie (HttpOnly, so invisible to
// scripts); a request without it would be refused (401), an error in the console on every load.
let protectedServer = null;
function isProtected() {
  if (token()) return Promise.resolve(true);
  if (protectedServer === null) {
    // a degraded server (503) still says it in its body
    protectedServer = fetch(at("/health"), { headers: { Accept: "application/json" }, cache: "no-store" })
      .then(r => r.json()).then(h => h.sign_in === true, () => false);
  }
  return protectedServer;
}

async function api(method, path, body, retried) {
  const opts = { method, headers: { Accept: "application/json", ...authHeaders() } };
  if (body !== undefined) { opts.body = JSON.stringify(body); opts.headers["Content-Type"] = "application/json"; }
  const r = await fetch(at(path), opts);
  if (r.status === 401 && !retried) location.assign(at("/sign-in"));  // sign-in (issue 23): no session (or it expired)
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

// A job's data manifest (dims, coords with values, variables, attrs); `level`: a refined map's
// level to read every array of (the manifest's own, so that all arrays share one lattice).
async function fetchManifest(id, level) {
  return (await api("GET", `/jobs/${id}/data` + (level ? `?level=${level}` : ""))).data;
}

const DTYPES = {
  float64: Float64Array, float32: Float32Array, int8: Int8Array, int16: Int16Array, int32: Int32Array,
  uint8: Uint8Array, uint16: Uint16Array, uint32: Uint32Array, int64: BigInt64Array, uint64: BigUint64Array,
  bool: Uint8Array,
};

// One array of a job's data: {values (a typed array, C order; 64-bit integers as Float64Array), shape, dtype}.
async function fetchArray(id, name, level) {
  const url = `/jobs/${id}/data/${encodeURIComponent(name)}` + (level ? `?level=${level}` : "");
  const r = await fetch(at(url), { headers: authHeaders() });
  if (!r.ok) {
    let p = {};
    try { p = await r.json(); } catch (e) { /* not a problem document */ }
    throw new Error(`${r.status} ${p.title || r.statusText}: ${p.detail || name}`);
  }
  const dtype = r.headers.get("Rayduff-Dtype");
  const shapeText = r.headers.get("Rayduff-Shape") || "";
  const shape = shapeText ? shapeText.split(",").map(Number) : [];
  const T = DTYPES[dtype];
  if (!T) throw new Error(`array ${name}: dtype ${dtype} is not one the page reads`);
  let values = new T(await r.arrayBuffer());  // the route sends little-endian, as every browser's typed arrays are
  if (values instanceof BigInt64Array || values instanceof BigUint64Array) values = Float64Array.from(values, Number);
  return { values, shape, dtype };
}

// Submit a job; the answer is its statusInfo (201, asynchronous) or, where the server answered at
// once (OGC sync execution, 200), its results: both carry or lead to the job's id.
async function submitJob(kind, inputs) {
  const { data, response } = await api("POST", `/processes/${kind}/execution`, { inputs });
  const id = (data && data.jobID) || (response.headers.get("Location") || "").split("/").pop();
  return { id, status: data && data.status, sync: response.status === 200 };
}

// Wait until job `id` ends (held requests, GET /jobs/{id}?wait=s); its last statusInfo.
async function waitJob(id, onStatus) {
  for (;;) {
    const info = (await api("GET", `/jobs/${id}?wait=10`)).data;
    if (onStatus) onStatus(info);
    if (TERMINAL.includes(info.status)) return info;
  }
}
