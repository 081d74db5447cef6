// runout's page: a client of the /v1 API, nothing more: the jobs and their answers, a
// designer's form for a case (its body shown, its cost asked of POST /v1/estimates; an
// equipment's walls from stored or uploaded STLs and primitives, previewed in 3-D on a
// canvas drawn here), the comparison of finished jobs and of a sweep's points (SVG plots
// drawn here), the material cards and geometries, and a calibration of the designed case or
// a joint one of several experiments. The API key is kept in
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
const compareIds = new Set();  // the ticked jobs, kept across the list's re-renders
const comparePoints = new Map();  // a sweep's ticked point runs: id -> its name in the comparison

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
  constructor(status, message, problem = null) { super(message); this.status = status; this.problem = problem; }
}

async function problemOf(response) {
  let text = `${response.status} ${response.statusText}`;
  let problem = null;
  try {
    const body = await response.json();
    problem = body;
    text = `${body.title || text}: ${body.detail || ""}`;
    for (const e of body.errors || []) text += `\n  ${e.field || e.in || ""}: ${e.message || e.type || ""}`;
  } catch (_) { /* not a problem+json body */ }
  return new ApiError(response.status, text, problem);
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
  if (p.simulated_time_s !== null && p.simulated_time_s !== undefined && p.end_time_s)  // the phase's own clock
    parts.push(p.phase === "settling" ? `t = ${num(p.simulated_time_s)} s (at most ${num(p.end_time_s)} s)`
      : `t = ${num(p.simulated_time_s)} / ${num(p.end_time_s)} s`);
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

function labelsText(labels) {
  return Object.entries(labels || {}).map(([k, v]) => (v === "" ? k : `${k}=${v}`)).join(", ");
}

function jobRow(id) {
  // a job's row: made once and kept while the job is listed, its cells renewed on each poll (a
  // reference to it, a test's or a screen reader's, stays valid)
  const row = el("tr", { dataset: { id, focusKey: `row-${id}` }, tabindex: "0" });
  row.addEventListener("click", () => showJob(id));
  row.addEventListener("keydown", (event) => {
    if (event.target === row && (event.key === "Enter" || event.key === " ")) { event.preventDefault(); showJob(id); }
  });
  return row;
}

function compareBox(id) {
  const box = el("input", { type: "checkbox", "aria-label": `compare job ${id.slice(0, 8)}`,
                            dataset: { compare: id, focusKey: `tick-${id}` } });
  box.addEventListener("click", (event) => event.stopPropagation());  // ticking does not open the job
  box.addEventListener("keydown", (event) => event.stopPropagation());
  box.addEventListener("change", () => {
    if (box.checked) compareIds.add(id); else compareIds.delete(id);
    compareButtons();
  });
  return box;
}

function renderJobs(items) {
  // the rows are kept and their cells renewed on every poll: the focused control (a row, a
  // checkbox) is found again after
  const focused = document.activeElement?.closest?.("#jobs") ? document.activeElement.dataset.focusKey : null;
  for (const id of [...compareIds]) if (!items.some((j) => j.id === id && j.state === "succeeded")) compareIds.delete(id);
  const tbody = $("jobs").tBodies[0];
  const kept = new Map([...tbody.rows].map((r) => [r.dataset.id, r]));
  const rows = items.map((job) => {
    const progress = el("td", { class: "progress" });
    if (ACTIVE.has(job.state)) progress.append(el("progress", { max: "1", value: String(job.progress?.fraction || 0) }), " ");
    progress.append(progressText(job));
    const headline = kindHeadline(job.summary);
    const final = job.summary?.runout?.final_m;
    const row = kept.get(job.id) || jobRow(job.id);
    let tick = row.cells[0];
    if (!tick || (job.state === "succeeded") !== Boolean(tick.querySelector("input"))) {
      tick = el("td", { class: "tick" }, job.state === "succeeded" ? compareBox(job.id) : null);
    }
    const box = tick.querySelector("input");
    if (box) box.checked = compareIds.has(job.id);
    const labels = labelsText(job.labels);
    row.dataset.state = job.state;
    row.className = job.id === openId ? "open" : "";
    row.replaceChildren(
      tick,
      el("td", {}, created(job.created_at)),
      el("td", {}, el("code", { title: job.id }, job.id.slice(0, 8)), job.runs ? ` · ${job.runs.length} runs` : "",
        labels ? el("span", { class: "hint job-labels" }, ` ${labels}`) : null),
      el("td", { class: "job-state" }, stateBadge(job.state)),
      progress,
      el("td", {}, headline !== null ? headline : final === undefined || final === null ? "" : `${num(final, 4)} m`));
    return row;
  });
  if (rows.length !== tbody.rows.length || rows.some((row, i) => tbody.rows[i] !== row)) tbody.replaceChildren(...rows);
  $("jobs-empty").hidden = items.length > 0;
  compareButtons();
  if (focused && document.activeElement?.dataset?.focusKey !== focused) {
    $("jobs").querySelector(`[data-focus-key="${CSS.escape(focused)}"]`)?.focus();
  }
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
    if (parent.kind === "sweep" && (parent.jobs || []).some((j) => j.state === "succeeded")) {
      const points = el("button", { type: "button", class: "points", "aria-label": `the points of sweep ${parent.id.slice(0, 8)}` },
        "points…");
      points.addEventListener("click", () => showSweepPoints(parent.id));
      results.append(" ", points);
    }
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

// ---- a sweep's points, into the comparison -------------------------------------------------

function compareButtons() {
  const count = compareIds.size + comparePoints.size;
  $("compare").disabled = count < 2;
  $("sweep-points-compare").disabled = count < 2 || comparePoints.size === 0;
}

function pointName(job) {
  // the run's id and its point's values (the last part of each path): "1a2b3c4d friction=0.3"
  const values = Object.entries(job.values || {}).map(([path, v]) => `${path.split(".").pop()}=${num(v)}`).join(", ");
  return `${job.id.slice(0, 8)}${values ? ` ${values}` : ""}${job.seed !== undefined && job.seed !== null ? ` s${job.seed}` : ""}`;
}

async function showSweepPoints(id) {
  try {
    const sweep = await apiJson(`/v1/sweeps/${encodeURIComponent(id)}`);
    const panel = $("sweep-points");
    panel.dataset.id = id;
    $("sweep-points-id").textContent = id.slice(0, 8);
    for (const key of [...comparePoints.keys()]) comparePoints.delete(key);  // one sweep's points at a time
    const rows = (sweep.jobs || []).map((job) => {
      const done = job.state === "succeeded";
      const box = el("input", { type: "checkbox", "aria-label": `compare point ${job.point} seed ${job.seed}`,
                                dataset: { point: job.id } });
      box.disabled = !done;
      box.checked = done;
      if (done) comparePoints.set(job.id, pointName(job));
      box.addEventListener("change", () => {
        if (box.checked) comparePoints.set(job.id, pointName(job)); else comparePoints.delete(job.id);
        compareButtons();
      });
      const values = Object.entries(job.values || {}).map(([path, v]) => `${path} = ${num(v)}`).join(", ");
      return el("tr", { dataset: { id: job.id, state: job.state } }, el("td", { class: "tick" }, box),
        el("td", {}, String(job.point ?? "")), el("td", {}, values), el("td", {}, String(job.seed ?? "")),
        el("td", {}, stateBadge(job.state)));
    });
    $("sweep-points-table").tBodies[0].replaceChildren(...rows);
    panel.hidden = false;
    compareButtons();
    panel.querySelector("input:not([disabled])")?.focus();
  } catch (error) {
    if (!authFailed(error)) say(`Could not read sweep ${id.slice(0, 8)}: ${error.message}`);
  }
}

function closeSweepPoints() {
  comparePoints.clear();
  $("sweep-points").hidden = true;
  compareButtons();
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
    ["runout_radius_m", "run-out radius (95 % of the mass)", "m"], ["edge_radius_m", "deposit's edge", "m"],
    ["final_height_m", "final height", "m"]]],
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
    const sigma = typeof plane?.mass_flow_sigma_kg_s === "number" ? ` ± ${num(plane.mass_flow_sigma_kg_s, 2)}` : "";
    return plane ? `${num(plane.mass_flow_kg_s)}${sigma} kg/s (${plane.name})` : "";
  }
  const [block, figures] = KIND_FIGURES[kind] || [];
  const [field, , unit, sigmaField] = figures ? figures[0] : [];
  const value = result[block]?.[field];
  const sigma = sigmaField && typeof result[block]?.[sigmaField] === "number" ? ` ± ${num(result[block][sigmaField], 2)}` : "";
  return value === undefined || value === null ? "" : `${num(value)}${sigma} ${unit}`;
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

function kindFigureRows(result) {
  // [key, label, text with its errors] of a scene kind's headline numbers (the job's figures'
  // keys), for the comparison: each with the fit's error and accuracy.estimates' by flat name
  const kind = result.scene_kind;
  const withNotes = (text, notes) => (notes ? `${text} ${notes}` : text);
  const rows = [];
  if (kind === "equipment") {
    const block = result.equipment || {};
    for (const plane of block.planes || []) {
      rows.push([`plane-${plane.name}`, `mass flow through ${plane.name}`, withNotes(`${num(plane.mass_flow_kg_s)} kg/s`,
        kindNotes(result, `planes.${plane.name}.mass_flow_kg_s`, "kg/s", plane.mass_flow_sigma_kg_s))]);
    }
    for (const wall of block.walls || []) {
      rows.push([`wall-${wall.name}`, `mean force on ${wall.name}`, withNotes(`${num(wall.mean_force_n)} N`,
        kindNotes(result, `walls.${wall.name}.mean_force_n`, "N"))]);
    }
    if (block.runout) rows.push(["runout", "run-out", withNotes(`${num(block.runout.final_m, 4)} m`, kindNotes(result, "runout.final_m", "m"))]);
    return rows;
  }
  const [name, figures] = KIND_FIGURES[kind] || [kind, []];
  const block = result[name] || {};
  for (const [field, label, unit, sigma] of figures) {
    const value = block[field];
    const text = typeof value === "number" ? `${num(value)} ${unit}` : shown(value);
    rows.push([field, label, withNotes(text, kindNotes(result, field, unit, sigma ? block[sigma] : undefined))]);
  }
  return rows;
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

// which figure a warning qualifies, by what it says: [pattern, figure names, the first shown wins]
const WARNING_FIGURES = [
  [/still moving|not the final deposit|did not come to rest|deposited/i, ["runout", "angle_of_repose_deg", "dynamic_angle_deg"]],
  [/settling criterion|settled column|stands above|bulk density/i, ["height", "bulk_density_kg_m3"]],
  [/discharge|mass flow|outlet|emptied/i, ["mass_flow_kg_s"]],
  [/regime|cataract|cascad|slump/i, ["regime", "dynamic_angle_deg"]],
  [/lost|escaped|left the (channel|domain)/i, ["runout", "mass_flow_kg_s"]],
];

function renderWarnings(result) {
  const warnings = result?.warnings || [];
  $("job-warnings").replaceChildren(...warnings.map((w) => el("li", {}, w)));
  $("job-warnings").hidden = warnings.length === 0;
}

// every warning also beside the number it qualifies, where the figures show that number
function placeWarnings(dl, result) {
  for (const warning of result?.warnings || []) {
    const names = WARNING_FIGURES.find(([pattern]) => pattern.test(warning))?.[1] || [];
    const dd = names.map((n) => dl.querySelector(`dd[data-figure="${n}"]`)).find(Boolean);
    if (dd) dd.append(el("span", { class: "warning-note", role: "note" }, ` ⚠ ${warning}`));
  }
}

function renderFigures(result) {
  const dl = $("job-figures");
  dl.replaceChildren();
  renderWarnings(result);
  if (!result) return;
  if (result.scene_kind && result.scene_kind !== "column_collapse") {
    renderKindFigures(dl, result);
    renderCrossCheck(dl, result);
    renderCost(dl, result);
    placeWarnings(dl, result);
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
  renderCrossCheck(dl, result);
  renderCost(dl, result);
  placeWarnings(dl, result);
}

function signedNum(value, digits = 3) {
  return value === null || value === undefined ? "–" : `${value > 0 ? "+" : ""}${num(value, digits)}`;
}

function spreadWords(within) {
  return within === true ? "within the seed spread" : within === false ? "beyond the seed spread" : "no seed spread to compare";
}

function renderCrossCheck(dl, result) {
  // run.cross_check (issue 30): each observable on the other engine, and which share of the gap is the code's
  const check = result.cross_check;
  if (!check) return;
  for (const [name, v] of Object.entries(check.observables || {})) {
    if (!v) continue;
    const split = v.code_difference === null || v.code_difference === undefined ? ""
      : `; the code ${signedNum(v.code_difference)} (${spreadWords(v.code_within_spread)}), the release protocol `
        + `${signedNum(v.protocol_difference)} (LAMMPS starts the springs from zero)`;
    figure(dl, `cross-check-${name}`, `${name} on ${check.other_engine}`,
      `${num(v.other_engine, 4)} (this ${num(v.this_engine, 4)}, difference ${signedNum(v.difference)})`,
      `${spreadWords(v.within_spread)}${split}`);
  }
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
    showLabels(job.labels, switching);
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
    presetNames = presets.items.map((p) => p.name);
    for (const exp of $("cal-experiments").children) experimentSources(exp);
    calibrationChanged();
    if (previous && presets.items.some((p) => p.name === previous)) $("preset").value = previous;
    await loadPreset($("preset").value);
  } catch (error) {
    authFailed(error);
  }
}

// the one submission of the page (the preset form's and the design form's): POST, then the
// list refreshed and the new job opened; a refusal is thrown as an ApiError with its problem
async function postSimulation(body, submitted) {
  const job = await apiJson("/v1/simulations", {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
  });
  if (submitted) submitted(job);
  await refresh();
  await showJob(job.id);
  return job;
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
    await postSimulation(body, (job) => { message.textContent = `submitted ${job.id.slice(0, 8)}`; });
  } catch (error) {
    message.className = "error";
    message.textContent = error instanceof SyntaxError ? `the request body is not JSON: ${error.message}` : error.message;
    authFailed(error);
  }
}

