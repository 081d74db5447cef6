// runout's page: a client of the /v1 API, nothing more. The API key is kept in
// sessionStorage (this tab's browser session) and sent as a bearer header; plots and
// downloads are fetched with it and shown or saved as blob: URLs. The DOM is built with
// textContent only (never innerHTML), so nothing from the API is parsed as markup.
"use strict";

const KEY_ITEM = "runout.apiKey";
const ACTIVE = new Set(["queued", "running"]);
const POLL_ACTIVE_MS = 1000;
const POLL_IDLE_MS = 10000;
// the collections of parents of simulations (service/parents.py), listed below the jobs
const PARENTS = ["/v1/studies", "/v1/sweeps", "/v1/calibrations", "/v1/predictions"];

const $ = (id) => document.getElementById(id);
let pollTimer = null;
let openId = null;
let openState = null;
let plotUrls = [];
let listing = false;

function apiKey() { return sessionStorage.getItem(KEY_ITEM); }

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [name, value] of Object.entries(attrs)) {
    if (name === "class") node.className = value;
    else if (name === "dataset") Object.assign(node.dataset, value);
    else node.setAttribute(name, value);
  }
  for (const child of children) {
    if (child === null || child === undefined) continue;
    node.append(child instanceof Node ? child : String(child));
  }
  return node;
}

function say(text) { $("message").textContent = text || ""; }

class ApiError extends Error {
  constructor(status, message) { super(message); this.status = status; }
}

async function problemOf(response) {
  let text = `${response.status} ${response.statusText}`;
  try {
    const body = await response.json();
    text = `${body.title || text}: ${body.detail || ""}`;
    for (const e of body.errors || []) text += `\n  ${e.field || e.in || ""}: ${e.message || e.type || ""}`;
  } catch (_) { /* not a problem+json body */ }
  return new ApiError(response.status, text);
}

async function api(path, options = {}) {
  const headers = new Headers(options.headers || {});
  const key = apiKey();
  if (key) headers.set("Authorization", `Bearer ${key}`);
  const response = await fetch(path, { ...options, headers, cache: "no-store", credentials: "omit" });
  if (!response.ok) throw await problemOf(response);
  return response;
}

const apiJson = async (path, options) => (await api(path, options)).json();

function authFailed(error) {
  if (error instanceof ApiError && error.status === 401) {
    say(apiKey() ? "This API key was refused: paste another one." : "Paste an API key to see your jobs.");
    return true;
  }
  return false;
}

// ---- formatting -------------------------------------------------------------------------

function num(value, digits = 3) {
  if (value === null || value === undefined || Number.isNaN(value)) return "–";
  const abs = Math.abs(value);
  if (abs !== 0 && (abs < 1e-4 || abs >= 1e6)) return value.toExponential(digits - 1);
  return Number(value.toPrecision(digits)).toString();
}

function seconds(value) {
  if (value === null || value === undefined) return "–";
  if (value < 60) return `${num(value, 3)} s`;
  const m = Math.floor(value / 60);
  return m < 60 ? `${m} min ${Math.round(value - 60 * m)} s` : `${Math.floor(m / 60)} h ${m % 60} min`;
}

function created(iso) {
  if (!iso) return "";
  const d = new Date(iso);
  return d.toLocaleString(undefined, { month: "short", day: "numeric", hour: "2-digit", minute: "2-digit", hour12: false });
}

function progressText(job) {
  const p = job.progress || {};
  if (job.state === "succeeded") return "done";
  if (!ACTIVE.has(job.state)) return job.state;
  const parts = [`${Math.round(100 * (p.fraction || 0))}%`];
  if (p.phase) parts.push(p.phase);
  if (p.simulated_time_s !== null && p.simulated_time_s !== undefined && p.end_time_s)
    parts.push(`t = ${num(p.simulated_time_s)} / ${num(p.end_time_s)} s`);
  if (p.eta_s !== null && p.eta_s !== undefined && job.state === "running") parts.push(`ETA ${seconds(p.eta_s)}`);
  if (p.stale) parts.push("(no word from its worker)");
  return parts.join(" · ");
}

