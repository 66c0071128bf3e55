// flexswim's web page: submit a job, watch the job list, read one job. Everything comes from this
// service's REST API (the form from /openapi.json, so its fields, units, ranges and defaults are the
// parameter schema's); the page keeps no state of its own but the API key, in local storage.

const KEY_STORE = "flexswim-api-key";
const ACTIVE = new Set(["queued", "running"]);
const MAX_STREAMS = 4; // event streams the job list keeps open (browsers allow 6 connections a host)
const LIST_REFRESH_MS = 4000;

// ---------------------------------------------------------------------------------------------
// DOM and API helpers

function h(tag, props = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(props)) {
    if (v === null || v === undefined || v === false) continue;
    if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else if (k === "text") e.textContent = v;
    else if (v === true) e.setAttribute(k, "");
    else e.setAttribute(k, String(v));
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined || c === false) continue;
    e.append(c instanceof Node ? c : String(c));
  }
  return e;
}

const byId = (id) => document.getElementById(id);

class KeyRefused extends Error {}

function apiKey() {
  return localStorage.getItem(KEY_STORE) || "";
}

function withKey(headers = {}) {
  const key = apiKey();
  return key ? { ...headers, "X-API-Key": key } : headers;
}

// fetch with the caller's key; a 401 shows the key bar with the service's reason and throws.
async function api(path, options = {}) {
  const response = await fetch(path, { ...options, headers: withKey(options.headers) });
  if (response.status === 401) {
    showKeyBar(await problemDetail(response));
    throw new KeyRefused("API key refused");
  }
  return response;
}

async function problemDetail(response) {
  try {
    const problem = await response.json();
    return problem.detail || response.statusText;
  } catch {
    return response.statusText;
  }
}

async function apiJson(path, options = {}) {
  const response = await api(path, options);
  if (!response.ok) throw new Error(`${path}: ${await problemDetail(response)}`);
  return response.json();
}

// An object URL of a resource fetched with the key (an <img> or a link cannot send a header).
async function blobUrl(path) {
  const response = await api(path);
  if (!response.ok) throw new Error(`${path}: ${await problemDetail(response)}`);
  return URL.createObjectURL(await response.blob());
}

// A download link: a plain link without a key, fetched with the key when one is set.
function download(path, label, filename) {
  const a = h("a", { href: path, download: filename }, label);
  a.addEventListener("click", async (event) => {
    if (!apiKey()) return;
    event.preventDefault();
    const url = await blobUrl(path);
    const tmp = h("a", { href: url, download: filename });
    document.body.append(tmp);
    tmp.click();
    tmp.remove();
    setTimeout(() => URL.revokeObjectURL(url), 60000);
  });
  return a;
}

function fmt(x) {
  if (x === null || x === undefined) return "—";
  if (typeof x === "boolean") return x ? "yes" : "no";
  if (typeof x !== "number") return String(x);
  if (x === 0) return "0";
  const a = Math.abs(x);
  if (a >= 1e-3 && a < 1e6) return String(Number(x.toPrecision(5)));
  return x.toExponential(4).replace(/\.?0+e/, "e");
}

function age(iso) {
  const s = Math.max(0, (Date.now() - Date.parse(iso)) / 1000);
  if (s < 60) return `${Math.round(s)} s ago`;
  if (s < 3600) return `${Math.round(s / 60)} min ago`;
  if (s < 86400) return `${Math.round(s / 3600)} h ago`;
  return `${Math.round(s / 86400)} d ago`;
}

function percent(progress) {
  return `${Math.floor(100 * (progress || 0))} %`;
}

// ---------------------------------------------------------------------------------------------
// Server-sent events through fetch (EventSource cannot send the API key header)

async function watchEvents(jobId, onEvent, signal) {
  const response = await api(`/v1/jobs/${encodeURIComponent(jobId)}/events`, {
    signal,
    headers: { Accept: "text/event-stream" },
  });
  if (!response.ok) throw new Error(await problemDetail(response));
  const reader = response.body.pipeThrough(new TextDecoderStream()).getReader();
  let buffer = "";
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return;
    buffer += value;
    let end;
    while ((end = buffer.indexOf("\n\n")) >= 0) {
      const frame = buffer.slice(0, end);
      buffer = buffer.slice(end + 2);
      let event = "message";
      let data = "";
      for (const line of frame.split("\n")) {
        if (line.startsWith("event:")) event = line.slice(6).trim();
        else if (line.startsWith("data:")) data += line.slice(5).trim();
      }
      if (data) onEvent(event, JSON.parse(data));
    }
  }
}

// ---------------------------------------------------------------------------------------------
// The API key bar

function showKeyBar(reason) {
  const bar = byId("keybar");
  bar.hidden = false;
  byId("key-status").textContent = apiKey()
    ? `The service refused this key (${reason}).`
    : `This service needs an API key (${reason}).`;
  if (!bar.dataset.focused) {
    bar.dataset.focused = "1";
    byId("api-key").focus();
  }
}

function setUpKeyBar() {
  const bar = byId("keybar");
  bar.addEventListener("submit", (event) => {
    event.preventDefault();
    localStorage.setItem(KEY_STORE, byId("api-key").value.trim());
    location.reload();
  });
  byId("forget-key").addEventListener("click", () => {
    localStorage.removeItem(KEY_STORE);
    location.reload();
  });
  if (apiKey()) {
    bar.hidden = false;
    byId("key-status").textContent = "Using the API key kept by this browser.";
  }
}