// ---- SVG plots (drawn here: no library) ------------------------------------------------------

const SVG_NS = "http://www.w3.org/2000/svg";
const COLOURS = ["#2f6db3", "#c0392b", "#2e8b57", "#8e44ad", "#d68910", "#16a085", "#6b7a8a", "#d6336c"];

function svgEl(tag, attrs = {}, ...children) {
  const node = document.createElementNS(SVG_NS, tag);
  for (const [name, value] of Object.entries(attrs)) node.setAttribute(name, String(value));
  for (const child of children) if (child !== null && child !== undefined) node.append(child);
  return node;
}

function linearTicks(lo, hi, count = 5) {
  const step0 = (hi - lo) / count;
  const mag = 10 ** Math.floor(Math.log10(step0));
  const step = [1, 2, 2.5, 5, 10].map((m) => m * mag).find((s) => s >= step0 * 0.999);
  const ticks = [];
  for (let t = Math.ceil(lo / step - 1e-9) * step; t <= hi + step * 1e-9; t += step) ticks.push(Number(t.toPrecision(10)));
  return ticks;
}

function logTicks(lo, hi) {
  const ticks = [];
  for (let e = Math.floor(Math.log10(lo)); e <= Math.ceil(Math.log10(hi)); e += 1) {
    for (const m of [1, 2, 5]) {
      const t = Number((m * 10 ** e).toPrecision(6));
      if (t >= lo * 0.999 && t <= hi * 1.001) ticks.push(t);
    }
  }
  return ticks;
}

function extent(values, fallback) {
  let lo = Infinity;
  let hi = -Infinity;
  for (const v of values) { if (v < lo) lo = v; if (v > hi) hi = v; }
  if (!Number.isFinite(lo)) return fallback;
  if (hi <= lo) { const pad = Math.abs(lo) * 0.1 || 1; return [lo - pad, hi + pad]; }
  return [lo, hi];
}

// A line plot of series [{name, x, y}] in a <figure> with its legend: name (data-plot), axis
// labels, a log x axis where asked; each series a <path class="series" data-series=name>.
function linePlot({ name, title, series, xLabel, yLabel, logX = false, yFrom, yTo, width = 440, height = 250 }) {
  const m = { left: 58, right: 14, top: 10, bottom: 42 };
  const usable = series.map((s) => ({ ...s, pts: s.x.map((x, i) => [x, s.y[i]])
    .filter(([x, y]) => Number.isFinite(x) && Number.isFinite(y) && (!logX || x > 0)) }));
  const xs = usable.flatMap((s) => s.pts.map((p) => (logX ? Math.log10(p[0]) : p[0])));
  const ys = usable.flatMap((s) => s.pts.map((p) => p[1]));
  let [x0, x1] = extent(xs, [0, 1]);
  let [y0, y1] = extent(ys, [0, 1]);
  if (yFrom !== undefined) y0 = Math.min(yFrom, y0);
  if (yTo !== undefined) y1 = Math.max(yTo, y1);
  if (logX) { x0 = Math.log10(10 ** x0 / 1.15); x1 = Math.log10(10 ** x1 * 1.15); }
  const px = (x) => m.left + ((logX ? Math.log10(x) : x) - x0) / (x1 - x0) * (width - m.left - m.right);
  const py = (y) => height - m.bottom - (y - y0) / (y1 - y0) * (height - m.top - m.bottom);
  const svg = svgEl("svg", { viewBox: `0 0 ${width} ${height}`, role: "img", "aria-label": title || name,
                             class: "plot" });
  const axes = svgEl("g", { class: "axes" });
  axes.append(svgEl("line", { x1: m.left, y1: height - m.bottom, x2: width - m.right, y2: height - m.bottom }),
    svgEl("line", { x1: m.left, y1: m.top, x2: m.left, y2: height - m.bottom }));
  const xTicks = logX ? logTicks(10 ** x0, 10 ** x1) : linearTicks(x0, x1);
  for (const t of xTicks) {
    const x = px(t);
    axes.append(svgEl("line", { x1: x, y1: height - m.bottom, x2: x, y2: height - m.bottom + 4 }),
      svgEl("line", { x1: x, y1: m.top, x2: x, y2: height - m.bottom, class: "grid" }),
      svgEl("text", { x, y: height - m.bottom + 15, "text-anchor": "middle" }, num(t, 3)));
  }
  for (const t of linearTicks(y0, y1)) {
    const y = py(t);
    axes.append(svgEl("line", { x1: m.left - 4, y1: y, x2: m.left, y2: y }),
      svgEl("line", { x1: m.left, y1: y, x2: width - m.right, y2: y, class: "grid" }),
      svgEl("text", { x: m.left - 6, y: y + 4, "text-anchor": "end" }, num(t, 3)));
  }
  axes.append(svgEl("text", { x: (m.left + width - m.right) / 2, y: height - 6, "text-anchor": "middle", class: "label" }, xLabel),
    svgEl("text", { x: 12, y: (m.top + height - m.bottom) / 2, "text-anchor": "middle", class: "label",
                    transform: `rotate(-90 12 ${(m.top + height - m.bottom) / 2})` }, yLabel));
  svg.append(axes);
  const legend = el("ul", { class: "legend" });
  usable.forEach((s, i) => {
    const colour = s.colour || COLOURS[i % COLOURS.length];
    const d = s.pts.map(([x, y], k) => `${k ? "L" : "M"}${px(x).toFixed(1)},${py(y).toFixed(1)}`).join("");
    svg.append(svgEl("path", { d, class: "series", stroke: colour, "data-series": s.name },
      svgEl("title", {}, s.name)));
    if (series.length > 1 || s.name) {
      const swatch = el("span", { class: "swatch" });
      swatch.dataset.colour = colour;
      legend.append(el("li", {}, swatch, s.name));
    }
  });
  const figureNode = el("figure", { dataset: { plot: name } }, svg);
  if (legend.children.length) figureNode.append(legend);
  if (title) figureNode.append(el("figcaption", {}, title));
  // the legend's colours are set through the DOM (the policy allows no inline style attribute)
  for (const swatch of legend.querySelectorAll(".swatch")) swatch.style.background = swatch.dataset.colour;
  return figureNode;
}

// ---- the design form ------------------------------------------------------------------------

let materialCards = [];
let estimateTimer = null;
let estimateSeq = 0;

function val(id) {
  const text = $(id).value.trim();
  if (text === "") return undefined;
  const value = Number(text);
  return Number.isFinite(value) ? value : text;  // not a number: sent as typed, the API names the field
}

function compact(value) {
  // undefined dropped, and objects left empty by it (an all-blank block is a block not given)
  if (Array.isArray(value)) return value.map(compact);
  if (value === null || typeof value !== "object") return value;
  const out = {};
  for (const [k, v] of Object.entries(value)) {
    const c = compact(v);
    if (c === undefined) continue;
    if (c && typeof c === "object" && !Array.isArray(c) && Object.keys(c).length === 0) continue;
    out[k] = c;
  }
  return out;
}

const tidy = (x) => Number(x.toPrecision(12));

function sieveRows() {
  // the pasted table: one sieve a line, its size in mm and the % passing; bad lines reported
  const rows = [];
  const bad = [];
  $("d-sieve").value.split(/\n/).forEach((line, i) => {
    const cells = line.trim().split(/[\s,;]+/).filter(Boolean);
    if (!cells.length) return;
    const [size, passing] = cells.map((c) => Number(c.replace(/%$/, "")));
    if (cells.length < 2 || !Number.isFinite(size) || !Number.isFinite(passing)) bad.push(i + 1);
    else rows.push([size, passing]);
  });
  rows.sort((a, b) => a[0] - b[0]);
  return { rows, bad };
}

function psdOfForm() {
  const kind = $("d-psd-kind").value;
  const basis = $("d-basis").value;
  if (kind === "monodisperse") return { kind, radius_m: val("d-radius") };
  if (kind === "lognormal") return { kind, d50_m: val("d-d50"), sigma_g: val("d-sigma"), basis };
  if (kind === "rosin_rammler") return { kind, d63_m: val("d-d63"), spread_n: val("d-spread"), basis };
  const { rows } = sieveRows();
  return { kind: "table", radius_m: rows.map(([d]) => tidy(d / 2000)), cumulative_fraction: rows.map(([, p]) => tidy(p / 100)),
           basis };
}

function modulusE(valueId, poissonId) {
  const value = val(valueId);
  if ($("d-modulus-kind").value !== "G" || typeof value !== "number") return value;
  const nu = typeof val(poissonId) === "number" ? val(poissonId) : val("d-poisson");
  return typeof nu === "number" ? tidy(2 * value * (1 + nu)) : value;  // E = 2 G (1 + nu)
}

function contactOfForm() {
  if ($("d-raw").checked) {
    return {
      normal: { stiffness_n_m: val("d-kn"), damping_n_s_m: val("d-gn") },
      tangential: { stiffness_n_m: val("d-kt"), damping_n_s_m: val("d-gt"), friction: val("d-mut") },
      rolling: { stiffness_n_m: val("d-kr"), damping_n_s_m: val("d-gr"), friction: val("d-mur") },
    };
  }
  return {
    model: "hertz_mindlin",
    hertz_mindlin: {
      young_modulus_pa: modulusE("d-modulus", "d-poisson"), poisson_ratio: val("d-poisson"),
      restitution: val("d-restitution"), sliding_friction: val("d-friction"), rolling_friction: val("d-rolling"),
      wall: { young_modulus_pa: modulusE("d-wall-modulus", "d-wall-poisson"), poisson_ratio: val("d-wall-poisson"),
              restitution: val("d-wall-restitution"), sliding_friction: val("d-wall-friction"),
              rolling_friction: val("d-wall-rolling") },
    },
  };
}

function chosenCard() {
  if ($("d-material-source").value !== "card") return null;
  return materialCards.find((c) => c.id === $("d-card").value) || null;
}

// "key=value, key" (labelsText's form) as a labels object; {} for none
function parseLabels(text) {
  const labels = {};
  for (const part of text.split(",").map((p) => p.trim()).filter(Boolean)) {
    const at = part.indexOf("=");
    if (at < 0) labels[part] = ""; else labels[part.slice(0, at).trim()] = part.slice(at + 1).trim();
  }
  return labels;
}

function labelsOfForm() {
  const labels = parseLabels($("d-labels").value);
  return Object.keys(labels).length ? labels : undefined;
}

// the open job's labels: shown, and in the editor unless someone is typing there
function showLabels(labels, switching) {
  const text = labelsText(labels);
  $("job-labels-form").hidden = false;
  $("job-labels").textContent = text ? `labels: ${text}` : "no labels";
  if (switching || document.activeElement !== $("job-labels-input")) $("job-labels-input").value = text;
  if (switching) $("job-labels-message").textContent = "";
}

// PATCH /v1/simulations/{id}: the labels replaced as the editor has them
async function saveLabels(event) {
  event.preventDefault();
  const message = $("job-labels-message");
  message.className = "";
  try {
    const job = await apiJson(`/v1/simulations/${encodeURIComponent(openId)}`, {
      method: "PATCH", headers: { "Content-Type": "application/json" },
      body: JSON.stringify({ labels: parseLabels($("job-labels-input").value) }),
    });
    $("job-labels-input").blur();
    showLabels(job.labels, false);
    message.textContent = "saved";
    await refresh();
  } catch (error) {
    message.className = "error";
    message.textContent = error.message;
    authFailed(error);
  }
}

function seedsOfForm() {
  const parts = $("d-seeds").value.split(/[\s,;]+/).filter(Boolean);
  if (!parts.length) return undefined;
  return parts.map((p) => (Number.isInteger(Number(p)) ? Number(p) : p));
}

// The request body of the form, as it is shown and sent.
function designBody() {
  const kind = $("d-kind").value;
  const scene = {};
  if (kind === "column_collapse") {
    scene.channel = { length_m: val("d-channel-length"), width_m: val("d-channel-width"),
                      height_m: val("d-channel-height"), reservoir_length_m: val("d-reservoir") };
  } else {
    scene.kind = kind;
    if (kind === "cylinder_lift") scene.cylinder = { radius_m: val("d-cylinder-radius"), lift_speed_m_s: val("d-lift-speed") };
    if (kind === "hopper_discharge") {
      const shape = $("d-hopper-shape").value;
      scene.hopper = { shape, diameter_m: val("d-hopper-diameter"), height_m: val("d-hopper-height"),
                       outlet_diameter_m: val("d-hopper-outlet"),
                       cone_half_angle_deg: shape === "conical" ? val("d-hopper-cone") : undefined };
    }
    if (kind === "rotating_drum") scene.drum = { diameter_m: val("d-drum-diameter"), depth_m: val("d-drum-depth"),
                                                 speed_rpm: val("d-drum-rpm") };
    if (kind === "equipment") Object.assign(scene, equipmentOfForm());
  }
  const card = chosenCard();
  scene.material = card ? { ref: card.id } : { density_kg_m3: val("d-density") };
  scene.particles = {};
  if (!card?.content?.psd) scene.particles.psd = psdOfForm();
  scene.particles[$("d-amount-kind").value] = val("d-amount");
  if (!card?.content?.contact) scene.contact = contactOfForm();
  scene.gravity_m_s2 = 9.81;
  const run = {
    end_time_s: val("d-end-time"), output_interval_s: val("d-output-interval"), seed: val("d-seed"),
    seeds: seedsOfForm(), stop_at_rest: $("d-stop-at-rest").checked, companion_run: $("d-companion").checked || undefined,
    settling: { min_time_s: val("d-settling-min"), max_time_s: val("d-settling") },
  };
  return compact({ scene, run, labels: labelsOfForm() });
}