// a parent's error in its table cell: the problem details' title and detail (and the
// engine's reason, where a guard stopped a run), else the text or JSON as stored; an opened
// job shows its whole error, diagnostics included
function errorText(error) {
  if (typeof error === "string") return error;
  if (error && (error.title || error.detail)) {
    const reason = error.reason ? ` (${error.reason})` : "";
    return `${error.title || "error"}: ${error.detail || ""}${reason}`;
  }
  return JSON.stringify(error);
}

function stateBadge(state) { return el("span", { class: `state ${state}` }, state); }

// ---- the job list ---------------------------------------------------------------------

function schedule(active) {
  clearTimeout(pollTimer);
  pollTimer = setTimeout(refresh, active ? POLL_ACTIVE_MS : POLL_IDLE_MS);
}

async function refresh() {
  if (listing) return;
  listing = true;
  let active = false;
  try {
    const [page, parents] = await Promise.all([apiJson("/v1/simulations?limit=50"), listParents()]);
    renderJobs(page.items || []);
    renderParents(parents);
    active = [...(page.items || []), ...parents].some((j) => ACTIVE.has(j.state));
    if (openId) {
      const job = page.items.find((j) => j.id === openId);
      if (job && (ACTIVE.has(openState) || job.state !== openState)) await showJob(openId);
    }
    if ($("message").dataset.kind !== "sticky") say("");
  } catch (error) {
    if (!authFailed(error)) say(`Could not list the jobs: ${error.message}`);
  } finally {
    listing = false;
    schedule(active || ACTIVE.has(openState));
  }
}

function renderJobs(items) {
  const rows = items.map((job) => {
    const progress = el("td", { class: "progress" });
    if (ACTIVE.has(job.state)) progress.append(el("progress", { max: "1", value: String(job.progress?.fraction || 0) }), " ");
    progress.append(progressText(job));
    const headline = kindHeadline(job.summary);
    const final = job.summary?.runout?.final_m;
    const row = el("tr", { dataset: { id: job.id, state: job.state }, class: job.id === openId ? "open" : "" },
      el("td", {}, created(job.created_at)),
      el("td", {}, el("code", { title: job.id }, job.id.slice(0, 8)), job.runs ? ` · ${job.runs.length} runs` : ""),
      el("td", { class: "job-state" }, stateBadge(job.state)),
      progress,
      el("td", {}, headline !== null ? headline : final === undefined || final === null ? "" : `${num(final, 4)} m`));
    row.addEventListener("click", () => showJob(job.id));
    return row;
  });
  $("jobs").tBodies[0].replaceChildren(...rows);
  $("jobs-empty").hidden = items.length > 0;
}

// ---- cancelling --------------------------------------------------------------------------

// DELETE cancels an active job or parent but removes an ended one with its files, so the
// resource is read again first and the DELETE sent only while it is still queued or running
async function cancelActive(path, label) {
  try {
    const now = await apiJson(path);
    if (!ACTIVE.has(now.state)) { say(`${label} has ended (${now.state}): nothing to cancel.`); return; }
    await api(path, { method: "DELETE" });
    say(`${label}: cancel requested.`);
  } catch (error) {
    if (!authFailed(error)) say(`Could not cancel ${label}: ${error.message}`);
  }
  await refresh();
}

// ---- the parents: studies, sweeps, calibrations, predictions ------------------------------

async function listParents() {
  const pages = await Promise.all(PARENTS.map((path) => apiJson(`${path}?limit=20`)));
  return pages.flatMap((page) => page.items || [])
    .sort((a, b) => (b.created_at || "").localeCompare(a.created_at || ""));
}