// ---------------------------------------------------------------------------------------------
// The form, generated from the parameter schema (the OpenAPI document's components)

function deref(schema, schemas) {
  return schema.$ref ? schemas[schema.$ref.split("/").pop()] : schema;
}

function numberPart(prop) {
  return prop.anyOf ? prop.anyOf.find((s) => s.type !== "null") || prop : prop;
}

function rangeText(prop) {
  const p = numberPart(prop);
  const lo = p.minimum ?? p.ge;
  const loOpen = p.exclusiveMinimum ?? p.gt;
  const hi = p.maximum ?? p.le;
  const hiOpen = p.exclusiveMaximum ?? p.lt;
  const parts = [];
  if (lo !== undefined) parts.push(`≥ ${fmt(lo)}`);
  if (loOpen !== undefined) parts.push(`> ${fmt(loOpen)}`);
  if (hi !== undefined) parts.push(`≤ ${fmt(hi)}`);
  if (hiOpen !== undefined) parts.push(`< ${fmt(hiOpen)}`);
  return parts.join(" and ");
}

function fieldKind(prop) {
  const p = numberPart(prop);
  if (prop.enum || p.enum) return "choice";
  if (p.type === "boolean") return "flag";
  if (p.type === "integer") return "integer";
  return "number";
}

function label(name) {
  return name.replaceAll("_", " ");
}

// One input with its label, unit, range, default, description and the slot for the service's message.
// ``key`` names its elements (f-KEY, h-KEY, e-KEY): the path, or for a union's variant other than the
// first, the path with the variant's name (gait.heave_pitch.frequency), so that ids stay unique.
function fieldRow(path, name, prop, key = path) {
  const id = `f-${key}`;
  const kind = fieldKind(prop);
  const unit = prop.unit && prop.unit !== "1" ? prop.unit : "";
  const nullable = Boolean(prop.anyOf && prop.anyOf.some((s) => s.type === "null"));
  const hint = [`default ${prop.default === undefined ? (nullable ? "none" : "—") : fmt(prop.default)}`];
  if (kind === "number" || kind === "integer") hint.push(`allowed ${rangeText(prop)}`);
  let input;
  if (kind === "choice") {
    const values = prop.enum || numberPart(prop).enum;
    input = h("select", { id, name: path }, values.map((v) => h("option", { value: v, selected: v === prop.default }, v)));
  } else if (kind === "flag") {
    input = h("input", { id, name: path, type: "checkbox", checked: prop.default === true });
  } else {
    input = h("input", {
      id,
      name: path,
      type: "text",
      inputmode: kind === "integer" ? "numeric" : "decimal",
      value: prop.default === undefined || prop.default === null ? "" : String(prop.default),
      placeholder: nullable ? "none" : null,
      autocomplete: "off",
    });
  }
  input.dataset.kind = kind;
  input.setAttribute("aria-describedby", `h-${key} e-${key}`);
  return h(
    "div",
    { class: `field ${kind}` },
    h("label", { for: id }, label(name), unit ? h("span", { class: "unit" }, ` [${unit}]`) : null),
    input,
    h("p", { id: `h-${key}`, class: "hint" }, prop.description ? `${prop.description}. ` : "", `(${hint.join("; ")})`),
    h("p", { id: `e-${key}`, class: "error", role: "alert" }),
  );
}

function variantName(variant) {
  const t = variant.properties.type;
  return t.const ?? t.default;
}

// The sections a first user rarely changes start folded (a <details>); an error in one unfolds it.
const FOLDED = new Set(["body", "fluid", "numerics"]);

// A fieldset of the spec: its fields, or, for a union (gait, motion), a type selector and each
// variant's fields (only the chosen variant's are shown and sent).
function section(name, prop, schemas) {
  const variants = prop.oneOf ? prop.oneOf.map((s) => deref(s, schemas)) : [deref(prop, schemas)];
  const legend = h("legend", {}, label(name));
  const set = h("fieldset", { "data-section": name }, legend);
  const fieldsOf = (variant, i = 0) =>
    Object.entries(variant.properties)
      .filter(([field]) => field !== "type")
      .map(([field, p]) => fieldRow(`${name}.${field}`, field, p, i ? `${name}.${variantName(variant)}.${field}` : undefined));
  if (variants.length === 1) {
    set.append(...fieldsOf(variants[0]));
  } else {
    const names = variants.map(variantName);
    const select = h("select", { id: `f-${name}.type`, name: `${name}.type`, "aria-describedby": `e-${name}` },
      names.map((n) => h("option", { value: n }, n)));
    set.append(h("div", { class: "field choice" }, h("label", { for: select.id }, `${label(name)} type`), select));
    const groups = variants.map((v, i) =>
      h("div", { class: "variant", "data-variant": names[i], hidden: i !== 0 }, fieldsOf(v, i)));
    select.addEventListener("change", () => groups.forEach((g) => (g.hidden = g.dataset.variant !== select.value)));
    set.append(...groups);
  }
  set.append(h("p", { id: `e-${name}`, class: "error", role: "alert" }));
  if (!FOLDED.has(name)) return set;
  return h("details", { class: "more", id: `more-${name}` }, h("summary", {}, `${label(name)} (defaults: the paper's)`), set);
}