function showDesignParts() {
  const kind = $("d-kind").value;
  for (const row of document.querySelectorAll("#design-form .kind")) row.hidden = row.dataset.kind !== kind;
  const box = $("d-fill-shape").value === "box";
  for (const node of document.querySelectorAll("#d-equipment .fill-box")) node.hidden = !box;
  for (const node of document.querySelectorAll("#d-equipment .fill-circle")) node.hidden = box;
  const conical = $("d-hopper-shape").value === "conical";
  $("d-hopper-cone").disabled = !conical;
  const psd = $("d-psd-kind").value;
  for (const row of document.querySelectorAll("#design-form .psd")) row.hidden = row.dataset.psd !== psd;
  for (const node of document.querySelectorAll("#design-form .psd-basis")) node.hidden = psd === "monodisperse";
  const cardMode = $("d-material-source").value === "card";
  for (const node of document.querySelectorAll("#design-form .card-only")) node.hidden = !cardMode;
  const card = chosenCard();
  $("d-properties").hidden = cardMode && Boolean(card?.content?.contact);
  $("d-density").disabled = cardMode;
  for (const id of ["d-psd-kind", "d-basis", "d-radius", "d-d50", "d-sigma", "d-d63", "d-spread", "d-sieve"])
    $(id).disabled = Boolean(card?.content?.psd);
  $("d-card-note").textContent = !cardMode ? "" : !card ? "no card chosen (save one below, or POST /v1/materials)"
    : `density${card.content.psd ? ", PSD" : ""}${card.content.contact ? ", contact law" : ""} from the card; `
      + "the form gives the rest";
  $("d-amount").dataset.path = `scene.particles.${$("d-amount-kind").value}`;
}

function designChanged() {
  showDesignParts();
  const body = designBody();
  $("d-body").textContent = JSON.stringify(body, null, 2);
  renderPsdPlot();
  schedulePreview(body);
  calibrationChanged();
  clearTimeout(estimateTimer);
  $("d-estimate").dataset.state = "pending";  // until the answer for this body comes
  estimateTimer = setTimeout(() => estimateDesign(body), 350);
  return body;
}

// ---- the equipment: its walls, the STL upload, the 3-D preview ------------------------------

let geometryList = [];  // the tenant's stored geometries (GET /v1/geometries), for the walls' choice

// a primitive's fields: [field, label, kind ("num", "vec", "bool"), default]
const PRIMITIVES = {
  cylinder: [["radius_m", "radius, m", "num", "0.03"], ["z0_m", "bottom z, m", "num", "0"], ["z1_m", "top z, m", "num", "0.15"],
             ["centre_xy_m", "axis x, y, m", "vec", "0, 0"]],
  cone: [["radius0_m", "radius at z0, m", "num", "0.015"], ["z0_m", "z0, m", "num", "0"],
         ["radius1_m", "radius at z1, m", "num", "0.04"], ["z1_m", "z1, m", "num", "0.05"], ["centre_xy_m", "axis x, y, m", "vec", "0, 0"]],
  disc: [["radius_m", "radius, m", "num", "0.03"], ["z_m", "height z, m", "num", "0"], ["hole_m", "hole radius, m", "num", ""],
         ["centre_xy_m", "centre x, y, m", "vec", "0, 0"]],
  box: [["low_m", "low corner x, y, z, m", "vec", "-0.05, -0.05, 0"], ["high_m", "high corner, m", "vec", "0.05, 0.05, 0.1"],
        ["open_top", "open top", "bool", true]],
  rectangle: [["corner_m", "corner x, y, z, m", "vec", "-0.05, -0.05, -0.06"], ["edge_a_m", "edge a, m", "vec", "0.1, 0, 0"],
              ["edge_b_m", "edge b, m", "vec", "0, 0.2, -0.05"]],
};
const GEOMETRY_CHOICES = [["stored", "a stored geometry (STL)"], ["builtin", "a shipped mesh (builtin)"],
                          ["cylinder", "cylinder (a side)"], ["cone", "cone (a hopper)"],
                          ["disc", "disc or annulus"], ["box", "box"], ["rectangle", "rectangle"]];
// the meshes shipped with runout: name -> {min, max (m), triangles, description} (/ui/builtin-geometries.json)
let builtinGeometries = {};
// the form's first equipment: a bin whose plug is pulled at 0.05 s, a tray below it
const DEFAULT_WALLS = [
  { name: "bin", type: "cylinder", values: { radius_m: "0.03", z0_m: "0", z1_m: "0.15" } },
  { name: "bottom", type: "disc", values: { radius_m: "0.03", z_m: "0", hole_m: "0.015" } },
  { name: "plug", type: "disc", values: { radius_m: "0.015", z_m: "0" }, remove: "0.05" },
  { name: "tray", type: "rectangle", values: { corner_m: "-0.05, -0.05, -0.06", edge_a_m: "0.1, 0, 0", edge_b_m: "0, 0.2, -0.05" } },
];

function vector(text) {
  // "x, y, z" as numbers; a text that is not numbers is sent as typed (the API names the field)
  const parts = String(text).split(/[\s,;]+/).filter(Boolean);
  if (!parts.length) return undefined;
  const numbers = parts.map(Number);
  return numbers.every(Number.isFinite) ? numbers : text;
}

function fieldValue(input) {
  if (input.type === "checkbox") return input.checked;
  if (input.classList.contains("vec")) return vector(input.value);
  const text = input.value.trim();
  if (text === "") return undefined;
  const value = Number(text);
  return Number.isFinite(value) ? value : text;
}

function wallIndexPaths() {
  // each wall's controls carry data-path scene.walls[i]...; renumbered after a wall is removed
  [...$("d-walls").children].forEach((wall, i) => {
    wall.dataset.index = String(i);
    wall.querySelector("legend").textContent = `wall ${i + 1}`;
    for (const input of wall.querySelectorAll("[data-field]")) input.dataset.path = `scene.walls[${i}].${input.dataset.field}`;
  });
}

function geometryOptions(select, chosen) {
  const options = geometryList.map((g) => el("option", { value: g.id }, `${g.name} (${g.triangle_count} triangles, ${g.id.slice(0, 8)})`));
  if (!options.length) options.push(el("option", { value: "" }, "(no stored geometry: upload an STL)"));
  select.replaceChildren(...options);
  if (chosen && geometryList.some((g) => g.id === chosen)) select.value = chosen;
}

function builtinOptions(select, chosen) {
  const names = Object.keys(builtinGeometries).sort();
  const options = names.map((name) => el("option", { value: name, title: builtinGeometries[name].description || "" },
    `${name} (${builtinGeometries[name].triangles} triangles)`));
  if (!options.length) options.push(el("option", { value: "" }, "(the shipped meshes are not listed yet)"));
  select.replaceChildren(...options);
  if (chosen && names.includes(chosen)) select.value = chosen;
}

async function loadBuiltinGeometries() {
  // the page's own list (no key needed): the walls made of a shipped mesh get its names
  try {
    const response = await fetch("/ui/builtin-geometries.json");
    if (!response.ok) return;
    builtinGeometries = await response.json();
  } catch (error) {
    return;
  }
  const selects = document.querySelectorAll("#d-walls select.wall-builtin");
  for (const select of selects) builtinOptions(select, select.value);
  if (selects.length) designChanged();
}

function geometryFields(wall, type, values = {}) {
  const holder = wall.querySelector(".wall-geometry");
  const n = wall.dataset.uid;
  if (type === "stored") {
    const select = el("select", { id: `d-wall-${n}-ref`, "data-field": "geometry.ref", class: "wall-ref" });
    geometryOptions(select, values.ref);
    holder.replaceChildren(el("label", { for: select.id }, "geometry"), select);
    return;
  }
  if (type === "builtin") {
    const select = el("select", { id: `d-wall-${n}-builtin`, "data-field": "geometry.name", class: "wall-builtin" });
    builtinOptions(select, values.name);
    holder.replaceChildren(el("label", { for: select.id }, "mesh"), select);
    return;
  }
  const nodes = [];
  for (const [field, label, kind, initial] of PRIMITIVES[type]) {
    const id = `d-wall-${n}-${field}`;
    const value = values[field] !== undefined ? values[field] : initial;
    if (kind === "bool") {
      const box = el("input", { id, type: "checkbox", "data-field": `geometry.${field}` });
      box.checked = value === true || value === "true";
      nodes.push(el("span", { class: "check" }, box, el("label", { for: id }, label)));
    } else {
      const input = el("input", kind === "vec" ? { id, type: "text", class: "vec", "data-field": `geometry.${field}` }
        : { id, type: "number", step: "any", "data-field": `geometry.${field}` });
      input.value = value;
      nodes.push(el("label", { for: id }, label), input);
    }
  }
  holder.replaceChildren(...nodes);
}

let wallUid = 0;

function addWall({ name = "", type = "cylinder", values = {}, offset = "0, 0, 0", remove = "" } = {}) {
  const n = ++wallUid;
  const wall = el("fieldset", { class: "wall", dataset: { uid: String(n) } });
  const nameInput = el("input", { id: `d-wall-${n}-name`, type: "text", maxlength: "40", "data-field": "name" });
  nameInput.value = name || `wall${n}`;
  const typeSelect = el("select", { id: `d-wall-${n}-type`, class: "wall-type" },
    ...GEOMETRY_CHOICES.map(([v, label]) => el("option", { value: v }, label)));
  typeSelect.value = type;
  typeSelect.addEventListener("change", () => { geometryFields(wall, typeSelect.value); wallIndexPaths(); });
  const offsetInput = el("input", { id: `d-wall-${n}-offset`, type: "text", class: "vec", "data-field": "offset_m" });
  offsetInput.value = offset;
  const removeInput = el("input", { id: `d-wall-${n}-remove`, type: "number", step: "any", placeholder: "stays",
                                    "data-field": "remove_at_s" });
  removeInput.value = remove;
  const drop = el("button", { type: "button", class: "wall-remove", "aria-label": `remove wall ${n}` }, "remove");
  drop.addEventListener("click", () => { wall.remove(); wallIndexPaths(); designChanged(); });
  wall.append(el("legend", {}, "wall"),
    el("div", { class: "row" }, el("label", { for: nameInput.id }, "name"), nameInput,
      el("label", { for: typeSelect.id }, "made of"), typeSelect, drop),
    el("div", { class: "row wall-geometry" }),
    el("div", { class: "row" }, el("label", { for: offsetInput.id }, "offset x, y, z, m"), offsetInput,
      el("label", { for: removeInput.id }, "removed at, s"), removeInput));
  $("d-walls").append(wall);
  geometryFields(wall, type, values);
  wallIndexPaths();
  return wall;
}

function wallOfElement(wall) {
  const out = { geometry: { type: wall.querySelector(".wall-type").value } };
  for (const input of wall.querySelectorAll("[data-field]")) {
    const value = fieldValue(input);
    if (value === undefined || value === "") continue;
    const [head, tail] = input.dataset.field.split(".");
    if (tail) out[head][tail] = value; else out[head] = value;
  }
  if (out.geometry.type === "stored" && !out.geometry.ref) delete out.geometry.ref;  // the API names it missing
  if (JSON.stringify(out.offset_m) === "[0,0,0]") delete out.offset_m;
  return out;
}

function equipmentExtra() {
  const text = $("d-equipment-extra").value.trim();
  const note = $("d-equipment-extra-note");
  if (!text) { note.textContent = ""; return {}; }
  try {
    const extra = JSON.parse(text);
    if (!extra || typeof extra !== "object" || Array.isArray(extra)) throw new Error("not a JSON object");
    note.textContent = `merged into scene: ${Object.keys(extra).join(", ")}`;
    note.className = "hint";
    return extra;
  } catch (error) {
    note.textContent = `not used: ${error.message}`;
    note.className = "error";
    return {};
  }
}

function equipmentOfForm() {
  const box = $("d-fill-shape").value === "box";
  const fill = { floor_m: val("d-fill-floor") };
  if (box) Object.assign(fill, { x_m: vector($("d-fill-x").value), y_m: vector($("d-fill-y").value) });
  else Object.assign(fill, { centre_xy_m: vector($("d-fill-centre").value), radius_m: val("d-fill-radius") });
  const planes = $("d-plane-name").value.trim() ? [{ name: $("d-plane-name").value.trim(), point_m: vector($("d-plane-point").value),
    normal: vector($("d-plane-normal").value), radius_m: val("d-plane-radius") }] : [];
  const scene = { walls: [...$("d-walls").children].map(wallOfElement), fill, measuring_planes: planes.length ? planes : undefined,
                  sink_z_m: val("d-sink") };
  const extra = equipmentExtra();
  if (Array.isArray(extra.measuring_planes)) {  // more planes: after the form's
    extra.measuring_planes = [...(scene.measuring_planes || []), ...extra.measuring_planes];
  }
  return Object.assign(scene, extra);
}

// -- the upload: POST /v1/geometries (multipart: file, name, units), then a wall of it by id