function renderParents(items) {
  const rows = items.map((parent) => {
    const p = parent.progress || {};
    const progress = el("td", { class: "progress" });
    if (ACTIVE.has(parent.state)) progress.append(el("progress", { max: "1", value: String(p.fraction || 0) }), " ");
    progress.append(`${p.jobs_succeeded ?? 0}/${p.jobs_total ?? 0} runs`);
    if (parent.error) progress.append(el("span", { class: "error" }, ` ${errorText(parent.error)}`));
    const results = el("td", { class: "results" });
    const name = `runout-${parent.kind}-${parent.id}`;
    if (parent.links?.result) results.append(download(`${parent.kind}.json`, parent.links.result, `${name}.json`));
    if (parent.links?.result_h5) results.append(" ", download(`${parent.kind}.h5`, parent.links.result_h5, `${name}.h5`));
    for (const [plot, path] of Object.entries(parent.links?.plots || {}))
      results.append(" ", download(`${plot}.png`, path, `${name}-${plot}.png`));
    if (parent.links?.cancel) {
      const cancel = el("button", { type: "button", class: "cancel" }, "cancel");
      cancel.addEventListener("click", () => cancelActive(parent.links.cancel, `${parent.kind} ${parent.id.slice(0, 8)}`));
      results.append(cancel);
    }
    return el("tr", { dataset: { id: parent.id, kind: parent.kind, state: parent.state } },
      el("td", {}, created(parent.created_at)),
      el("td", {}, `${parent.kind} `, el("code", { title: parent.id }, parent.id.slice(0, 8))),
      el("td", { class: "job-state" }, stateBadge(parent.state)),
      progress,
      results);
  });
  $("parents").tBodies[0].replaceChildren(...rows);
  $("parents-empty").hidden = items.length > 0;
}

// ---- one job ----------------------------------------------------------------------------

function figure(dl, name, label, value, note) {
  dl.append(el("dt", {}, label), el("dd", { dataset: { figure: name } }, value, note ? el("span", { class: "hint" }, ` ${note}`) : null));
}

function errorNotes(estimates, key, unit) {
  if (!estimates) return "";
  const names = { time_step: "time step", seed_spread: "seed spread", study: "study", stop_at_rest: "stop at rest" };
  return Object.entries(estimates)
    .filter(([, e]) => e && e[key] !== null && e[key] !== undefined)
    .map(([source, e]) => `± ${num(e[key], 2)} ${unit} (${names[source] || source}${e.seeds ? `, ${e.seeds} seeds` : ""})`)
    .join(", ");
}

// a scene kind's figures (issue 27): [block field, label, unit, its own standard error's field]
const KIND_FIGURES = {
  cylinder_lift: ["heap", [["angle_of_repose_deg", "angle of repose", "°", "angle_of_repose_sigma_deg"],
    ["runout_radius_m", "run-out radius", "m"], ["final_height_m", "final height", "m"]]],
  hopper_discharge: ["discharge", [["mass_flow_kg_s", "mass flow", "kg/s", "mass_flow_sigma_kg_s"],
    ["bulk_density_kg_m3", "bulk density", "kg/m³"], ["time_to_empty_s", "time to empty", "s"]]],
  rotating_drum: ["drum", [["dynamic_angle_deg", "dynamic angle of repose", "°", "dynamic_angle_sigma_deg"],
    ["regime", "regime", ""], ["torque_n_m", "drive torque", "N m"]]],
};

function kindHeadline(result) {
  // [label, value text] of a scene kind's first figure, for the jobs table
  const kind = result?.scene_kind;
  if (!kind || kind === "column_collapse") return null;
  if (kind === "equipment") {
    const plane = result.equipment?.planes?.[0];
    return plane ? `${num(plane.mass_flow_kg_s)} kg/s (${plane.name})` : "";
  }
  const [block, figures] = KIND_FIGURES[kind] || [];
  const [field, , unit] = figures ? figures[0] : [];
  const value = result[block]?.[field];
  return value === undefined || value === null ? "" : `${num(value)} ${unit}`;
}