function readValue(input) {
  const kind = input.dataset.kind;
  if (kind === "flag") return input.checked;
  if (kind === "choice") return input.value;
  const text = input.value.trim();
  if (text === "") return undefined; // the schema's default
  const x = Number(text);
  return Number.isFinite(x) && /^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$/.test(text) ? x : text;
}

function collectSpec(form) {
  const spec = {};
  for (const set of form.querySelectorAll("fieldset[data-section]")) {
    const name = set.dataset.section;
    const part = {};
    const type = form.querySelector(`[name="${name}.type"]`);
    if (type) part.type = type.value;
    for (const input of set.querySelectorAll("input, select")) {
      if (input.name === `${name}.type` || input.closest(".variant[hidden]")) continue;
      const value = readValue(input);
      if (value !== undefined) part[input.name.slice(name.length + 1)] = value;
    }
    spec[name] = part;
  }
  return spec;
}

// The element key of a field path in the variant the form shows (see fieldRow).
function keyOf(form, path) {
  const [sectionName, ...rest] = path.split(".");
  const type = form.querySelector(`[name="${sectionName}.type"]`);
  const variant = type && type.selectedIndex > 0 ? type.value : null;
  return variant && rest.length && rest[0] !== variant ? `${sectionName}.${variant}.${rest.join(".")}` : path;
}

function clearErrors(form) {
  for (const e of form.querySelectorAll(".error")) e.textContent = "";
  for (const e of form.querySelectorAll("[aria-invalid]")) e.removeAttribute("aria-invalid");
}

// The service's messages, each beside its field (the longest field path the form has), the rest at
// the form's own slot; the first offending input gets the focus.
function showProblem(form, problem, prefix, fallbackId) {
  const errors = problem.errors && problem.errors.length ? problem.errors : [{ field: "", message: problem.detail }];
  let first = null;
  const unplaced = [];
  for (const { field, message } of errors) {
    let path = field.startsWith(prefix) ? field.slice(prefix.length) : "";
    // A check of the whole spec (field "spec") names the field it is about first: "gait.amplitude = 0.9 m ...".
    const named = message.match(/^([a-z_]+\.[a-z_]+)\b/);
    if (!path && field === prefix.slice(0, -1) && named) path = named[1];
    let slot = null;
    while (path && !(slot = form.querySelector(`[id="e-${(path = keyOf(form, path))}"]`))) {
      path = path.includes(".") ? path.slice(0, path.lastIndexOf(".")) : "";
    }
    if (!slot) {
      unplaced.push(field ? `${field}: ${message}` : message);
      continue;
    }
    slot.textContent = slot.textContent ? `${slot.textContent} ${message}` : message;
    slot.closest("details")?.setAttribute("open", "");
    const input = form.querySelector(`[id="f-${path}"]`);
    if (input) {
      input.setAttribute("aria-invalid", "true");
      first = first || input;
    }
  }
  const slot = byId(fallbackId);
  slot.textContent = unplaced.length
    ? `The service refused the job: ${unplaced.join(" ")}`
    : `The service refused the job: ${errors.length === 1 ? "see the message at its field" : `see the ${errors.length} messages at their fields`}, marked in red.`;
  (first || slot).focus?.();
}

async function submit(form, body, prefix, fallbackId) {
  clearErrors(form);
  const button = form.querySelector("button[type=submit]");
  button.disabled = true;
  try {
    const response = await api("/v1/jobs", {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify(body),
    });
    if (response.status === 202) {
      const job = await response.json();
      location.assign(`/jobs/${encodeURIComponent(job.id)}`);
      return;
    }
    let problem;
    try {
      problem = await response.json();
    } catch {
      problem = { detail: `${response.status} ${response.statusText}` };
    }
    showProblem(form, problem, prefix, fallbackId);
  } catch (error) {
    if (!(error instanceof KeyRefused)) byId(fallbackId).textContent = String(error);
  } finally {
    button.disabled = false;
  }
}

function simulationForm(schemas) {
  const spec = schemas.Spec;
  const form = h(
    "form",
    { id: "simulation-form", novalidate: true, "aria-labelledby": "simulation-title" },
    h("h3", { id: "simulation-title" }, "A simulation"),
    h("p", { class: "muted" }, "Every field starts at its default (the paper's turbulent-regime swimmer); units in brackets."),
    Object.entries(spec.properties).map(([name, prop]) => section(name, prop, schemas)),
    h("div", { class: "field flag" },
      h("label", { for: "f-animate" }, "animate the wake"),
      h("input", { id: "f-animate", name: "animate", type: "checkbox", "aria-describedby": "h-animate" }),
      h("p", { id: "h-animate", class: "hint" }, schemas.SimulationJob.properties.animate.description)),
    h("p", { id: "e-form", class: "error", role: "alert", tabindex: "-1" }),
    h("button", { type: "submit" }, "Run simulation"),
  );
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    const body = { kind: "simulation", spec: collectSpec(form) };
    if (byId("f-animate").checked) body.animate = true;
    submit(form, body, "spec.", "e-form");
  });
  return form;
}