async function uploadStl() {
  const message = $("d-stl-message");
  message.className = "";
  const file = $("d-stl-file").files[0];
  if (!file) { message.textContent = "choose an STL file first"; return; }
  const name = $("d-stl-name").value.trim() || file.name.replace(/\.stl$/i, "") || "geometry";
  const form = new FormData();
  form.append("name", name);
  form.append("units", $("d-stl-units").value);
  form.append("file", file, file.name);
  message.textContent = "uploading…";
  try {
    const geometry = await apiJson("/v1/geometries", { method: "POST", body: form });
    geometryList = [geometry, ...geometryList.filter((g) => g.id !== geometry.id)];
    addWall({ name: wallNameOf(name), type: "stored", values: { ref: geometry.id } });
    $("d-stl-file").value = "";
    designChanged();
    await loadLibrary();  // listed before the message says it is stored
    message.textContent = `stored ${geometry.name}: ${geometry.triangle_count} triangles (${geometry.id.slice(0, 8)})`;
  } catch (error) {
    message.className = "error";
    message.textContent = error.problem ? `refused: ${error.message}` : error.message;
    authFailed(error);
  }
}

// -- meshing: each wall as triangles [[x, y, z] x 3] in metres, placed by its offset

function ring(r, z, cx, cy, segments) {
  return Array.from({ length: segments }, (_, k) => {
    const a = 2 * Math.PI * k / segments;
    return [cx + r * Math.cos(a), cy + r * Math.sin(a), z];
  });
}

function primitiveTriangles(g) {
  const finite = (...xs) => xs.every((x) => typeof x === "number" && Number.isFinite(x));
  const three = (v) => Array.isArray(v) && v.length === 3 && finite(...v);
  const [cx, cy] = Array.isArray(g.centre_xy_m) && g.centre_xy_m.length === 2 && finite(...g.centre_xy_m) ? g.centre_xy_m : [0, 0];
  const segments = finite(g.segments) ? Math.max(8, Math.min(512, Math.round(g.segments))) : 64;
  const tris = [];
  const quad = (a, b, c, d) => { tris.push([a, b, c], [a, c, d]); };
  if (g.type === "cylinder" || g.type === "cone") {
    const [r0, r1] = g.type === "cylinder" ? [g.radius_m, g.radius_m] : [g.radius0_m, g.radius1_m];
    if (!finite(r0, r1, g.z0_m, g.z1_m) || r0 < 0 || r1 < 0) return null;
    const lo = ring(r0, g.z0_m, cx, cy, segments);
    const hi = ring(r1, g.z1_m, cx, cy, segments);
    for (let k = 0; k < segments; k += 1) { const j = (k + 1) % segments; quad(lo[k], lo[j], hi[j], hi[k]); }
  } else if (g.type === "disc") {
    if (!finite(g.radius_m, g.z_m) || g.radius_m <= 0) return null;
    const outer = ring(g.radius_m, g.z_m, cx, cy, segments);
    const hole = finite(g.hole_m) && g.hole_m > 0 ? ring(g.hole_m, g.z_m, cx, cy, segments) : null;
    for (let k = 0; k < segments; k += 1) {
      const j = (k + 1) % segments;
      if (hole) quad(hole[k], outer[k], outer[j], hole[j]); else tris.push([[cx, cy, g.z_m], outer[k], outer[j]]);
    }
  } else if (g.type === "box") {
    if (!three(g.low_m) || !three(g.high_m)) return null;
    const [x0, y0, z0] = g.low_m;
    const [x1, y1, z1] = g.high_m;
    const p = (i, j, k) => [i ? x1 : x0, j ? y1 : y0, k ? z1 : z0];
    quad(p(0, 0, 0), p(0, 1, 0), p(1, 1, 0), p(1, 0, 0));  // bottom
    quad(p(0, 0, 0), p(1, 0, 0), p(1, 0, 1), p(0, 0, 1));
    quad(p(1, 0, 0), p(1, 1, 0), p(1, 1, 1), p(1, 0, 1));
    quad(p(1, 1, 0), p(0, 1, 0), p(0, 1, 1), p(1, 1, 1));
    quad(p(0, 1, 0), p(0, 0, 0), p(0, 0, 1), p(0, 1, 1));
    if (g.open_top === false) quad(p(0, 0, 1), p(1, 0, 1), p(1, 1, 1), p(0, 1, 1));
  } else if (g.type === "rectangle") {
    if (!three(g.corner_m) || !three(g.edge_a_m) || !three(g.edge_b_m)) return null;
    const add = (u, v) => u.map((x, k) => x + v[k]);
    const c = g.corner_m;
    quad(c, add(c, g.edge_a_m), add(add(c, g.edge_a_m), g.edge_b_m), add(c, g.edge_b_m));
  } else if (g.type === "inline" && Array.isArray(g.vertices) && Array.isArray(g.triangles)) {
    const s = { m: 1, mm: 1e-3, cm: 1e-2, in: 0.0254 }[g.units] || 1;
    for (const t of g.triangles) {
      const corners = t.map((i) => g.vertices[i]);
      if (corners.every(three)) tris.push(corners.map((v) => v.map((x) => x * s)));
    }
  } else {
    return null;
  }
  return tris;
}

function parseStl(buffer) {
  // a binary STL (the service's canonical file: float32 metres) or an ASCII one
  const bytes = new Uint8Array(buffer);
  const data = new DataView(buffer);
  if (bytes.length >= 84) {
    const count = data.getUint32(80, true);
    if (84 + 50 * count === bytes.length) {
      const tris = [];
      for (let i = 0; i < count; i += 1) {
        const at = 84 + 50 * i + 12;
        const v = (k) => [0, 1, 2].map((c) => data.getFloat32(at + 12 * k + 4 * c, true));
        tris.push([v(0), v(1), v(2)]);
      }
      return tris;
    }
  }
  const text = new TextDecoder().decode(bytes);
  const numbers = [...text.matchAll(/vertex\s+(\S+)\s+(\S+)\s+(\S+)/g)].map((m) => [Number(m[1]), Number(m[2]), Number(m[3])]);
  const tris = [];
  for (let i = 0; i + 2 < numbers.length; i += 3) tris.push([numbers[i], numbers[i + 1], numbers[i + 2]]);
  return tris;
}

const storedMeshes = new Map();  // geometry id -> Promise of its triangles (GET /v1/geometries/{id}/stl)

function storedTriangles(id) {
  if (!storedMeshes.has(id)) {
    const loading = api(`/v1/geometries/${encodeURIComponent(id)}/stl`).then((r) => r.arrayBuffer()).then(parseStl);
    loading.catch(() => storedMeshes.delete(id));  // tried again on the next change
    storedMeshes.set(id, loading);
  }
  return storedMeshes.get(id);
}

async function wallMeshes(walls) {
  // [{name, triangles | null, note}] of the scene's walls, each moved by its offset
  return Promise.all((walls || []).map(async (wall, i) => {
    const g = wall.geometry || {};
    let tris = null;
    let note = "";
    try {
      if (g.type === "stored") {
        if (g.ref) tris = await storedTriangles(g.ref); else note = "no geometry chosen";
      } else if (g.type === "builtin") {
        note = builtinGeometries[g.name] ? "a shipped mesh: its bounding box drawn" : "a shipped mesh: not previewed";
      } else {
        tris = primitiveTriangles(g);
        if (!tris) note = "incomplete";
      }
    } catch (error) {
      note = `not loaded: ${error.message}`;
    }
    const off = Array.isArray(wall.offset_m) && wall.offset_m.length === 3 && wall.offset_m.every(Number.isFinite) ? wall.offset_m : [0, 0, 0];
    if (tris) tris = tris.map((t) => t.map((v) => [v[0] + off[0], v[1] + off[1], v[2] + off[2]]));
    const shipped = g.type === "builtin" ? builtinGeometries[g.name] : null;
    const bounds = shipped ? [shipped.min.map((x, k) => x + off[k]), shipped.max.map((x, k) => x + off[k])] : null;
    return { name: wall.name || `wall ${i + 1}`, triangles: tris, note, removed: wall.remove_at_s !== undefined, bounds };
  }));
}

// -- the renderer: an orthographic view turned by yaw (about z) and pitch, painter's order,
//    each triangle flat-shaded by |normal . light| (or drawn as its edges)

const view = { yaw: -0.7, pitch: 0.55, meshes: [], marks: [], drag: null };
let previewTimer = null;
let previewSeq = 0;

function schedulePreview(body) {
  if (body.scene?.kind !== "equipment") return;
  clearTimeout(previewTimer);
  const seq = ++previewSeq;
  $("d-preview").dataset.state = "pending";
  previewTimer = setTimeout(async () => {
    const meshes = await wallMeshes(body.scene.walls);
    if (seq !== previewSeq) return;
    view.meshes = meshes;
    view.marks = sceneMarks(body.scene, meshes);
    drawPreview();
  }, 150);
}

function sceneMarks(scene, meshes) {
  // where the grains start (the fill's footprint at its floor, or the pour's inlet disc) and
  // the measuring planes (their disc, or a square the walls' size, with the normal counted +),
  // each as 3-D polylines drawn over the walls
  const finite = (...xs) => xs.every((x) => typeof x === "number" && Number.isFinite(x));
  const three = (v) => Array.isArray(v) && v.length === 3 && finite(...v);
  const two = (v) => Array.isArray(v) && v.length === 2 && finite(...v);
  const closed = (points) => [...points, points[0]];
  const marks = [];
  for (const mesh of meshes) {  // a shipped mesh's bounding box: its 12 edges
    if (!mesh.bounds) continue;
    const [lo, hi] = mesh.bounds;
    const p = (i, j, k) => [i ? hi[0] : lo[0], j ? hi[1] : lo[1], k ? hi[2] : lo[2]];
    const lines = [];
    for (const k of [0, 1]) lines.push(closed([p(0, 0, k), p(1, 0, k), p(1, 1, k), p(0, 1, k)]));
    for (const [i, j] of [[0, 0], [1, 0], [1, 1], [0, 1]]) lines.push([p(i, j, 0), p(i, j, 1)]);
    marks.push({ name: mesh.name, kind: "bounds", lines });
  }
  const fill = scene.fill;
  if (fill && finite(fill.floor_m)) {
    if (two(fill.centre_xy_m) && finite(fill.radius_m) && fill.radius_m > 0) {
      marks.push({ name: "fill", kind: "fill", lines: [closed(ring(fill.radius_m, fill.floor_m, ...fill.centre_xy_m, 48))] });
    } else if (two(fill.x_m) && two(fill.y_m)) {
      const [[x0, x1], [y0, y1], z] = [fill.x_m, fill.y_m, fill.floor_m];
      marks.push({ name: "fill", kind: "fill", lines: [closed([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])] });
    }
  }
  const pour = scene.pour;
  if (pour && three(pour.centre_m) && finite(pour.radius_m) && pour.radius_m > 0) {
    const [cx, cy, cz] = pour.centre_m;
    marks.push({ name: "inlet", kind: "inlet", lines: [closed(ring(pour.radius_m, cz, cx, cy, 48)), [[cx, cy, cz], [cx, cy, cz - pour.radius_m]]] });
  }
  // the walls' size (a loop: a stored mesh's vertices are too many to spread into Math.max)
  const lo = [Infinity, Infinity, Infinity];
  const hi = [-Infinity, -Infinity, -Infinity];
  for (const m of meshes) {
    for (const v of [...(m.triangles || []).flat(), ...(m.bounds || [])]) {
      for (let k = 0; k < 3; k += 1) { lo[k] = Math.min(lo[k], v[k]); hi[k] = Math.max(hi[k], v[k]); }
    }
  }
  const extent = lo[0] <= hi[0] ? Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) : 0.1;
  for (const plane of Array.isArray(scene.measuring_planes) ? scene.measuring_planes : []) {
    if (!three(plane.point_m) || !three(plane.normal)) continue;
    const length = Math.hypot(...plane.normal);
    if (!(length > 0)) continue;
    const n = plane.normal.map((x) => x / length);
    // two directions in the plane: a is perpendicular to n and to the axis n is least along
    const axis = [0, 1, 2].reduce((best, k) => (Math.abs(n[k]) < Math.abs(n[best]) ? k : best), 0);
    const e = [0, 0, 0];
    e[axis] = 1;
    const cross = (u, v) => [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
    const a = cross(n, e).map((x, _, all) => x / Math.hypot(...all));
    const b = cross(n, a);
    const at = (u, v) => plane.point_m.map((p, k) => p + u * a[k] + v * b[k]);
    const disc = finite(plane.radius_m) && plane.radius_m > 0;
    const size = disc ? plane.radius_m : 0.5 * extent;
    const outline = disc ? Array.from({ length: 48 }, (_, k) => at(size * Math.cos(2 * Math.PI * k / 48), size * Math.sin(2 * Math.PI * k / 48)))
      : [at(-size, -size), at(size, -size), at(size, size), at(-size, size)];
    const tip = plane.point_m.map((p, k) => p + 0.6 * size * n[k]);
    marks.push({ name: plane.name || "plane", kind: "plane", lines: [closed(outline), [plane.point_m, tip]] });
  }
  return marks;
}