function kindNotes(result, name, unit, sigma) {
  // the block's own standard error, then each error estimate of accuracy.estimates by the flat name
  const notes = [];
  if (sigma !== undefined && sigma !== null) notes.push(`± ${num(sigma, 2)} ${unit} (fit)`);
  const names = { time_step: "time step", seed_spread: "seed spread" };
  for (const [source, e] of Object.entries(result.accuracy?.estimates || {})) {
    const value = e?.observables?.[name];
    if (value !== undefined && value !== null) {
      notes.push(`± ${num(value, 2)} ${unit} (${names[source] || source}${e.seeds ? `, ${e.seeds} seeds` : ""})`);
    }
  }
  return notes.join(", ");
}

function renderKindFigures(dl, result) {
  const kind = result.scene_kind;
  if (kind === "equipment") {
    const block = result.equipment || {};
    for (const plane of block.planes || []) {
      figure(dl, `plane-${plane.name}`, `mass flow through ${plane.name}`, `${num(plane.mass_flow_kg_s)} kg/s`,
        kindNotes(result, `planes.${plane.name}.mass_flow_kg_s`, "kg/s", plane.mass_flow_sigma_kg_s));
    }
    for (const wall of block.walls || []) {
      figure(dl, `wall-${wall.name}`, `mean force on ${wall.name}`, `${num(wall.mean_force_n)} N`,
        `peak ${num(wall.peak_force_n)} N${wall.own_law ? ", its own material" : ""}`);
    }
    if (block.runout) figure(dl, "runout", "run-out", `${num(block.runout.final_m, 4)} m`,
      kindNotes(result, "runout.final_m", "m"));
  } else {
    const [name, figures] = KIND_FIGURES[kind] || [kind, []];
    const block = result[name] || {};
    for (const [field, label, unit, sigma] of figures) {
      const value = block[field];
      const text = typeof value === "number" ? `${num(value)} ${unit}` : (value ?? "–");
      figure(dl, field, label, text, kindNotes(result, field, unit, sigma ? block[sigma] : undefined));
    }
  }
  if (!result.accuracy?.estimates && result.accuracy?.note) {
    figure(dl, "accuracy", "accuracy", "", `(${result.accuracy.note})`);
  }
}

function renderWarnings(result) {
  const warnings = result?.warnings || [];
  $("job-warnings").replaceChildren(...warnings.map((w) => el("li", {}, w)));
  $("job-warnings").hidden = warnings.length === 0;
}

function renderFigures(result) {
  const dl = $("job-figures");
  dl.replaceChildren();
  renderWarnings(result);
  if (!result) return;
  if (result.scene_kind && result.scene_kind !== "column_collapse") {
    renderKindFigures(dl, result);
    renderCost(dl, result);
    return;
  }
  const est = result.accuracy?.estimates || null;
  const runout = result.runout || {};
  figure(dl, "runout", "run-out", `${num(runout.final_m, 4)} m`,
    errorNotes(est, "runout_m", "m") || (result.accuracy?.note ? `(${result.accuracy.note})` : ""));
  if (result.column?.height_m !== undefined) figure(dl, "height", "column height H", `${num(result.column.height_m, 4)} m`);
  for (const [component, key] of [["vy", "peak_vy_m_s"], ["vz", "peak_vz_m_s"]]) {
    const peak = result.peaks?.[component];
    if (!peak) continue;
    const where = peak.value_m_s === null ? "no node dense enough"
      : `at t = ${num(peak.time_s)} s, y = ${num(peak.y_m)} m, z = ${num(peak.z_m)} m`;
    figure(dl, `peak-${component}`, `peak v_${component.slice(1)}`, `${num(peak.value_m_s)} m/s`,
      [where, errorNotes(est, key, "m/s")].filter(Boolean).join("; "));
  }
  renderCost(dl, result);
}