function presetForm(schemas, presets) {
  const job = schemas.PresetSweepJob.properties;
  const counts = Object.fromEntries(presets.map((p) => [p.name, p]));
  const options = job.preset.enum.map((name) =>
    h("option", { value: name }, `${name} (${counts[name]?.cases ?? "?"} cases; quick ${counts[name]?.quick_cases ?? "?"})`));
  const form = h(
    "form",
    { id: "preset-form", novalidate: true, "aria-labelledby": "preset-title" },
    h("h3", { id: "preset-title" }, "A preset sweep (the paper's studies)"),
    h("div", { class: "field choice" }, h("label", { for: "f-preset" }, "preset"),
      h("select", { id: "f-preset", name: "preset", "aria-describedby": "e-preset" }, options),
      h("p", { id: "e-preset", class: "error", role: "alert" })),
    h("div", { class: "field flag" },
      h("label", { for: "f-quick" }, "quick"),
      h("input", { id: "f-quick", name: "quick", type: "checkbox", "aria-describedby": "h-quick" }),
      h("p", { id: "h-quick", class: "hint" }, job.quick.description)),
    h("p", { id: "e-preset-form", class: "error", role: "alert", tabindex: "-1" }),
    h("button", { type: "submit" }, "Run sweep"),
  );
  form.addEventListener("submit", (event) => {
    event.preventDefault();
    const body = { kind: "sweep", preset: byId("f-preset").value, quick: byId("f-quick").checked };
    submit(form, body, "", "e-preset-form");
  });
  return form;
}

function fileForm() {
  const form = h(
    "form",
    { id: "file-form", novalidate: true, "aria-labelledby": "file-title" },
    h("h3", { id: "file-title" }, "From a spec file"),
    h("div", { class: "field" },
      h("label", { for: "f-file" }, "JSON file"),
      h("input", { id: "f-file", name: "file", type: "file", accept: ".json,application/json", "aria-describedby": "h-file e-file" }),
      h("p", { id: "h-file", class: "hint" },
        "A spec (as `flexswim simulate --spec` reads: one simulation), a list of specs (a sweep of those cases), or a whole job body with its \"kind\"."),
      h("p", { id: "e-file", class: "error", role: "alert", tabindex: "-1" })),
    h("button", { type: "submit" }, "Submit file"),
  );
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    clearErrors(form);
    const file = byId("f-file").files[0];
    if (!file) {
      byId("e-file").textContent = "Choose a JSON file first.";
      return;
    }
    let data;
    try {
      data = JSON.parse(await file.text());
    } catch (error) {
      byId("e-file").textContent = `${file.name} is not JSON: ${error.message}`;
      return;
    }
    let body;
    if (Array.isArray(data)) body = { kind: "sweep", cases: data };
    else if (data && typeof data === "object" && "kind" in data) body = data;
    else body = { kind: "simulation", spec: data };
    submit(form, body, "\u0000", "e-file"); // every message goes to the file's slot, with its field
  });
  return form;
}

// ---------------------------------------------------------------------------------------------
// The job list

function statusBadge(status) {
  return h("span", { class: `status ${status}` }, status);
}

function progressCell(job) {
  return h("span", { class: "progress-cell" },
    h("progress", { max: "1", value: String(job.progress ?? 0), "aria-label": `progress of job ${job.id}` }),
    h("span", { class: "pct" }, percent(job.progress)));
}

async function cancel(jobId, after) {
  const response = await api(`/v1/jobs/${encodeURIComponent(jobId)}/cancel`, { method: "POST" });
  if (!response.ok && response.status !== 409) alert(await problemDetail(response));
  after();
}

function jobRow(job, refresh) {
  const active = ACTIVE.has(job.status);
  return h("tr", { id: `job-${job.id}`, "data-status": job.status },
    h("td", {}, h("a", { href: `/jobs/${encodeURIComponent(job.id)}` }, job.id.slice(0, 12))),
    h("td", {}, job.kind),
    h("td", { class: "status-cell" }, statusBadge(job.status)),
    h("td", {}, progressCell(job)),
    h("td", { title: job.created_at }, age(job.created_at)),
    h("td", {}, active
      ? h("button", { type: "button", class: "small", "aria-label": `cancel job ${job.id}`, onclick: () => cancel(job.id, refresh) }, "Cancel")
      : ""),
  );
}

function jobList() {
  const body = h("tbody", {});
  const total = h("p", { class: "muted", role: "status" });
  const table = h("table", { class: "jobs" },
    h("caption", { class: "sr-only" }, "Your jobs, newest first"),
    h("thead", {}, h("tr", {}, ["Job", "Kind", "Status", "Progress", "Submitted", ""].map((c) => h("th", { scope: "col" }, c)))),
    body);
  const streams = new Map(); // job id -> AbortController
  let timer = null;

  function update(data) {
    const row = byId(`job-${data.id}`);
    if (!row) return;
    row.dataset.status = data.status;
    row.querySelector(".status-cell").replaceChildren(statusBadge(data.status));
    row.querySelector("progress").value = data.progress ?? 0;
    row.querySelector(".pct").textContent = percent(data.progress);
  }

  async function refresh() {
    clearTimeout(timer);
    let list;
    try {
      list = await apiJson("/v1/jobs?limit=25");
    } catch (error) {
      total.textContent = error instanceof KeyRefused ? "No jobs shown: the service needs a valid API key." : String(error);
      body.replaceChildren();
      return;
    }
    body.replaceChildren(...list.items.map((job) => jobRow(job, refresh)));
    total.textContent = list.total
      ? `${list.total} job${list.total === 1 ? "" : "s"}${list.total > list.items.length ? `, the newest ${list.items.length} shown` : ""}.`
      : "No jobs yet.";
    const active = list.items.filter((j) => ACTIVE.has(j.status)).slice(0, MAX_STREAMS).map((j) => j.id);
    for (const [id, controller] of streams) {
      if (!active.includes(id)) {
        controller.abort();
        streams.delete(id);
      }
    }
    for (const id of active) {
      if (streams.has(id)) continue;
      const controller = new AbortController();
      streams.set(id, controller);
      watchEvents(id, (_event, data) => update(data), controller.signal)
        .catch(() => {})
        .finally(() => {
          if (streams.get(id) === controller) streams.delete(id);
        });
    }
    timer = setTimeout(refresh, LIST_REFRESH_MS);
  }

  refresh();
  return h("section", { "aria-labelledby": "jobs-title" }, h("h2", { id: "jobs-title" }, "Jobs"), total, h("div", { class: "scroll" }, table));
}