function drawPreview() {
  const canvas = $("d-preview");
  const ctx = canvas.getContext("2d");
  const { width, height } = canvas;
  ctx.fillStyle = "#ffffff";
  ctx.fillRect(0, 0, width, height);
  const all = view.meshes.flatMap((m, i) => (m.triangles || []).map((t) => ({ t, i, removed: m.removed })));
  const counts = Object.fromEntries(view.meshes.map((m) => [m.name, m.triangles ? m.triangles.length : 0]));
  canvas.dataset.triangles = String(all.length);
  canvas.dataset.walls = JSON.stringify(counts);
  const marks = view.marks || [];
  canvas.dataset.marks = JSON.stringify(marks.map((m) => ({ name: m.name, kind: m.kind })));
  const notes = view.meshes.filter((m) => m.note).map((m) => `${m.name}: ${m.note}`);
  const shown = marks.filter((m) => m.kind !== "bounds").map((m) => (m.kind === "plane" ? `plane ${m.name}` : m.name));
  $("d-preview-caption").textContent = `${view.meshes.length} wall${view.meshes.length === 1 ? "" : "s"}, ${all.length} triangles`
    + (shown.length ? `; dashed: ${shown.join(", ")}` : "")
    + (notes.length ? ` (${notes.join("; ")})` : "");
  if (!all.length && !marks.some((m) => m.kind === "bounds")) {
    ctx.fillStyle = "#5f6b7a";
    ctx.font = "13px system-ui, sans-serif";
    ctx.fillText("no wall to draw yet", 16, 24);
    canvas.dataset.state = "empty";
    return;
  }
  const cy = Math.cos(view.yaw), sy = Math.sin(view.yaw), cp = Math.cos(view.pitch), sp = Math.sin(view.pitch);
  // turned by the yaw about z, then looked at from above by the pitch (z up on the screen)
  const project = (v) => {
    const x = cy * v[0] + sy * v[1];
    const yy = -sy * v[0] + cy * v[1];
    return [x, cp * v[2] + sp * yy, cp * yy - sp * v[2]];  // screen x, screen up, depth (larger: farther)
  };
  const projected = all.map(({ t, i, removed }) => ({ p: t.map(project), t, i, removed }));
  const markLines = marks.map((m) => m.lines.map((line) => line.map(project)));
  let [x0, x1, y0, y1] = [Infinity, -Infinity, Infinity, -Infinity];
  const points = [...projected.flatMap(({ p }) => p), ...markLines.flat(2)];
  for (const [x, y] of points) { x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y); }
  const scale = 0.88 * Math.min(width / Math.max(x1 - x0, 1e-9), height / Math.max(y1 - y0, 1e-9));
  const sx = (x) => width / 2 + (x - (x0 + x1) / 2) * scale;
  const syc = (y) => height / 2 - (y - (y0 + y1) / 2) * scale;
  projected.sort((a, b) => (b.p[0][2] + b.p[1][2] + b.p[2][2]) - (a.p[0][2] + a.p[1][2] + a.p[2][2]));
  const wire = $("d-preview-wire").checked;
  const light = [0.35, 0.45, 0.82];
  for (const { p, t, i, removed } of projected) {
    const colour = COLOURS[i % COLOURS.length];
    ctx.beginPath();
    ctx.moveTo(sx(p[0][0]), syc(p[0][1]));
    ctx.lineTo(sx(p[1][0]), syc(p[1][1]));
    ctx.lineTo(sx(p[2][0]), syc(p[2][1]));
    ctx.closePath();
    if (wire) {
      ctx.strokeStyle = colour;
      ctx.lineWidth = 0.8;
      ctx.stroke();
      continue;
    }
    const u = [0, 1, 2].map((k) => t[1][k] - t[0][k]);
    const w = [0, 1, 2].map((k) => t[2][k] - t[0][k]);
    const n = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]];
    const len = Math.hypot(...n) || 1;
    const shade = 0.35 + 0.65 * Math.abs((n[0] * light[0] + n[1] * light[1] + n[2] * light[2]) / len);
    const rgb = [1, 3, 5].map((k) => Math.round(parseInt(colour.slice(k, k + 2), 16) * shade + 255 * (1 - shade) * 0.35));
    ctx.globalAlpha = removed ? 0.45 : 0.92;
    ctx.fillStyle = `rgb(${rgb.join(",")})`;
    ctx.fill();
    ctx.globalAlpha = 1;
    ctx.strokeStyle = "rgba(0,0,0,0.12)";
    ctx.lineWidth = 0.5;
    ctx.stroke();
  }
  // the fill or inlet and the planes over the walls: dashed, in dark ink
  const MARK_INK = { fill: "#b35c00", inlet: "#b35c00", plane: "#1d2430", bounds: "#6b7a8a" };
  ctx.setLineDash([5, 3]);
  ctx.lineWidth = 1.6;
  markLines.forEach((lines, k) => {
    ctx.strokeStyle = MARK_INK[marks[k].kind];
    for (const line of lines) {
      ctx.beginPath();
      line.forEach(([x, y], j) => (j ? ctx.lineTo(sx(x), syc(y)) : ctx.moveTo(sx(x), syc(y))));
      ctx.stroke();
    }
  });
  ctx.setLineDash([]);
  // the legend: each wall's colour and name, then the marks'
  ctx.font = "12px system-ui, sans-serif";
  view.meshes.forEach((m, i) => {
    ctx.fillStyle = COLOURS[i % COLOURS.length];
    ctx.fillRect(8, 8 + 16 * i, 10, 10);
    ctx.fillStyle = "#1d2430";
    ctx.fillText(`${m.name}${m.removed ? " (removed)" : ""}`, 22, 17 + 16 * i);
  });
  marks.forEach((m, k) => {
    const y = 8 + 16 * (view.meshes.length + k);
    ctx.strokeStyle = MARK_INK[m.kind];
    ctx.setLineDash([4, 2]);
    ctx.beginPath();
    ctx.moveTo(8, y + 5);
    ctx.lineTo(18, y + 5);
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.fillStyle = "#1d2430";
    ctx.fillText(m.kind === "plane" ? `${m.name} (plane)` : m.kind === "bounds" ? `${m.name} (shipped mesh, its box)` : m.name, 22, y + 9);
  });
  canvas.dataset.state = "drawn";
}

function wirePreview() {
  const canvas = $("d-preview");
  canvas.addEventListener("pointerdown", (event) => {
    view.drag = [event.clientX, event.clientY, view.yaw, view.pitch];
    canvas.setPointerCapture(event.pointerId);
  });
  canvas.addEventListener("pointermove", (event) => {
    if (!view.drag) return;
    const [x, y, yaw, pitch] = view.drag;
    view.yaw = yaw - (event.clientX - x) * 0.01;
    view.pitch = Math.max(-1.55, Math.min(1.55, pitch + (event.clientY - y) * 0.01));
    drawPreview();
  });
  const stop = () => { view.drag = null; };
  canvas.addEventListener("pointerup", stop);
  canvas.addEventListener("pointercancel", stop);
  canvas.addEventListener("keydown", (event) => {
    const turns = { ArrowLeft: [0.15, 0], ArrowRight: [-0.15, 0], ArrowUp: [0, -0.15], ArrowDown: [0, 0.15] };
    if (!turns[event.key]) return;
    event.preventDefault();
    view.yaw += turns[event.key][0];
    view.pitch = Math.max(-1.55, Math.min(1.55, view.pitch + turns[event.key][1]));
    drawPreview();
  });
  $("d-preview-wire").addEventListener("change", drawPreview);
  $("d-preview-reset").addEventListener("click", () => { view.yaw = -0.7; view.pitch = 0.55; drawPreview(); });
  $("d-wall-add").addEventListener("click", () => { addWall({ name: `wall${$("d-walls").children.length + 1}` }); designChanged(); });
  $("d-stl-upload").addEventListener("click", uploadStl);
  for (const wall of DEFAULT_WALLS) addWall(wall);
  loadBuiltinGeometries();
}

function wallNameOf(name) {
  // a wall's name from a geometry's: the letters a name allows, unique among the walls
  const base = name.replace(/[^A-Za-z0-9_.-]/g, "_").replace(/^[^A-Za-z0-9]+/, "").slice(0, 36) || "mesh";
  const taken = new Set([...document.querySelectorAll('#d-walls [data-field="name"]')].map((i) => i.value.trim()));
  let candidate = base;
  for (let k = 2; taken.has(candidate); k += 1) candidate = `${base}-${k}`;
  return candidate;
}

function useGeometryButton(geometry) {
  // the library's "add as a wall": the form becomes an equipment with a wall of this geometry
  const use = el("button", { type: "button", class: "use", "aria-label": `add geometry ${geometry.name} as a wall` }, "add as a wall");
  use.addEventListener("click", () => {
    $("d-kind").value = "equipment";
    const wall = addWall({ name: wallNameOf(geometry.name), type: "stored", values: { ref: geometry.id } });
    designChanged();
    wall.querySelector("input").focus();
  });
  return use;
}

function refreshStoredChoices() {
  for (const select of document.querySelectorAll("#d-walls .wall-ref")) geometryOptions(select, select.value);
}

// ---- the PSD's plot ---------------------------------------------------------------------

function erf(x) {  // Abramowitz and Stegun 7.1.26 (|error| < 1.5e-7)
  const t = 1 / (1 + 0.3275911 * Math.abs(x));
  const y = 1 - (((((1.061405429 * t - 1.453152027) * t) + 1.421413741) * t - 0.284496736) * t + 0.254829592) * t
    * Math.exp(-x * x);
  return x >= 0 ? y : -y;
}
const normalCdf = (z) => 0.5 * (1 + erf(z / Math.SQRT2));

function normalQuantile(p) {  // by bisection of normalCdf: enough for a plot's ends
  let lo = -8;
  let hi = 8;
  for (let i = 0; i < 60; i += 1) { const mid = (lo + hi) / 2; if (normalCdf(mid) < p) lo = mid; else hi = mid; }
  return (lo + hi) / 2;
}

function psdCurve(psd) {
  // [diameters mm, % passing]: the truncated, renormalised distribution the service samples
  // (1 % and 99 % quantiles: the defaults of lower_fraction and upper_fraction)
  const lower = 0.01;
  const upper = 0.99;
  const d = [];
  const f = [];
  if (psd.kind === "monodisperse") {
    if (!(psd.radius_m > 0)) return null;
    const mm = 2000 * psd.radius_m;
    return [[mm, mm], [0, 100]];
  }
  if (psd.kind === "table") {
    const { rows } = sieveRows();
    return rows.length ? [rows.map((r) => r[0]), rows.map((r) => r[1])] : null;
  }
  let quantile;
  if (psd.kind === "lognormal") {
    if (!(psd.d50_m > 0 && psd.sigma_g > 1)) return null;
    quantile = (p) => psd.d50_m * psd.sigma_g ** normalQuantile(p);
  } else {
    if (!(psd.d63_m > 0 && psd.spread_n > 0)) return null;
    quantile = (p) => psd.d63_m * (-Math.log(1 - p)) ** (1 / psd.spread_n);
  }
  for (let i = 0; i <= 60; i += 1) {
    const p = lower + (upper - lower) * i / 60;
    d.push(1000 * quantile(p));
    f.push(100 * (p - lower) / (upper - lower));
  }
  return [d, f];
}

function renderPsdPlot() {
  const holder = $("d-psd-plot");
  const card = chosenCard();
  const psd = card?.content?.psd || psdOfForm();
  const curve = psdCurve(psd);
  if (!curve) { holder.replaceChildren(el("p", { class: "hint" }, "(no distribution to plot: fill in its sizes)")); return; }
  const basis = psd.kind === "monodisperse" ? "" : ` (by ${psd.basis || "mass"})`;
  holder.replaceChildren(linePlot({ name: "psd", series: [{ name: "", x: curve[0], y: curve[1] }],
                                    xLabel: "diameter, mm", yLabel: `% passing${basis}`, logX: true, yFrom: 0, yTo: 100,
                                    width: 420, height: 220 }));
}

// ---- the estimate and the refusals ---------------------------------------------------------

function bytes(value) {
  if (value === null || value === undefined) return "–";
  const units = ["B", "kB", "MB", "GB", "TB"];
  let v = value;
  let i = 0;
  while (v >= 1000 && i < units.length - 1) { v /= 1000; i += 1; }
  return `${num(v, 3)} ${units[i]}`;
}

async function estimateDesign(body) {
  const box = $("d-estimate");
  if (!apiKey()) { box.replaceChildren(el("p", { class: "hint" }, "Paste an API key: the service then estimates the cost.")); return; }
  const seq = ++estimateSeq;
  try {
    const answer = await apiJson("/v1/estimates", {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
    });
    if (seq !== estimateSeq) return;
    renderEstimate(answer.cost, answer.limits);
    showProblems(null);
    box.dataset.state = "ok";
    box.dataset.body = JSON.stringify(body);
  } catch (error) {
    if (seq !== estimateSeq) return;
    if (authFailed(error)) { box.replaceChildren(); return; }
    box.dataset.state = "refused";
    box.dataset.body = JSON.stringify(body);
    if (error.problem?.estimate) renderEstimate(error.problem.estimate, null);
    else box.replaceChildren(el("p", { class: "error" }, "No estimate: the service would refuse this case (see below)."));
    showProblems(error);
  }
}

function renderEstimate(cost, limits) {
  const dl = el("dl", { class: "estimate-figures" });
  const row = (key, label, value) => dl.append(el("dt", {}, label), el("dd", { dataset: { estimate: key } }, value));
  row("time", "computer time", `about ${seconds(cost.estimated_wall_time_s)} (at most ${seconds(cost.upper_bound_wall_time_s)};`
      + ` the job is stopped at ${seconds(cost.soft_time_limit_s)})`);
  const share = limits?.max_particle_steps ? ` (${num(100 * cost.particle_steps / limits.max_particle_steps, 2)} % of the limit)` : "";
  row("steps", "work", `${cost.particles.toLocaleString("en-US")} particles × ${cost.steps.toLocaleString("en-US")} steps`
      + ` × ${cost.runs} run${cost.runs > 1 ? "s" : ""} = ${cost.particle_steps.toLocaleString("en-US")} particle-steps${share}`);
  row("dt", "time step", `${num(cost.dt_s)} s${cost.collision_time_s ? ` (collision time ${num(cost.collision_time_s)} s)` : ""}`);
  row("bytes", "stored", `about ${bytes(cost.output_bytes)}; worker memory ${bytes(cost.worker_memory_bytes)}`);
  $("d-estimate").replaceChildren(el("h3", {}, "Cost estimate (POST /v1/estimates)"), dl);
}