function renderCost(dl, result) {
  const cost = result.cost || {};
  const steps = cost.particle_steps === undefined ? "–" : cost.particle_steps.toLocaleString("en-US");
  figure(dl, "cost", "cost", `${seconds(cost.wall_time_s)} wall, ${steps} particle-steps`,
    cost.particle_steps_per_s ? `(${num(cost.particle_steps_per_s)} /s stepping${cost.runs > 1 ? `, ${cost.runs} runs` : ""})` : "");
}

function download(label, path, filename) {
  const a = el("a", { href: "#", dataset: { path } }, label);
  a.addEventListener("click", async (event) => {
    event.preventDefault();
    try {
      const blob = await (await api(path)).blob();
      const url = URL.createObjectURL(blob);
      const save = el("a", { href: url, download: filename });
      document.body.append(save);
      save.click();
      save.remove();
      setTimeout(() => URL.revokeObjectURL(url), 60000);
    } catch (error) {
      say(`Could not download ${label}: ${error.message}`);
    }
  });
  return a;
}

function clearPlots() {
  for (const url of plotUrls) URL.revokeObjectURL(url);
  plotUrls = [];
  $("plots").replaceChildren();
}

async function showPlots(plots) {
  clearPlots();
  const figures = Object.entries(plots || {}).map(([name, path]) => {
    const img = el("img", { alt: name, dataset: { plot: name } });
    const fig = el("figure", {}, img, el("figcaption", {}, name.replaceAll("_", " ")));
    api(path).then((r) => r.blob()).then((blob) => {
      const url = URL.createObjectURL(blob);
      plotUrls.push(url);
      img.src = url;
    }).catch((error) => fig.append(el("p", { class: "error" }, error.message)));
    return fig;
  });
  $("plots").replaceChildren(...figures);
}

async function showJob(id) {
  const switching = id !== openId;
  try {
    const job = await apiJson(`/v1/simulations/${encodeURIComponent(id)}`);
    const was = openState;
    openId = id;
    openState = job.state;
    $("job").hidden = false;
    $("job-id").textContent = id;
    $("job-state").replaceWith(Object.assign(stateBadge(job.state), { id: "job-state" }));
    $("job-progress").textContent = progressText(job);
    $("job-cancel").hidden = !job.links?.cancel;
    $("job-cancel").dataset.href = job.links?.cancel || "";
    $("job-error").hidden = !job.error;
    $("job-error").textContent = job.error ? (typeof job.error === "string" ? job.error : JSON.stringify(job.error)) : "";
    for (const row of $("jobs").tBodies[0].rows) row.classList.toggle("open", row.dataset.id === id);
    $("runs").replaceChildren(...(job.runs ? [el("p", { class: "hint" },
      `ensemble: ${job.runs.map((r) => `seed ${r.seed ?? "?"} ${r.state}`).join(", ")}`)] : []));
    if (job.state !== "succeeded") {
      if (switching || was === "succeeded") { renderFigures(null); clearPlots(); $("downloads").replaceChildren(); }
      if (ACTIVE.has(job.state)) schedule(true);
      return;
    }
    if (!switching && was === "succeeded") return;  // already shown
    const result = await apiJson(job.links.result);
    renderFigures(result);
    const base = `/v1/simulations/${id}`;
    const links = [download("result.json", job.links.result, `runout-${id}.json`),
      download("result.h5", job.links.result_h5, `runout-${id}.h5`)];
    if (result.runout) links.push(download("runout.csv", `${base}/runout.csv`, `runout-${id}-runout.csv`));
    if (result.peaks) links.push(download("peaks.csv", `${base}/peaks.csv`, `runout-${id}-peaks.csv`));
    if (job.links.paraview_zip) links.push(download("paraview.zip", job.links.paraview_zip, `runout-${id}-paraview.zip`));
    $("downloads").replaceChildren(...links);
    await showPlots(job.links.plots);
  } catch (error) {
    if (!authFailed(error)) say(`Could not open job ${id}: ${error.message}`);
  }
}

// ---- submitting a preset ----------------------------------------------------------------