// ---------------------------------------------------------------------------------------------
// The home page

async function homePage(main) {
  const [openapi, presets] = await Promise.all([
    fetch("/openapi.json").then((r) => r.json()),
    fetch("/v1/presets").then((r) => r.json()),
  ]);
  const schemas = openapi.components.schemas;
  const tabs = [
    ["simulation", "Simulation", simulationForm(schemas)],
    ["preset", "Preset sweep", presetForm(schemas, presets)],
    ["file", "Spec file", fileForm()],
  ];
  const panels = tabs.map(([key, , form], i) => h("div", { id: `panel-${key}`, role: "tabpanel", "aria-labelledby": `tab-${key}`, hidden: i !== 0 }, form));
  const buttons = tabs.map(([key, name], i) =>
    h("button", { type: "button", role: "tab", id: `tab-${key}`, "aria-controls": `panel-${key}`, "aria-selected": String(i === 0), tabindex: i === 0 ? "0" : "-1" }, name));
  const select = (i) => {
    buttons.forEach((b, j) => {
      b.setAttribute("aria-selected", String(i === j));
      b.tabIndex = i === j ? 0 : -1;
      panels[j].hidden = i !== j;
    });
    buttons[i].focus();
  };
  buttons.forEach((b, i) => {
    b.addEventListener("click", () => select(i));
    b.addEventListener("keydown", (event) => {
      if (event.key === "ArrowRight") select((i + 1) % buttons.length);
      if (event.key === "ArrowLeft") select((i + buttons.length - 1) % buttons.length);
    });
  });
  main.replaceChildren(
    h("h1", {}, "Self-propelled flexible swimmers"),
    h("p", { class: "lead" }, "Submit a simulation or a sweep; watch its progress; read its steady state (St, Re, Sw), figures, time series and fits. ",
      h("a", { href: "/docs" }, "The REST API"), " does the same from a program."),
    h("div", { class: "layout" },
      h("section", { "aria-labelledby": "new-title", class: "card" },
        h("h2", { id: "new-title" }, "New job"),
        h("div", { role: "tablist", "aria-label": "Kind of job", class: "tabs" }, buttons),
        panels),
      h("div", { class: "card" }, jobList())),
  );
}

// ---------------------------------------------------------------------------------------------
// The job page

const CASE_ROWS = [
  ["St", "Strouhal number fA/U", ""],
  ["Re", "Reynolds number UL/ν", ""],
  ["Sw", "swimming number ωAL/ν", ""],
  ["A_star", "amplitude A/L", ""],
  ["U", "period-mean speed", "m/s"],
  ["thrust", "period-mean thrust", "N/m"],
  ["drag", "period-mean parasitic drag", "N/m"],
  ["power", "period-mean power", "W/m"],
  ["power_coefficient", "power coefficient P/(½ρU³L)", ""],
  ["cost_of_transport", "cost of transport P/(MU)", "J/(kg m)"],
  ["froude_efficiency", "Froude efficiency", ""],
  ["converged", "converged", ""],
  ["residual", "residual (relative change of the period-mean speed)", ""],
  ["periods", "periods simulated", ""],
  ["averaged_periods", "periods averaged", ""],
  ["thrust_coefficient", "thrust coefficient", ""],
  ["lift_coefficient_amplitude", "lift coefficient amplitude", ""],
  ["V_amplitude", "lateral speed amplitude", "m/s"],
  ["wall_time", "wall time", "s"],
];

function resultTable(result) {
  const rows = CASE_ROWS.filter(([key]) => key in result || key === "power").map(([key, name, unit]) => {
    const missing = key === "power" && !(key in result);
    return h("tr", { "data-field": key },
      h("th", { scope: "row" }, name, h("span", { class: "muted" }, ` (${key})`)),
      h("td", { class: "num", "data-value": missing ? null : JSON.stringify(result[key]) },
        h("span", { class: "v" }, missing ? "not computed" : fmt(result[key])), unit ? h("span", { class: "unit" }, ` ${unit}`) : null));
  });
  const table = h("table", { class: "result", id: "result-table" },
    h("caption", {}, "Steady state"),
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "Quantity"), h("th", { scope: "col" }, "Value"))),
    h("tbody", {}, rows));
  const note = "power" in result ? null
    : h("p", { class: "muted" }, "The period-mean power is not yet part of this model's results; the time series (CSV, HDF5) has the power per step.");
  return h("div", {}, h("div", { class: "scroll" }, table), note);
}

const FITS = [
  ["p", "St = p A* (vortex drag)"],
  ["k0", "k0"],
  ["k1", "k1"],
  ["k2", "k2"],
  ["k3", "k3 (skin friction)"],
  ["alpha_crossover", "α at the crossover"],
];