function clearFieldMarks() {
  for (const note of document.querySelectorAll("#design-form .field-error")) note.remove();
  for (const input of document.querySelectorAll("#design-form [aria-invalid]")) {
    input.removeAttribute("aria-invalid");
    input.removeAttribute("aria-describedby");
    input.classList.remove("invalid");
  }
}

function inputFor(field) {
  // the visible control whose data-path is the longest prefix of the problem's field
  let best = null;
  for (const input of document.querySelectorAll("#design-form [data-path]")) {
    const path = input.dataset.path;
    if (input.closest("[hidden]") || input.disabled) continue;
    if ((field === path || field.startsWith(`${path}.`)) && (!best || path.length > best.dataset.path.length)) best = input;
  }
  return best;
}

function showProblems(error) {
  const box = $("d-problems");
  clearFieldMarks();
  if (!error) { box.hidden = true; box.replaceChildren(); return; }
  const problem = error.problem || {};
  const items = (problem.errors || []).map((e, i) => {
    const field = e.field || e.in || "";
    const input = field ? inputFor(field) : null;
    const allowed = e.allowed && !String(e.message || "").includes(e.allowed) ? ` (allowed ${e.allowed})` : "";
    if (input) {
      const id = `d-error-${i}`;
      input.setAttribute("aria-invalid", "true");
      input.setAttribute("aria-describedby", id);
      input.classList.add("invalid");
      input.after(el("span", { class: "field-error", id, dataset: { field } }, `${field}: ${e.message || e.type}${allowed}`));
    }
    return el("li", { dataset: { field } }, el("code", {}, field), `: ${e.message || e.type || ""}${allowed}`);
  });
  const head = problem.title ? `${problem.title}: ${problem.detail || ""}` : error.message;
  box.replaceChildren(el("p", {}, head), ...(items.length ? [el("ul", {}, ...items)] : []));
  box.hidden = false;
}

async function submitDesign(event) {
  event.preventDefault();
  const message = $("d-submit-message");
  message.className = "";
  message.textContent = "";
  const body = designChanged();
  clearTimeout(estimateTimer);  // the submission answers for it: an estimate in flight is dropped
  estimateSeq += 1;
  try {
    await postSimulation(body, (job) => {
      message.textContent = `submitted ${job.id.slice(0, 8)}`;
      showProblems(null);
    });
  } catch (error) {
    message.className = "error";
    message.textContent = error.problem?.title ? `refused: ${error.problem.title}` : error.message;
    if (!authFailed(error)) showProblems(error);
  }
}

async function copyBody() {
  const text = $("d-body").textContent;
  let copied = false;
  try {
    await navigator.clipboard.writeText(text);
    copied = true;
  } catch (_) {  // no clipboard permission: select the text for Ctrl+C
    const range = document.createRange();
    range.selectNodeContents($("d-body"));
    const selection = window.getSelection();
    selection.removeAllRanges();
    selection.addRange(range);
  }
  $("d-copy-message").textContent = copied ? "copied" : "selected: press Ctrl+C to copy";
}

// POST /v1/materials with `card`; its answer (or its refusal) in `message`, the library refreshed
async function postCard(card, message) {
  try {
    const saved = await apiJson("/v1/materials", {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(card),
    });
    await loadLibrary();  // the library lists it before the message says it is saved
    message.textContent = `saved card ${saved.name} (${saved.id.slice(0, 8)})`;
  } catch (error) {
    message.className = "error";
    message.textContent = error.message;
    authFailed(error);
  }
}

async function saveCard() {
  const message = $("d-card-message");
  message.className = "";
  const name = $("d-card-name").value.trim();
  if (!name) { message.textContent = "name the card first"; return; }
  if (chosenCard()) { message.textContent = "this case uses a stored card: choose \"its properties\" to save new ones"; return; }
  const scene = designBody().scene;
  const card = compact({ name, density_kg_m3: scene.material.density_kg_m3, psd: scene.particles.psd, contact: scene.contact });
  await postCard(card, message);
}

function wireDesign() {
  const form = $("design-form");
  // the preview's controls and the upload's fields are not the case's: they change no body
  const changed = (event) => { if (!event.target.closest?.("#d-preview-figure, .upload")) designChanged(); };
  form.addEventListener("input", changed);
  form.addEventListener("change", changed);
  form.addEventListener("submit", submitDesign);
  $("d-copy").addEventListener("click", copyBody);
  $("d-save-card").addEventListener("click", saveCard);
  wirePreview();
}

// ---- comparing finished jobs ----------------------------------------------------------------

function flatten(value, prefix = "", out = {}) {
  // dotted paths to leaves; an array of plain values is one leaf, an array of objects indexed
  if (value !== null && typeof value === "object" && !Array.isArray(value)) {
    for (const [k, v] of Object.entries(value)) flatten(v, prefix ? `${prefix}.${k}` : k, out);
    if (!Object.keys(value).length && prefix) out[prefix] = value;
  } else if (Array.isArray(value) && value.some((v) => v !== null && typeof v === "object")) {
    value.forEach((v, i) => flatten(v, `${prefix}.${i}`, out));
  } else {
    out[prefix] = value;
  }
  return out;
}

function differingInputs(requests) {
  const flat = requests.map((r) => flatten(r || {}));
  const paths = [...new Set(flat.flatMap((f) => Object.keys(f)))].sort();
  return paths.filter((p) => new Set(flat.map((f) => JSON.stringify(f[p]))).size > 1)
    .map((p) => [p, flat.map((f) => f[p])]);
}

function shown(value) {
  if (value === undefined) return "–";
  return typeof value === "object" ? JSON.stringify(value) : String(value);
}

function compareFigures(result) {
  // [key, label, text] of a result's figures, for the side-by-side table
  const rows = [];
  const est = result.accuracy?.estimates || null;
  if (!result.scene_kind || result.scene_kind === "column_collapse") {
    const err = errorNotes(est, "runout_m", "m");
    rows.push(["runout", "run-out L", `${num(result.runout?.final_m, 4)} m${err ? ` ${err}` : ""}`]);
    if (result.column) {
      rows.push(["height", "column height H", `${num(result.column.height_m, 4)} m`]);
      rows.push(["aspect", "aspect ratio a", num(result.column.aspect_ratio, 3)]);
      rows.push(["particles", "particles", String(result.column.particle_count)]);
    }
    for (const c of ["vy", "vz"]) {
      const p = result.peaks?.[c];
      if (p) rows.push([`peak-${c}`, `peak v_${c.slice(1)}`, `${num(p.value_m_s)} m/s at t = ${num(p.time_s)} s, y = ${num(p.y_m)} m`]);
    }
    if (result.runout?.stop_reason) rows.push(["stop", "ended", result.runout.stop_reason.replace("_", " ")]);
  } else {
    rows.push(...kindFigureRows(result));
  }
  rows.push(["wall", "computer time", seconds(result.cost?.wall_time_s)]);
  const warnings = result.warnings || [];
  rows.push(["warnings", "warnings", warnings.length ? `${warnings.length}: ${warnings.join("; ")}` : "0"]);
  return rows;
}

async function compareTicked() {
  // the ticked jobs and the ticked points of a sweep, together
  const ids = [...compareIds, ...comparePoints.keys()];
  if (ids.length < 2) return;
  try {
    const results = await Promise.all(ids.map((id) => apiJson(`/v1/simulations/${encodeURIComponent(id)}/result`)));
    renderCompare(ids, results, ids.map((id) => comparePoints.get(id) || id.slice(0, 8)));
  } catch (error) {
    if (!authFailed(error)) say(`Could not compare the jobs: ${error.message}`);
  }
}

function renderCompare(ids, results, names = ids.map((id) => id.slice(0, 8))) {
  $("compare-section").hidden = false;
  $("compare-jobs").textContent = `${ids.length} jobs: ${names.join(", ")}`;
  const plots = [];
  const runouts = results.map((r, i) => ({ name: names[i], x: r.runout?.time_s || [], y: r.runout?.length_m || [] }));
  if (runouts.some((s) => s.x.length)) {
    plots.push(linePlot({ name: "runout", title: "run-out L(t)", series: runouts, xLabel: "time since the gate opened, s",
                          yLabel: "run-out L, m" }));
  }
  const profiles = results.map((r, i) => ({ name: names[i], x: r.profiles?.y_m || [], y: r.profiles?.final_height_m || [] }));
  if (profiles.some((s) => s.x.length)) {
    plots.push(linePlot({ name: "profile", title: "final deposit h(y)", series: profiles, xLabel: "y along the channel, m",
                          yLabel: "height h, m", yFrom: 0 }));
  }
  $("compare-plots").replaceChildren(...(plots.length ? plots
    : [el("p", { class: "hint" }, "No run-out curve L(t) or profile h(y): those are a column collapse's; a scene kind's "
        + "headline numbers are compared in the figures below.")]));
  const figures = results.map(compareFigures);
  const keys = [];
  for (const rows of figures) for (const [key, label] of rows) if (!keys.some((k) => k[0] === key)) keys.push([key, label]);
  const head = el("tr", {}, el("th", {}, ""), ...names.map((n, i) => {
    const swatch = el("span", { class: "swatch" });
    swatch.style.background = COLOURS[i % COLOURS.length];
    return el("th", { scope: "col" }, swatch, n);
  }));
  const body = keys.map(([key, label]) => el("tr", { dataset: { figure: key } }, el("th", { scope: "row" }, label),
    ...figures.map((rows) => el("td", {}, rows.find((r) => r[0] === key)?.[2] ?? "–"))));
  $("compare-figures").replaceChildren(el("thead", {}, head), el("tbody", {}, ...body));
  const diffs = differingInputs(results.map((r) => r.request));
  $("compare-diff").replaceChildren(
    el("thead", {}, el("tr", {}, el("th", { scope: "col" }, "input"), ...names.map((n) => el("th", { scope: "col" }, n)))),
    el("tbody", {}, ...diffs.map(([path, values]) => el("tr", { dataset: { path } }, el("td", {}, el("code", {}, path)),
      ...values.map((v) => el("td", {}, shown(v)))))));
  $("compare-same").hidden = diffs.length > 0;
  $("compare-section").scrollIntoView({ block: "nearest" });
}

// ---- material cards and geometries ---------------------------------------------------------------

async function loadLibrary() {
  try {
    const [materials, geometries] = await Promise.all([apiJson("/v1/materials?limit=100"), apiJson("/v1/geometries?limit=100")]);
    materialCards = materials.items || [];
    renderLibrary(materialCards, geometries.items || []);
  } catch (error) {
    if (!authFailed(error)) $("library-message").textContent = `Could not list the cards and geometries: ${error.message}`;
  }
}

function cardSummary(card) {
  const c = card.content || {};
  const parts = [`${num(c.density_kg_m3)} kg/m³`];
  if (c.psd) parts.push(`PSD ${c.psd.kind}`);
  if (c.contact) parts.push(c.contact.model === "hertz_mindlin" ? "Hertz-Mindlin" : "linear contact");
  const source = card.provenance?.source;
  if (source) parts.push(source === "calibration" ? `calibrated (${(card.provenance.calibration_id || "").slice(0, 8)})` : source);
  return parts.join(" · ");
}

function deleteButton(label, path, what) {
  // two presses: "delete", then "really delete?" within five seconds
  const button = el("button", { type: "button", class: "delete", "aria-label": `delete ${what}` }, "delete");
  let timer = null;
  button.addEventListener("click", async () => {
    if (!button.dataset.armed) {
      button.dataset.armed = "1";
      button.textContent = "really delete?";
      timer = setTimeout(() => { delete button.dataset.armed; button.textContent = "delete"; }, 5000);
      return;
    }
    clearTimeout(timer);
    let said = `deleted ${label}`;
    try {
      await api(path, { method: "DELETE" });
      if ($("library-open").dataset.path === path) $("library-open").hidden = true;
    } catch (error) {
      if (authFailed(error)) said = "";
      else said = `Could not delete ${label}: ${error.message}`;
    }
    await loadLibrary();  // the list as it now is, then the message
    if (said) $("library-message").textContent = said;
  });
  return button;
}

async function openInLibrary(title, path) {
  try {
    const body = await apiJson(path);
    $("library-open-title").textContent = title;
    $("library-open-body").textContent = JSON.stringify(body, null, 2);
    $("library-open").dataset.path = path;
    $("library-open").hidden = false;
  } catch (error) {
    if (!authFailed(error)) $("library-message").textContent = `Could not open ${title}: ${error.message}`;
  }
}