function fieldsFromBody() {
  let body;
  try { body = JSON.parse($("body").value); } catch (_) { return; }
  const run = body.run || {};
  $("end-time").value = run.end_time_s ?? "";
  $("seed").value = run.seed ?? "";
  $("seeds").value = (run.seeds || []).join(", ");
}

async function loadPreset(name) {
  if (!name) return;
  try {
    const body = await apiJson(`/v1/presets/${encodeURIComponent(name)}`);
    $("body").value = JSON.stringify(body, null, 2);
    fieldsFromBody();
    const option = $("preset").selectedOptions[0];
    $("preset-description").textContent = option?.title || "";
  } catch (error) {
    if (!authFailed(error)) say(`Could not load preset ${name}: ${error.message}`);
  }
}

async function loadPresets() {
  try {
    const presets = await apiJson("/v1/presets");
    const previous = $("preset").value;
    $("preset").replaceChildren(...presets.items.map((p) => el("option", { value: p.name, title: p.description || "" }, p.name)));
    if (previous && presets.items.some((p) => p.name === previous)) $("preset").value = previous;
    await loadPreset($("preset").value);
  } catch (error) {
    authFailed(error);
  }
}

function parseSeeds(text) {
  const parts = text.split(/[\s,;]+/).filter(Boolean);
  const seeds = parts.map(Number);
  if (seeds.some((s) => !Number.isInteger(s))) throw new Error(`extra seeds must be whole numbers: ${text}`);
  return seeds;
}

async function submit(event) {
  event.preventDefault();
  const message = $("submit-message");
  message.className = "";
  message.textContent = "";
  try {
    const body = JSON.parse($("body").value);
    body.run = body.run || {};
    body.run.end_time_s = Number($("end-time").value);
    body.run.seed = Number($("seed").value);
    const seeds = parseSeeds($("seeds").value);
    if (seeds.length) body.run.seeds = seeds; else delete body.run.seeds;
    $("body").value = JSON.stringify(body, null, 2);  // what is sent, for the record
    const job = await apiJson("/v1/simulations", {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
    });
    message.textContent = `submitted ${job.id.slice(0, 8)}`;
    await refresh();
    await showJob(job.id);
  } catch (error) {
    message.className = "error";
    message.textContent = error instanceof SyntaxError ? `the request body is not JSON: ${error.message}` : error.message;
    authFailed(error);
  }
}

// ---- wiring -----------------------------------------------------------------------------

function start() {
  say("");
  refresh();
  loadPresets();
}

document.addEventListener("DOMContentLoaded", () => {
  $("key-form").addEventListener("submit", (event) => {
    event.preventDefault();
    const key = $("key").value.trim();
    if (key) sessionStorage.setItem(KEY_ITEM, key);
    $("key").value = "";
    $("key").placeholder = apiKey() ? "a key is set for this session" : "paste once; kept for this browser session only";
    start();
  });
  $("key-forget").addEventListener("click", () => {
    sessionStorage.removeItem(KEY_ITEM);
    $("key").placeholder = "paste once; kept for this browser session only";
    openId = null; openState = null;
    $("job").hidden = true;
    clearPlots();
    $("jobs").tBodies[0].replaceChildren();
    $("parents").tBodies[0].replaceChildren();
    say("Key forgotten.");
  });
  $("refresh").addEventListener("click", refresh);
  $("job-cancel").addEventListener("click", () => {
    const href = $("job-cancel").dataset.href;  // the opened job's links.cancel, as a parent row's
    if (openId && href) cancelActive(href, `job ${openId.slice(0, 8)}`);
  });
  $("preset").addEventListener("change", () => loadPreset($("preset").value));
  $("body").addEventListener("change", fieldsFromBody);
  $("submit-form").addEventListener("submit", submit);
  if (apiKey()) {
    $("key").placeholder = "a key is set for this session";
    start();
  } else {
    // no call without a key (a service in anonymous mode: "Use key" with the field empty)
    say("Paste an API key to see your jobs.");
  }
});