function fitTable(fit) {
  const rows = FITS.filter(([key]) => fit[key]).map(([key, name]) => {
    const v = fit[key];
    return h("tr", { "data-fit": key }, h("th", { scope: "row" }, name), h("td", { class: "num" }, fmt(v.value)),
      h("td", { class: "num" }, fmt(v.stderr)), h("td", { class: "num" }, fmt(v.n)));
  });
  for (const law of fit.re_sw_exponent || []) {
    rows.push(h("tr", { "data-fit": "re_sw_exponent" },
      h("th", { scope: "row" }, `Re ∝ Sw^x (α = ${fmt(law.alpha)}, A* = ${fmt(law.A_star)})`),
      h("td", { class: "num" }, fmt(law.value)), h("td", { class: "num" }, fmt(law.stderr)), h("td", { class: "num" }, fmt(law.n))));
  }
  const table = h("table", { class: "result", id: "fit-table" },
    h("caption", {}, `Fits (${fit.n_used} of ${fit.n_cases} cases used)`),
    h("thead", {}, h("tr", {}, ["Coefficient", "Value", "Std. error", "Cases"].map((c) => h("th", { scope: "col" }, c)))),
    h("tbody", {}, rows.length ? rows : h("tr", {}, h("td", { colspan: "4" }, "nothing fitted"))));
  const notes = (fit.notes || []).length ? h("ul", { class: "notes" }, fit.notes.map((n) => h("li", {}, n))) : null;
  return h("div", {}, table, notes);
}

const CASE_COLUMNS = [
  ["A*", (c) => c.A_star],
  ["C_P", (c) => c.spec?.drag?.cp],
  ["α", (c) => c.spec?.drag?.alpha],
  ["St", (c) => c.St],
  ["Re", (c) => c.Re],
  ["Sw", (c) => c.Sw],
  ["U [m/s]", (c) => c.U],
  ["converged", (c) => c.converged],
];

function casesTable(cases) {
  return h("table", { class: "result cases", id: "cases-table" },
    h("caption", {}, `${cases.length} cases`),
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "#"), CASE_COLUMNS.map(([c]) => h("th", { scope: "col" }, c)))),
    h("tbody", {}, cases.map((c, i) => h("tr", {}, h("td", {}, i + 1), CASE_COLUMNS.map(([, get]) => h("td", { class: "num" }, fmt(get(c))))))));
}

function casesCsv(cases) {
  const head = ["A_star", "cp", "alpha", "St", "Re", "Sw", "U", "thrust", "drag", "converged"];
  const rows = cases.map((c) => [c.A_star, c.spec?.drag?.cp, c.spec?.drag?.alpha, c.St, c.Re, c.Sw, c.U, c.thrust, c.drag, c.converged].map((v) => v ?? "").join(","));
  return [head.join(","), ...rows].join("\n") + "\n";
}

// --- a time-series plot (SVG): stacked panels against t/T

function niceTicks(lo, hi, count = 5) {
  if (!(hi > lo)) [lo, hi] = [lo - 1, hi + 1];
  const raw = (hi - lo) / count;
  const mag = 10 ** Math.floor(Math.log10(raw));
  // The 1-2-5 step nearest to the raw one (in ratio), so that a panel shows 3 to 7 ticks.
  const step = [1, 2, 5, 10].map((m) => m * mag).reduce((a, b) => (Math.abs(Math.log(b / raw)) < Math.abs(Math.log(a / raw)) ? b : a));
  const ticks = [];
  for (let t = Math.ceil(lo / step) * step; t <= hi + 1e-9 * step; t += step) ticks.push(Number(t.toPrecision(12)));
  return ticks;
}

const SVG = "http://www.w3.org/2000/svg";
function s(tag, attrs = {}, text) {
  const e = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, String(v));
  if (text !== undefined) e.textContent = text;
  return e;
}

const STYLES = [
  { stroke: "#0b4f6c", dash: "" },
  { stroke: "#c8553d", dash: "6 3" },
  { stroke: "#588b8b", dash: "2 2" },
];