function renderLibrary(cards, geometries) {
  $("materials").tBodies[0].replaceChildren(...cards.map((card) => {
    const open = el("button", { type: "button", class: "open" }, "open");
    open.addEventListener("click", () => openInLibrary(`material card ${card.name}`, card.links.self));
    const use = el("button", { type: "button", class: "use" }, "use in the form");
    use.addEventListener("click", () => {
      $("d-material-source").value = "card";
      $("d-card").value = card.id;
      designChanged();
      $("d-card").focus();
    });
    return el("tr", { dataset: { id: card.id } }, el("td", {}, card.name), el("td", {}, el("code", { title: card.id }, card.id.slice(0, 8))),
      el("td", {}, cardSummary(card)), el("td", {}, created(card.created_at)),
      el("td", { class: "actions" }, open, use, deleteButton(`card ${card.name}`, card.links.self, `card ${card.name}`)));
  }));
  $("materials-empty").hidden = cards.length > 0;
  $("geometries").tBodies[0].replaceChildren(...geometries.map((g) => {
    const open = el("button", { type: "button", class: "open" }, "open");
    open.addEventListener("click", () => openInLibrary(`geometry ${g.name}`, g.links.self));
    const box = g.bounding_box_m || {};
    const size = box.min && box.max ? box.max.map((hi, i) => num(hi - box.min[i], 3)).join(" × ") : "";
    return el("tr", { dataset: { id: g.id } }, el("td", {}, g.name), el("td", {}, el("code", { title: g.id }, g.id.slice(0, 8))),
      el("td", {}, `${g.triangle_count} triangles${size ? `, ${size} m` : ""}`), el("td", {}, created(g.created_at)),
      el("td", { class: "actions" }, open, useGeometryButton(g), download("stl", g.links.stl, `${g.name}.stl`),
        deleteButton(`geometry ${g.name}`, g.links.self, `geometry ${g.name}`)));
  }));
  $("geometries-empty").hidden = geometries.length > 0;
  geometryList = geometries;
  refreshStoredChoices();
  const chosen = $("d-card").value;
  $("d-card").replaceChildren(...cards.map((c) => el("option", { value: c.id }, `${c.name} (${c.id.slice(0, 8)})`)));
  if (cards.some((c) => c.id === chosen)) $("d-card").value = chosen;
  designChanged();
}

// ---- calibrating from a lab test (the design form's case) -------------------------------------

let calibrationTimer = null;
let calibrationId = null;
let calibrationResult = null;
let calibrationPlotUrls = [];

const UNKNOWN_FIELDS = /(friction|restitution|modulus_pa|poisson_ratio|stiffness_n_m|damping_n_s_m|density_kg_m3)$/;

function unknownPaths(body) {
  // the numeric fields of the case a calibration may estimate: its material's
  return Object.entries(flatten(body)).filter(([path, value]) => typeof value === "number"
    && (path.startsWith("scene.contact.") || path.startsWith("scene.material.")) && UNKNOWN_FIELDS.test(path))
    .map(([path]) => path);
}

// -- a joint calibration: several experiments, each a scene (the designed case, a copy of it,
//    a preset) with its own measurements

let presetNames = [];
const presetBodies = new Map();  // preset name -> its request body (GET /v1/presets/{name}), once loaded
const presetLoading = new Set();
let experimentUid = 0;

// the observables a kind offers (kind_observables in api_schemas/calibration.py; the API lists them on a refusal)
const KIND_OBSERVABLES = {
  column_collapse: ["runout_m", "front_m", "toe_m", "deposit_height_at_back_wall_m", "collapse_time_s"],
  cylinder_lift: ["angle_of_repose_deg", "runout_radius_m", "edge_radius_m", "final_height_m", "bulk_density_kg_m3"],
  hopper_discharge: ["mass_flow_kg_s", "time_to_empty_s", "bulk_density_kg_m3"],
  rotating_drum: ["dynamic_angle_deg", "torque_n_m"],
};

function observablesOf(body) {
  const scene = body?.scene || {};
  const kind = scene.kind || "column_collapse";
  if (kind !== "equipment") return KIND_OBSERVABLES[kind] || [];
  return [...(scene.measuring_planes || []).map((p) => `planes.${p.name}.mass_flow_kg_s`),
          ...(scene.walls || []).map((w) => `walls.${w.name}.mean_force_n`), ...(scene.runout ? ["runout.final_m"] : [])];
}

function calibrationScene(body) {
  // a request as a calibration's experiment: its seeds, companion and metadata are the calibration's
  const scene = JSON.parse(JSON.stringify(body));
  delete scene.labels;
  delete scene.notify;
  if (scene.run) { delete scene.run.seeds; delete scene.run.companion_run; }
  return scene;
}

function experimentScene(exp) {
  const source = exp.querySelector(".exp-source").value;
  if (source === "form") return calibrationScene(designBody());
  if (source === "copy") return exp.copy || null;
  const name = source.replace(/^preset:/, "");
  if (presetBodies.has(name)) return calibrationScene(presetBodies.get(name));
  if (!presetLoading.has(name)) {
    presetLoading.add(name);
    apiJson(`/v1/presets/${encodeURIComponent(name)}`).then((body) => { presetBodies.set(name, body); calibrationChanged(); })
      .catch((error) => { if (!authFailed(error)) $("cal-message").textContent = `Could not load preset ${name}: ${error.message}`; })
      .finally(() => presetLoading.delete(name));
  }
  return null;
}

function experimentSources(exp) {
  const select = exp.querySelector(".exp-source");
  const chosen = select.dataset.initial || select.value;  // the first choice, until it can be made (the presets listed)
  const options = [el("option", { value: "form" }, "the designed case, as it is now")];
  if (exp.copy) options.push(el("option", { value: "copy" }, `the copy of the designed case taken ${exp.copyTaken}`));
  options.push(...presetNames.map((name) => el("option", { value: `preset:${name}` }, `preset ${name}`)));
  select.replaceChildren(...options);
  const there = [...select.options].some((o) => o.value === chosen);
  select.value = there ? chosen : "form";
  if (there) delete select.dataset.initial;
}

function experimentPaths() {
  [...$("cal-experiments").children].forEach((exp, i) => {
    exp.querySelector("legend").textContent = `experiment ${i + 1}`;
    for (const input of exp.querySelectorAll("[data-field]")) input.dataset.path = `experiments[${i}].${input.dataset.field}`;
    exp.querySelector(".exp-source").dataset.path = `experiments[${i}].scene`;
  });
}

function addExperiment({ name = "", source = "form", measurements = [], seeds = "" } = {}) {
  const n = ++experimentUid;
  const exp = el("fieldset", { class: "experiment", dataset: { uid: String(n) } });
  const nameInput = el("input", { id: `cal-exp-${n}-name`, type: "text", maxlength: "64", "data-field": "name" });
  nameInput.value = name || `test${n}`;
  const sourceSelect = el("select", { id: `cal-exp-${n}-source`, class: "exp-source", dataset: { initial: source } });
  sourceSelect.addEventListener("change", () => delete sourceSelect.dataset.initial);
  const copy = el("button", { type: "button", class: "exp-copy" }, "copy the designed case into it");
  copy.addEventListener("click", () => {
    exp.copy = calibrationScene(designBody());
    exp.copyTaken = new Date().toLocaleTimeString(undefined, { hour: "2-digit", minute: "2-digit", second: "2-digit", hour12: false });
    experimentSources(exp);
    sourceSelect.value = "copy";
    calibrationChanged();
  });
  const seedsInput = el("input", { id: `cal-exp-${n}-seeds`, type: "number", step: "1", placeholder: "as all",
                                   "data-field": "seeds_per_point" });
  seedsInput.value = seeds;
  const drop = el("button", { type: "button", class: "exp-remove", "aria-label": `remove experiment ${n}` }, "remove");
  drop.addEventListener("click", () => { exp.remove(); experimentPaths(); calibrationChanged(); });
  const listId = `cal-exp-${n}-observables`;
  const rows = [0, 1, 2].map((k) => {
    const m = measurements[k] || {};
    const observable = el("input", { id: `cal-exp-${n}-observable-${k}`, type: "text", list: listId, class: "exp-observable",
                                     "aria-label": `experiment ${n} measured observable ${k + 1}`, "data-field": `measurements[${k}].observable` });
    observable.value = m.observable || "";
    const value = el("input", { id: `cal-exp-${n}-value-${k}`, type: "number", step: "any", "aria-label": `experiment ${n} measured value ${k + 1}`,
                                "data-field": `measurements[${k}].value` });
    value.value = m.value ?? "";
    const sigma = el("input", { id: `cal-exp-${n}-sigma-${k}`, type: "number", step: "any", "aria-label": `experiment ${n} uncertainty ${k + 1}`,
                                "data-field": `measurements[${k}].sigma` });
    sigma.value = m.sigma ?? "";
    const repeats = el("input", { id: `cal-exp-${n}-repeats-${k}`, type: "number", step: "1", min: "1", placeholder: "1",
                                  "aria-label": `experiment ${n} lab tests averaged ${k + 1}`, "data-field": `measurements[${k}].repeats` });
    repeats.value = m.repeats ?? "";
    return el("tr", {}, el("td", {}, observable), el("td", {}, value), el("td", {}, sigma), el("td", {}, repeats));
  });
  exp.append(el("legend", {}, "experiment"),
    el("div", { class: "row" }, el("label", { for: nameInput.id }, "name"), nameInput,
      el("label", { for: sourceSelect.id }, "scene"), sourceSelect, copy, drop),
    el("table", { class: "properties" }, el("thead", {}, el("tr", {}, el("th", { scope: "col" }, "observable (blank: none)"),
      el("th", { scope: "col" }, "value"), el("th", { scope: "col" }, "uncertainty σ"),
      el("th", { scope: "col", title: "the value is the mean of this many lab tests (blank: one)" }, "tests averaged"))),
      el("tbody", {}, ...rows)),
    el("div", { class: "row" }, el("label", { for: seedsInput.id }, "seeds a point"), seedsInput,
      el("span", { class: "hint exp-kind" })),
    el("datalist", { id: listId }));
  $("cal-experiments").append(exp);
  experimentSources(exp);
  experimentPaths();
  return exp;
}

function experimentsOfForm() {
  return [...$("cal-experiments").children].map((exp) => {
    const scene = experimentScene(exp);
    const list = exp.querySelector("datalist");
    const offered = scene ? observablesOf(scene) : [];
    if (list.dataset.offered !== offered.join(" ")) {
      list.dataset.offered = offered.join(" ");
      list.replaceChildren(...offered.map((o) => el("option", { value: o })));
    }
    exp.querySelector(".exp-kind").textContent = scene ? `scene kind: ${(scene.scene?.kind || "column_collapse").replace("_", " ")}`
      : "(its scene is loading)";
    const measurements = [0, 1, 2].filter((k) => exp.querySelector(`[data-field="measurements[${k}].observable"]`).value.trim())
      .map((k) => compact({
        observable: exp.querySelector(`[data-field="measurements[${k}].observable"]`).value.trim(),
        value: fieldValue(exp.querySelector(`[data-field="measurements[${k}].value"]`)),
        sigma: fieldValue(exp.querySelector(`[data-field="measurements[${k}].sigma"]`)),
        repeats: fieldValue(exp.querySelector(`[data-field="measurements[${k}].repeats"]`)),
      }));
    return { name: exp.querySelector('[data-field="name"]').value.trim(), scene, measurements,
             seeds_per_point: fieldValue(exp.querySelector('[data-field="seeds_per_point"]')) };
  });
}

function storeCardOfForm() {
  if (!$("cal-store").checked) return undefined;
  const labels = parseLabels($("cal-store-labels").value);
  const card = {};
  if ($("cal-store-name").value.trim()) card.name = $("cal-store-name").value.trim();
  if (Object.keys(labels).length) card.labels = labels;
  return card;  // {} stores it under the calibration's own name
}

function joint() { return $("cal-mode").value === "joint"; }

function showCalibrationMode() {
  const many = joint();
  $("cal-joint").hidden = !many;
  $("cal-single-measured").hidden = many;
  if (many && !$("cal-experiments").children.length) {
    // a start: the designed case with the form's first measurement, and a heap test
    addExperiment({ name: "case", source: "form", measurements: [{ observable: $("cal-observable-0").value,
      value: $("cal-value-0").value, sigma: $("cal-sigma-0").value }] });
    addExperiment({ name: "heap", source: "preset:heap-lift-a1", measurements: [{ observable: "angle_of_repose_deg", value: "30", sigma: "1" }] });
  }
}

function fillUnknownChoices(bodies) {
  // the fields every experiment's scene has (one scene: the designed case)
  const lists = bodies.filter(Boolean).map(unknownPaths);
  const paths = lists.length ? lists[0].filter((p) => lists.every((l) => l.includes(p))) : [];
  const form = $("calibrate-form");
  if (form.dataset.paths === paths.join(" ")) return;  // the same choices: an open list stays open
  form.dataset.paths = paths.join(" ");
  document.querySelectorAll("#calibrate-form .cal-path").forEach((select, i) => {
    const previous = select.value;
    const options = [...(i ? [el("option", { value: "" }, "(none)")] : []), ...paths.map((p) => el("option", { value: p }, p))];
    select.replaceChildren(...options);
    const preferred = paths.find((p) => /sliding_friction$|tangential\.friction$/.test(p)) || paths[0] || "";
    select.value = paths.includes(previous) ? previous : (i === 0 ? preferred : "");
  });
}

function calibrationBody() {
  const many = joint();
  const experiments = many ? experimentsOfForm() : null;
  const scene = many ? null : calibrationScene(designBody());  // the calibration chooses the seeds
  fillUnknownChoices(many ? experiments.map((e) => e.scene) : [scene]);
  const parameters = [0, 1, 2].filter((i) => $(`cal-path-${i}`).value).map((i) => compact({
    path: $(`cal-path-${i}`).value, min: val(`cal-min-${i}`), max: val(`cal-max-${i}`), scale: $(`cal-scale-${i}`).value,
  }));
  const measurements = [0, 1].filter((i) => $(`cal-observable-${i}`).value).map((i) => compact({
    observable: $(`cal-observable-${i}`).value, value: val(`cal-value-${i}`), sigma: val(`cal-sigma-${i}`),
  }));
  const body = compact({ ...(many ? {} : { scene, measurements }), parameters, seeds_per_point: val("cal-seeds"),
                         budget: { max_runs: val("cal-max-runs"), confirmation_runs: val("cal-confirmation") },
                         labels: labelsOfForm() });
  if (many) {  // the scenes as they are (a preset's body untouched), each experiment's blanks left out
    const listed = experiments.map((e) => {
      const out = { name: e.name, scene: e.scene || undefined, measurements: e.measurements };
      if (e.seeds_per_point !== undefined) out.seeds_per_point = e.seeds_per_point;
      if (!out.scene) delete out.scene;
      return out;
    });
    body.experiments = listed;
  }
  const store = storeCardOfForm();
  if (store) body.store_card = store;
  return body;
}