function plotPanels(t, panels) {
  const width = 760;
  const panelH = 150;
  const left = 70;
  const right = 150;
  const gap = 34;
  const height = panels.length * (panelH + gap) + 20;
  const svg = s("svg", { viewBox: `0 0 ${width} ${height}`, class: "plot", role: "img", "aria-labelledby": "plot-title plot-desc" });
  svg.append(s("title", { id: "plot-title" }, "Time series against t/T"));
  svg.append(s("desc", { id: "plot-desc" }, panels.map((p) => p.title).join("; ")));
  const x0 = t[0];
  const x1 = t[t.length - 1];
  const xTicks = niceTicks(x0, x1, 8);
  const X = (x) => left + ((x - x0) / (x1 - x0 || 1)) * (width - left - right);
  panels.forEach((panel, k) => {
    const top = 10 + k * (panelH + gap);
    const all = panel.series.flatMap((c) => c.values).filter(Number.isFinite);
    let lo = Math.min(...all);
    let hi = Math.max(...all);
    if (hi === lo) [lo, hi] = [lo - 1, hi + 1];
    const yTicks = niceTicks(lo, hi, 4);
    lo = Math.min(lo, yTicks[0]);
    hi = Math.max(hi, yTicks[yTicks.length - 1]);
    const Y = (y) => top + panelH - ((y - lo) / (hi - lo)) * panelH;
    svg.append(s("rect", { x: left, y: top, width: width - left - right, height: panelH, class: "frame" }));
    for (const y of yTicks) {
      svg.append(s("line", { x1: left, x2: width - right, y1: Y(y), y2: Y(y), class: "grid" }));
      svg.append(s("text", { x: left - 6, y: Y(y) + 4, class: "tick", "text-anchor": "end" }, fmt(y)));
    }
    for (const x of xTicks) {
      svg.append(s("line", { x1: X(x), x2: X(x), y1: top, y2: top + panelH, class: "grid" }));
      svg.append(s("text", { x: X(x), y: top + panelH + 14, class: "tick", "text-anchor": "middle" }, fmt(x)));
    }
    svg.append(s("text", { x: 14, y: top + panelH / 2, class: "axis", transform: `rotate(-90 14 ${top + panelH / 2})`, "text-anchor": "middle" }, panel.title));
    panel.series.forEach((c, j) => {
      const style = STYLES[j % STYLES.length];
      const step = Math.max(1, Math.floor(t.length / 1500));
      let d = "";
      for (let i = 0; i < t.length; i += step) d += `${i ? "L" : "M"}${X(t[i]).toFixed(1)},${Y(c.values[i]).toFixed(1)}`;
      svg.append(s("path", { d, fill: "none", stroke: style.stroke, "stroke-width": 1.4, "stroke-dasharray": style.dash }));
      const ly = top + 14 + 18 * j;
      svg.append(s("line", { x1: width - right + 10, x2: width - right + 34, y1: ly, y2: ly, stroke: style.stroke, "stroke-width": 2, "stroke-dasharray": style.dash }));
      svg.append(s("text", { x: width - right + 40, y: ly + 4, class: "legend" }, c.name));
    });
  });
  svg.append(s("text", { x: (left + width - right) / 2, y: height - 2, class: "axis", "text-anchor": "middle" }, "t/T (beat periods)"));
  return svg;
}

function parseCsv(text) {
  const lines = text.split("\n").filter((l) => l && !l.startsWith("#"));
  const names = lines[0].split(",").map((n) => n.trim());
  const columns = Object.fromEntries(names.map((n) => [n, []]));
  for (const line of lines.slice(1)) line.split(",").forEach((v, i) => columns[names[i]].push(Number(v)));
  return columns;
}

async function timeseriesPlot(job, into) {
  const frequency = job.result?.spec?.gait?.frequency || 1;
  let columns;
  try {
    const response = await api(`/v1/jobs/${encodeURIComponent(job.id)}/timeseries?format=csv`);
    if (!response.ok) {
      into.replaceChildren(h("p", { class: "muted" }, await problemDetail(response)));
      return;
    }
    columns = parseCsv(await response.text());
  } catch (error) {
    into.replaceChildren(h("p", { class: "muted" }, String(error)));
    return;
  }
  const t = columns.t.map((x) => x * frequency);
  const panels = [
    { title: "speed [m/s]", series: [{ name: "U", values: columns.U }, { name: "V", values: columns.V }] },
    { title: "force [N/m]", series: [{ name: "thrust", values: columns.thrust }, { name: "drag", values: columns.drag }] },
    { title: "lateral [N/m]", series: [{ name: "lateral force", values: columns.lateral_force }] },
  ];
  into.replaceChildren(h("figure", { id: "timeseries-plot" }, plotPanels(t, panels),
    h("figcaption", {}, `Speed and forces, one point per solver step (${t.length} steps).`)));
}

// The job's figures into ``into``, and its wake's animation (where it has one: a job submitted with
// "animate") as a section appended to ``main``; one request for the listing of both.
async function figuresSection(job, into, main) {
  const { names, urls, animation } = await apiJson(`/v1/jobs/${encodeURIComponent(job.id)}/figures`);
  if (animation) main.append(animationSection(job, animation));
  if (!names.length) {
    into.replaceChildren(h("p", { class: "muted" }, "No figures."));
    return;
  }
  const figures = names.map((name, i) => {
    const img = h("img", { alt: `figure ${name} of job ${job.id}`, class: "figure", "data-name": name });
    const link = h("a", { href: urls[i], target: "_blank", rel: "noopener" }, img);
    blobUrl(urls[i]).then((url) => {
      img.src = url;
      link.href = url;
    }).catch((error) => img.replaceWith(h("span", { class: "error" }, String(error))));
    return h("figure", {}, link, h("figcaption", {}, label(name)));
  });
  into.replaceChildren(h("div", { class: "figures" }, figures));
}

// The section of the wake's animation at ``path``.
function animationSection(job, path) {
  const img = h("img", { alt: `the wake of job ${job.id} in motion, over its speed trace`, class: "figure", id: "animation" });
  blobUrl(path).then((url) => (img.src = url));
  return h("section", { class: "card", "aria-labelledby": "anim-title" },
    h("h2", { id: "anim-title" }, "Wake in motion"), h("figure", {}, img,
      h("figcaption", {}, "Body and wake vortices (coloured by circulation) in a window that follows the swimmer; 4 frames per beat period.")));
}

function jobHeader(job) {
  return [
    h("p", { class: "crumbs" }, h("a", { href: "/" }, "← all jobs")),
    h("h1", {}, `${job.kind === "sweep" ? "Sweep" : "Simulation"} `, h("code", {}, job.id)),
  ];
}