function calibrationChanged() {
  showCalibrationMode();
  const body = calibrationBody();
  $("cal-body").textContent = JSON.stringify(body, null, 2);
  return body;
}

function showCalibrationProblems(error) {
  const box = $("cal-problems");
  for (const note of document.querySelectorAll("#calibrate-form .field-error")) note.remove();
  if (!error) { box.hidden = true; box.replaceChildren(); return; }
  const problem = error.problem || {};
  const items = (problem.errors || []).map((e) => {
    const field = e.field || "";
    const input = [...document.querySelectorAll("#calibrate-form [data-path]")]
      .filter((i) => field === i.dataset.path || field.startsWith(`${i.dataset.path}.`))
      .sort((a, b) => b.dataset.path.length - a.dataset.path.length)[0];
    if (input) input.after(el("span", { class: "field-error", dataset: { field } }, `${field}: ${e.message || e.type}`));
    return el("li", { dataset: { field } }, el("code", {}, field), `: ${e.message || e.type || ""}`);
  });
  box.replaceChildren(el("p", {}, problem.title ? `${problem.title}: ${problem.detail || ""}` : error.message),
    ...(items.length ? [el("ul", {}, ...items)] : []));
  box.hidden = false;
}

async function submitCalibration(event) {
  event.preventDefault();
  const message = $("cal-message");
  message.className = "";
  message.textContent = "";
  const body = calibrationChanged();
  try {
    const calibration = await apiJson("/v1/calibrations", {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
    });
    message.textContent = `submitted calibration ${calibration.id.slice(0, 8)}`;
    showCalibrationProblems(null);
    watchCalibration(calibration.id);
    refresh();
  } catch (error) {
    message.className = "error";
    message.textContent = error.problem?.title ? `refused: ${error.problem.title}` : error.message;
    if (!authFailed(error)) showCalibrationProblems(error);
  }
}

function watchCalibration(id) {
  clearTimeout(calibrationTimer);
  calibrationId = id;
  calibrationResult = null;
  for (const url of calibrationPlotUrls) URL.revokeObjectURL(url);
  calibrationPlotUrls = [];
  $("cal-watch").hidden = false;
  $("cal-id").textContent = id.slice(0, 8);
  for (const node of [$("cal-rounds"), $("cal-posterior").tBodies[0], $("cal-rounds-posterior").tBodies[0], $("cal-plots"),
    $("cal-warnings")]) node.replaceChildren();
  $("cal-posterior").hidden = true;
  $("cal-by-round").hidden = true;
  for (const id of ["cal-correlation", "cal-experiment-reports", "cal-next", "cal-stored"]) $(id).hidden = true;
  $("cal-card").hidden = true;
  $("cal-stop").textContent = "";
  pollCalibration();
}

async function pollCalibration() {
  const id = calibrationId;
  try {
    const calibration = await apiJson(`/v1/calibrations/${encodeURIComponent(id)}`);
    if (id !== calibrationId) return;
    $("cal-state").replaceWith(Object.assign(stateBadge(calibration.state), { id: "cal-state" }));
    $("cal-watch").dataset.state = calibration.state;
    const p = calibration.progress || {};
    $("cal-progress").textContent = `${p.jobs_succeeded ?? 0} of ${p.jobs_total ?? 0} runs done so far`
      + (calibration.error ? ` · ${errorText(calibration.error)}` : "");
    // the design points of each round so far: where the posterior is being looked for
    const rounds = new Map();
    for (const job of calibration.jobs || []) {
      const key = `${job.role === "confirmation" ? "confirmation" : `round ${job.round ?? 0}`}`;
      if (!rounds.has(key)) rounds.set(key, { points: new Map(), done: 0, total: 0 });
      const round = rounds.get(key);
      round.total += 1;
      if (job.state === "succeeded") round.done += 1;
      round.points.set(job.point, Object.entries(job.values || {}).map(([k, v]) => `${k.split(".").pop()} = ${num(v)}`).join(", "));
    }
    $("cal-rounds").replaceChildren(...[...rounds].map(([key, r]) => el("li", {},
      `${key}: ${r.done}/${r.total} runs at ${[...r.points.values()].join("; ")}`)));
    renderPosteriorRounds(calibration.posterior);
    if (ACTIVE.has(calibration.state)) { calibrationTimer = setTimeout(pollCalibration, POLL_ACTIVE_MS); return; }
    if (calibration.state === "succeeded") await showCalibrationResult(calibration);
  } catch (error) {
    if (!authFailed(error)) $("cal-progress").textContent = `Could not read calibration ${id.slice(0, 8)}: ${error.message}`;
  }
}

function intervalBar(p) {
  // the 95 % and 68 % intervals and the median within the prior's range (log-scaled on a log prior)
  const log = p.scale === "log" && p.min > 0;
  const at = (v) => {
    const [lo, hi, x] = log ? [Math.log(p.min), Math.log(p.max), Math.log(Math.max(v, p.min))] : [p.min, p.max, v];
    return 2 + 196 * Math.min(1, Math.max(0, (x - lo) / ((hi - lo) || 1)));
  };
  const line = (cls, [a, b]) => svgEl("line", { class: cls, x1: at(a), x2: at(b), y1: 6, y2: 6 });
  return svgEl("svg", { viewBox: "0 0 200 12", role: "img", "aria-label": `${num(p.interval_95[0])} to ${num(p.interval_95[1])}` },
    line("range", [p.min, p.max]), line("i95", p.interval_95), line("i68", p.interval_68),
    svgEl("circle", { class: "median", cx: at(p.estimate), cy: 6, r: 2.5 }));
}

function renderPosteriorRounds(posterior) {
  // the posterior after each ended design round (the calibration resource's `posterior`): the intervals narrowing
  const rounds = posterior?.rounds || [];
  $("cal-by-round").hidden = !rounds.length;
  const rows = [];
  for (const [j, first] of (rounds[0]?.parameters || []).entries()) {
    for (const r of rounds) {
      const p = r.parameters[j];
      rows.push(el("tr", { dataset: { path: first.path, round: r.round } },
        el("td", {}, el("code", {}, p.path.split(".").slice(-2).join("."))), el("td", {}, String(r.round)),
        el("td", {}, String(r.runs)), el("td", { class: "estimate" }, num(p.estimate, 4)),
        el("td", {}, `${num(p.interval_68[0], 3)} … ${num(p.interval_68[1], 3)}`),
        el("td", { class: "i95" }, `${num(p.interval_95[0], 3)} … ${num(p.interval_95[1], 3)}`), el("td", {}, intervalBar(p))));
    }
  }
  $("cal-rounds-posterior").tBodies[0].replaceChildren(...rows);
}

async function showCalibrationResult(calibration) {
  renderCalibrationResult(calibration, await apiJson(calibration.links.result));
}

function renderCalibrationReports(result) {
  // what each experiment tells about each unknown (sensitivity, shrink alone), the ridges, the next measurement
  const paths = result.parameters.map((p) => p.path);
  const short = (path) => path.split(".").slice(-2).join(".");
  const ridges = (result.correlation || []).filter((c) => c.ridge);
  $("cal-correlation").textContent = ridges.length ? `not identifiable apart: ${ridges.map((c) =>
    `${c.parameters.map(short).join(" and ")} (correlation ${num(c.coefficient, 2)}): the measurements fix a combination of them`).join("; ")}`
    : "";
  $("cal-correlation").hidden = !ridges.length;
  const reports = result.experiments || [];
  $("cal-reports").tHead.replaceChildren(el("tr", {}, el("th", { scope: "col" }, "experiment"), el("th", { scope: "col" }, "runs"),
    ...paths.map((p) => el("th", { scope: "col", title: p }, `${short(p)}: sensitivity · shrink alone`)),
    el("th", { scope: "col" }, "measured against the calibrated model")));
  $("cal-reports").tBodies[0].replaceChildren(...reports.map((r) => el("tr", { dataset: { experiment: r.name } },
    el("td", {}, `${r.name} (${r.kind.replace("_", " ")})`), el("td", {}, `${r.runs}${r.failed_runs ? `, ${r.failed_runs} failed` : ""}`),
    ...paths.map((p) => el("td", {}, `${num(r.sensitivity?.[p], 2)} · ${r.shrink_alone?.[p] === undefined ? "–"
      : `${Math.round(100 * r.shrink_alone[p])} %`}`)),
    el("td", {}, (r.measurements || []).map((m) => `${m.observable} ${typeof m.value === "number" ? num(m.value) : "profile"}`
      + (typeof m.predicted === "number" ? ` vs ${num(m.predicted)} ± ${num(1.96 * m.predicted_sigma, 2)}` : "")
      + (typeof m.z === "number" ? ` (z ${num(m.z, 2)})` : "")).join("; ")))));
  $("cal-experiment-reports").hidden = !reports.length;
  const next = result.next_measurement;
  $("cal-next").hidden = !next;
  $("cal-next").textContent = next ? `Measure next: repeat ${next.experiment} (a ${next.kind.replace("_", " ")} test): it shrinks the widest interval, `
    + `${next.widest_parameter}'s, most per CPU-second (${next.options.map((o) => `${o.experiment}: ${Math.round(100 * o.shrink)} %`
      + (o.cpu_s_per_run ? ` for ${seconds(o.cpu_s_per_run)} a run` : "")).join(", ")}).` : "";
}

function renderCalibrationResult(calibration, result) {
  calibrationResult = result;
  $("cal-posterior").tBodies[0].replaceChildren(...result.parameters.map((p) => el("tr", { dataset: { path: p.path } },
    el("td", {}, el("code", {}, p.path)), el("td", { class: "estimate" }, num(p.estimate, 4)),
    el("td", {}, `${num(p.interval_68[0], 3)} … ${num(p.interval_68[1], 3)}`),
    el("td", {}, `${num(p.interval_95[0], 3)} … ${num(p.interval_95[1], 3)}`))));
  $("cal-posterior").hidden = false;
  $("cal-stop").textContent = `stopped: ${result.stop_reason} after ${result.rounds} round${result.rounds === 1 ? "" : "s"}`
    + `, ${result.runs.length} runs`;
  const warnings = result.warnings || [];
  $("cal-warnings").replaceChildren(...warnings.map((w) => el("li", {}, w)));
  $("cal-warnings").hidden = !warnings.length;
  const plots = Object.entries(calibration.links.plots || {}).map(([name, path]) => {
    const img = el("img", { alt: name, dataset: { plot: name } });
    api(path).then((r) => r.blob()).then((blob) => {
      const url = URL.createObjectURL(blob);
      calibrationPlotUrls.push(url);
      img.src = url;
    }).catch(() => img.replaceWith(el("p", { class: "error" }, `${name}: not loaded`)));
    return el("figure", {}, img, el("figcaption", {}, name));
  });
  $("cal-plots").replaceChildren(...plots);
  renderCalibrationReports(result);
  const card = result.material_card;
  const stored = card?.id;
  $("cal-stored").hidden = !stored;
  $("cal-stored").textContent = stored ? `The calibrated material is stored as card ${card.name} (${card.id.slice(0, 8)}).` : "";
  if (stored) loadLibrary();
  if (card && !stored) {
    $("cal-card").hidden = false;
    $("cal-card-name").value = $("cal-card-name").value || card.name;
  }
}

async function saveCalibratedCard() {
  const card = calibrationResult?.material_card;
  const message = $("cal-card-message");
  message.className = "";
  if (!card) return;
  const body = { ...card.content, name: $("cal-card-name").value.trim() || card.name, provenance: card.provenance };
  await postCard(body, message);
}

function wireCalibration() {
  const form = $("calibrate-form");
  form.addEventListener("input", calibrationChanged);
  form.addEventListener("change", calibrationChanged);
  form.addEventListener("submit", submitCalibration);
  $("cal-save-card").addEventListener("click", saveCalibratedCard);
  $("cal-experiment-add").addEventListener("click", () => {
    addExperiment({ name: `test${$("cal-experiments").children.length + 1}` });
    calibrationChanged();
  });
}

// ---- wiring -----------------------------------------------------------------------------

function start() {
  say("");
  refresh();
  loadPresets();
  loadLibrary();
  designChanged();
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
    compareIds.clear();
    closeSweepPoints();
    $("compare-section").hidden = true;
    materialCards = [];
    renderLibrary([], []);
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
  $("job-labels-form").addEventListener("submit", saveLabels);
  wireDesign();
  wireCalibration();
  $("compare").addEventListener("click", compareTicked);
  $("sweep-points-compare").addEventListener("click", compareTicked);
  $("sweep-points-close").addEventListener("click", closeSweepPoints);
  $("compare-close").addEventListener("click", () => { $("compare-section").hidden = true; });
  $("library-refresh").addEventListener("click", loadLibrary);
  if (apiKey()) {
    $("key").placeholder = "a key is set for this session";
    start();
  } else {
    // no call without a key (a service in anonymous mode: "Use key" with the field empty)
    say("Paste an API key to see your jobs.");
    designChanged();
  }
});