function statusBlock(job, onCancel) {
  const active = ACTIVE.has(job.status);
  return h("div", { class: "card status-block" },
    h("p", { role: "status", id: "job-status-line" }, "Status: ", h("strong", { id: "job-status" }, job.status),
      job.converged === false ? h("span", { class: "warn" }, " (not converged)") : null),
    h("p", {}, h("progress", { id: "job-progress", max: "1", value: String(job.progress ?? 0), "aria-label": "progress" }),
      " ", h("span", { id: "job-progress-text" }, percent(job.progress))),
    h("p", { class: "muted" }, `Submitted ${age(job.created_at)}`,
      job.started_at ? `; started ${new Date(job.started_at).toLocaleString()}` : "",
      job.finished_at ? `; finished ${new Date(job.finished_at).toLocaleString()}` : ""),
    job.error ? h("p", { class: "error", id: "job-error" }, job.error) : null,
    active ? h("button", { type: "button", id: "cancel-job", onclick: onCancel }, "Cancel job") : null);
}

async function jobPage(main, jobId) {
  let job;
  try {
    const response = await api(`/v1/jobs/${encodeURIComponent(jobId)}`);
    if (!response.ok) {
      main.replaceChildren(h("h1", {}, "No such job"), h("p", { class: "error", id: "job-missing" }, await problemDetail(response)),
        h("p", {}, h("a", { href: "/" }, "← all jobs")));
      return;
    }
    job = await response.json();
  } catch (error) {
    main.replaceChildren(h("h1", {}, "Job"), h("p", { class: "error", id: "job-missing" },
      error instanceof KeyRefused ? "The service needs a valid API key to show this job." : String(error)));
    return;
  }
  document.title = `flexswim: ${job.kind} ${job.id.slice(0, 12)}`;
  const reload = () => jobPage(main, jobId);
  const onCancel = () => cancel(job.id, reload);
  const parts = [...jobHeader(job), statusBlock(job, onCancel)];
  if (job.result) {
    const links = [download(`/v1/jobs/${encodeURIComponent(job.id)}`, "job (JSON)", `${job.id}.json`)];
    if (job.kind === "simulation") {
      const figures = h("div", {}, h("p", { class: "muted" }, "Loading figures…"));
      const plot = h("div", {}, h("p", { class: "muted" }, "Loading the time series…"));
      links.push(download(`/v1/jobs/${encodeURIComponent(job.id)}/timeseries?format=csv`, "time series (CSV)", `${job.id}.csv`));
      links.push(download(`/v1/jobs/${encodeURIComponent(job.id)}/timeseries?format=hdf5`, "time series and last wake (HDF5)", `${job.id}.h5`));
      parts.push(
        h("section", { class: "card", "aria-labelledby": "res-title" }, h("h2", { id: "res-title" }, "Result"), resultTable(job.result)),
        h("section", { class: "card", "aria-labelledby": "ts-title" }, h("h2", { id: "ts-title" }, "Time series"), plot),
        h("section", { class: "card", "aria-labelledby": "fig-title" }, h("h2", { id: "fig-title" }, "Figures"), figures),
      );
      timeseriesPlot(job, plot);
      figuresSection(job, figures, main).catch((e) => figures.replaceChildren(h("p", { class: "error" }, String(e))));
    } else {
      const figures = h("div", {}, h("p", { class: "muted" }, "Loading figures…"));
      const csv = URL.createObjectURL(new Blob([casesCsv(job.result.cases)], { type: "text/csv" }));
      links.push(h("a", { href: csv, download: `${job.id}-cases.csv` }, "cases (CSV)"));
      parts.push(
        h("section", { class: "card", "aria-labelledby": "fit-title" }, h("h2", { id: "fit-title" }, "Fitted coefficients"), fitTable(job.result.fit)),
        h("section", { class: "card", "aria-labelledby": "fig-title" }, h("h2", { id: "fig-title" }, "Figures"), figures),
        h("section", { class: "card", "aria-labelledby": "cases-title" }, h("h2", { id: "cases-title" }, "Cases"), h("div", { class: "scroll" }, casesTable(job.result.cases))),
      );
      figuresSection(job, figures, main).catch((e) => figures.replaceChildren(h("p", { class: "error" }, String(e))));
    }
    parts.splice(3, 0, h("p", { class: "downloads" }, "Download: ", links.flatMap((a, i) => (i ? [" · ", a] : [a]))));
  }
  main.replaceChildren(...parts);
  if (ACTIVE.has(job.status)) {
    const onEvent = (_event, data) => {
      byId("job-status").textContent = data.status;
      byId("job-progress").value = data.progress ?? 0;
      byId("job-progress-text").textContent = percent(data.progress);
    };
    watchEvents(job.id, onEvent)
      .catch(() => new Promise((resolve) => setTimeout(resolve, 1000)))
      .finally(reload);
  }
}

// ---------------------------------------------------------------------------------------------

async function start() {
  setUpKeyBar();
  fetch("/healthz").then((r) => r.json()).then((health) => {
    byId("version").textContent = `version ${health.version}`;
  }).catch(() => {});
  const main = byId("main");
  const match = location.pathname.match(/^\/jobs\/([^/]+)$/);
  try {
    if (match) await jobPage(main, decodeURIComponent(match[1]));
    else await homePage(main);
  } catch (error) {
    main.replaceChildren(h("h1", {}, "flexswim"), h("p", { class: "error" }, `The page could not load: ${error}`));
  }
}

start();
