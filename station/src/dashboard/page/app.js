// The Homeward station dashboard: one snapshot, then one frame per station status and one
// message per durable event over server-sent events. Read-only; no external resources.
"use strict";

const token = new URLSearchParams(location.search).get("token");
const api = (path) =>
  token ? path + (path.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(token) : path;

const HISTORY = 600; // samples kept per robot by the page
const PLOT_POINTS = 120; // points drawn per line
const COLOURS = ["#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#000000", "#F0E442"];
const DASHES = ["", "6 3", "2 2", "8 3 2 3"];
const SVG = "http://www.w3.org/2000/svg";

const state = { frame: null, history: {}, intervals: [], frames: 0, colour: {}, renderMs: [] };
window.homeward = state; // for the browser test and the benchmark (render cost per frame)

const $ = (sel, root = document) => root.querySelector(sel);
const fmt = (v, d = 2) => (v === null || v === undefined ? "—" : Number(v).toFixed(d));
const esc = (s) => String(s).replace(/[&<>"']/g, (c) => `&#${c.charCodeAt(0)};`);

function colourOf(robot) {
  if (!(robot in state.colour)) {
    const k = Object.keys(state.colour).length;
    state.colour[robot] = { stroke: COLOURS[k % COLOURS.length], dash: DASHES[Math.floor(k / COLOURS.length) % DASHES.length] };
  }
  return state.colour[robot];
}

function el(name, attrs, parent) {
  const e = document.createElementNS(SVG, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

function mergeInterval(iv) {
  const same = state.intervals.find((i) => i.robot === iv.robot && i.start === iv.start);
  if (same) Object.assign(same, iv);
  else state.intervals.push(iv);
  state.intervals.sort((a, b) => a.start - b.start);
  if (state.intervals.length > 400) state.intervals.splice(0, state.intervals.length - 400);
}

function onEvent(rec) {
  const e = rec.event;
  if (e.kind === "arrival") mergeInterval({ robot: e.robot, start: e.t, end: null, lost: false, overlap: false });
  else if (e.kind === "departure") {
    const open = [...state.intervals].reverse().find((i) => i.robot === e.robot && i.end === null);
    if (open) { open.end = e.t; open.lost = e.lost; }
  } else if (e.kind === "overlap") {
    const open = [...state.intervals].reverse().find((i) => i.robot === e.robot && i.end === null);
    if (open) open.overlap = true;
  }
}

function onFrame(f) {
  state.frame = f;
  state.frames += 1;
  for (const r of f.rows) {
    if (r.stamp === null || r.voltage === null || r.v_m === null) continue;
    const h = (state.history[r.robot] ||= []);
    if (h.length && h[h.length - 1].t >= r.stamp) continue;
    h.push({ t: r.stamp, v: r.voltage, v_m: r.v_m });
    if (h.length > HISTORY) h.splice(0, h.length - HISTORY);
  }
  for (const iv of f.intervals) mergeInterval(iv);
  // One redraw per display frame at most: frames that arrive while one is pending are folded
  // into it (a slow tablet draws less often, it never falls behind).
  if (!state.pending) {
    state.pending = true;
    requestAnimationFrame(() => {
      state.pending = false;
      const t = performance.now();
      render();
      state.firstFrameMs ??= performance.now(); // since the navigation started
      state.renderMs.push(performance.now() - t);
      if (state.renderMs.length > 1000) state.renderMs.shift();
    });
  }
}

function render() {
  const f = state.frame;
  if (!f) return;
  renderSummary(f);
  renderTable(f);
  renderTimeline(f);
  renderVoltages(f);
  renderSeparations(f);
  renderCapacity(f);
  renderHealth(f);
}

function setValue(node, text, value) {
  node.textContent = text;
  node.dataset.value = value === null || value === undefined ? "" : String(value);
}

function renderSummary(f) {
  const s = f.station;
  $("#station-name").textContent = s ? s.station : "—";
  $("#fleet-name").textContent = s ? s.fleet : "—";
  setValue($("#now"), fmt(f.stamp, 1), f.stamp);
  setValue($("#occupancy"), s ? s.occupancy : "—", s && s.occupancy);
  setValue($("#overlaps"), s ? s.overlaps : "—", s && s.overlaps);
  setValue($("#queueing"), s ? s.queueing : "—", s && s.queueing);
  const alarms = [];
  if (s && s.capacity.feasible === false) alarms.push("over capacity: " + s.capacity.alarms.join("; "));
  if (s && s.log_held > 0) alarms.push(`${s.log_held} events wait for the disk`);
  const n = (name) => f.rows.filter((r) => r.alarms.includes(name)).length;
  for (const [name, label] of [["below_floor", "below V_lb"], ["low_margin", "low margin on mission"], ["stale", "stale"], ["fallback", "fallback"], ["duplicate_id", "duplicate id"], ["quarantined", "quarantined"]]) {
    const k = n(name);
    if (k) alarms.push(`${k} ${label}`);
  }
  $("#alarms").innerHTML = alarms.map((a) => `<span class="alarm">${esc(a)}</span>`).join("");
}

function cell(field, text, value, cls = "") {
  const v = value === null || value === undefined ? "" : esc(value);
  return `<td data-field="${field}" data-value="${v}" class="${cls}">${text}</td>`;
}

function renderTable(f) {
  const rows = f.rows.map((r) => {
    const low = r.alarms.includes("low_margin") || r.alarms.includes("below_floor") ? "low" : "";
    const tags = r.alarms.map((a) => `<span class="tag">${esc(a)}</span>`).join("");
    const age = `${fmt(r.estimate_age, 1)} / ${fmt(r.status_age, 1)}`;
    const cls = [r.stale ? "stale" : "", r.alarms.length ? "alarmed" : ""].join(" ");
    return `<tr data-robot="${esc(r.robot)}" data-stale="${r.stale}" class="${cls}">` +
      cell("robot", esc(r.robot), r.robot, "text") +
      cell("phase", esc(r.phase ?? "—"), r.phase, "text") +
      cell("voltage", fmt(r.voltage, 3), r.voltage) +
      cell("margin", fmt(r.margin, 3), r.margin, low) +
      cell("v_m", fmt(r.v_m, 3), r.v_m) +
      cell("t_a", fmt(r.t_a, 1), r.t_a) +
      cell("order", r.order ?? "—", r.order) +
      cell("binding", esc(r.binding ?? "—"), r.binding, "text bind-" + (r.binding ?? "")) +
      cell("mode", esc(r.mode ?? "—"), r.mode, "text") +
      cell("peers", r.peers_in_view ?? "—", r.peers_in_view) +
      cell("age", age, r.estimate_age) +
      cell("alarms", tags, r.alarms.join(","), "text") +
      "</tr>";
  });
  $("#fleet tbody").innerHTML = rows.join("");
}

function renderTimeline(f) {
  const svg = $("#timeline");
  svg.replaceChildren();
  const s = f.station;
  if (!s || f.stamp === null) return;
  const now = f.stamp;
  const span = Math.max(4 * s.delta_t, 4 * s.t_ch, 60);
  const lastPred = f.predicted.length ? f.predicted[f.predicted.length - 1].at + s.delta_t : now;
  const t0 = now - span, t1 = Math.max(now + span, lastPred);
  const x = (t) => ((t - t0) / (t1 - t0)) * 1000;
  el("line", { x1: 0, x2: 1000, y1: 130, y2: 130, class: "axis" }, svg);
  el("text", { x: 4, y: 30 }, svg).textContent = "at the charger";
  el("text", { x: 4, y: 90 }, svg).textContent = "predicted";
  for (const iv of state.intervals) {
    const end = iv.end ?? now;
    if (end < t0) continue;
    const r = el("rect", {
      x: x(Math.max(iv.start, t0)), y: 36, height: 26, width: Math.max(2, x(end) - x(Math.max(iv.start, t0))),
      class: "interval" + (iv.overlap ? " overlap" : "") + (iv.end === null ? " open" : ""),
      "data-robot": iv.robot, "data-start": iv.start, "data-end": iv.end ?? "",
    }, svg);
    el("title", {}, r).textContent = `${iv.robot}: ${fmt(iv.start, 1)}–${iv.end === null ? "inside" : fmt(iv.end, 1)} s`;
    el("text", { x: x(Math.max(iv.start, t0)) + 2, y: 76 }, svg).textContent = iv.robot;
  }
  for (const p of f.predicted) {
    el("rect", { x: x(p.at), y: 96, width: Math.max(1, x(p.at + s.delta_t) - x(p.at)), height: 22, class: "spacing" }, svg);
    const r = el("rect", {
      x: x(p.at) - 2, y: 92, width: 4, height: 30, class: "predicted" + (p.conflict ? " conflict" : ""),
      "data-robot": p.robot, "data-at": p.at, "data-conflict": p.conflict,
    }, svg);
    el("title", {}, r).textContent = `${p.robot} at ${fmt(p.at, 1)} s` + (p.gap === null ? "" : `, ${fmt(p.gap, 1)} s after the previous`);
    el("text", { x: x(p.at) + 3, y: 145 }, svg).textContent = p.robot;
  }
  el("line", { x1: x(now), x2: x(now), y1: 20, y2: 130, class: "now-line" }, svg);
  el("text", { x: x(now) + 3, y: 15 }, svg).textContent = "now";
}

function axes(svg, xr, yr, xlabel, ylabel) {
  const [W, H, L, B] = [500, 260, 44, 26];
  const x = (t) => L + ((t - xr[0]) / (xr[1] - xr[0] || 1)) * (W - L - 6);
  const y = (v) => H - B - ((v - yr[0]) / (yr[1] - yr[0] || 1)) * (H - B - 8);
  el("line", { x1: L, x2: W - 6, y1: H - B, y2: H - B, class: "axis" }, svg);
  el("line", { x1: L, x2: L, y1: 8, y2: H - B, class: "axis" }, svg);
  for (const v of [yr[0], (yr[0] + yr[1]) / 2, yr[1]]) el("text", { x: 2, y: y(v) + 4 }, svg).textContent = fmt(v, 2);
  el("text", { x: L, y: H - 6 }, svg).textContent = `${fmt(xr[0], 0)} s`;
  el("text", { x: W - 90, y: H - 6 }, svg).textContent = `${fmt(xr[1], 0)} s ${xlabel}`;
  el("text", { x: L + 4, y: 18 }, svg).textContent = ylabel;
  return { x, y };
}

function renderVoltages(f) {
  const svg = $("#voltages");
  svg.replaceChildren();
  const series = Object.entries(state.history).filter(([, h]) => h.length);
  if (!series.length) return;
  let t0 = Infinity, t1 = -Infinity, v0 = Infinity, v1 = -Infinity;
  for (const [, h] of series) for (const s of h) {
    t0 = Math.min(t0, s.t); t1 = Math.max(t1, s.t);
    v0 = Math.min(v0, s.v, s.v_m); v1 = Math.max(v1, s.v, s.v_m);
  }
  const lb = f.rows.map((r) => r.v_lb).filter((v) => v !== null);
  if (lb.length) v0 = Math.min(v0, ...lb);
  const { x, y } = axes(svg, [t0, t1], [v0, v1], "fleet time", "V (solid), V_m (dashed)");
  if (lb.length) el("line", { x1: x(t0), x2: x(t1), y1: y(Math.max(...lb)), y2: y(Math.max(...lb)), class: "zero" }, svg);
  const legend = $("#voltages-legend");
  legend.replaceChildren();
  for (const [robot, h] of series) {
    const c = colourOf(robot);
    // At most PLOT_POINTS points a line: more than the plot has pixels for is wasted work.
    const step = Math.max(1, Math.ceil(h.length / PLOT_POINTS));
    const shown = h.filter((_, i) => i % step === 0 || i === h.length - 1);
    const pts = (k) => shown.map((s) => `${x(s.t).toFixed(1)},${y(s[k]).toFixed(1)}`).join(" ");
    el("polyline", { points: pts("v"), fill: "none", stroke: c.stroke, "stroke-width": 1.5, "stroke-dasharray": c.dash, "data-robot": robot }, svg);
    el("polyline", { points: pts("v_m"), fill: "none", stroke: c.stroke, "stroke-width": 1, "stroke-dasharray": "3 3", opacity: 0.7 }, svg);
    if (series.length <= 16) {
      const item = document.createElement("span");
      const sw = document.createElement("i");
      sw.className = "sw";
      sw.style.background = c.stroke; // CSSOM, which the page's CSP allows (inline styles it does not)
      item.append(sw, robot);
      legend.append(item);
    }
  }
  if (series.length > 16) legend.textContent = `${series.length} robots`;
}

function renderSeparations(f) {
  const svg = $("#separations");
  svg.replaceChildren();
  const seps = f.separations;
  const s = f.station;
  if (!seps.length || !s) return;
  const ts = seps.map((p) => p.t), es = seps.map((p) => p.error);
  const lim = Math.max(1, ...es.map(Math.abs));
  const { x, y } = axes(svg, [Math.min(...ts), Math.max(...ts)], [-lim, lim], "arrival", "separation − δ_t (s)");
  el("line", { x1: x(Math.min(...ts)), x2: x(Math.max(...ts)), y1: y(0), y2: y(0), class: "zero" }, svg);
  for (const p of seps) {
    const bad = p.error < -0.01 * s.delta_t;
    el("circle", {
      cx: x(p.t), cy: y(p.error), r: bad ? 4 : 3, fill: bad ? "#D55E00" : "#0072B2",
      stroke: bad ? "#1d1d1b" : "none", "data-error": p.error,
    }, svg);
  }
}

function fillFigures(root, fig) {
  for (const [k, v] of Object.entries(fig)) {
    const dd = root.querySelector(`[data-field="${k}"]`);
    if (!dd) continue;
    const text = typeof v === "number" ? fmt(v, Number.isInteger(v) ? 0 : 3) : v === null || v === undefined ? "—" : String(v);
    setValue(dd, text, v);
  }
}

function renderCapacity(f) {
  const s = f.station;
  if (!s) return;
  fillFigures($("#capacity > dl"), {
    delta_t: s.delta_t, delta_t_cr: s.capacity.delta_t_cr, max_robots: s.capacity.max_robots,
    v_m_bar: s.capacity.v_m_bar, feasible: s.capacity.feasible,
  });
}

function renderHealth(f) {
  setValue($("#frames"), String(state.frames), state.frames);
  const d = f.dashboard;
  const refused = Object.entries(d.refused).map(([k, v]) => `${k} ${v}`).join(", ") || "none";
  fillFigures($("#health"), {
    stream_bytes: d.stream_bytes, refused,
    recording: f.recording ? `${f.recording.path}: ${Object.values(f.recording.messages).reduce((a, b) => a + b, 0)} messages` : "off",
  });
}

async function whatIf(ev) {
  ev.preventDefault();
  const form = new FormData(ev.target);
  const q = new URLSearchParams();
  for (const k of ["robots", "delta_t", "t_ch"]) if (form.get(k)) q.set(k, form.get(k));
  const out = $("#whatif-result");
  out.hidden = false;
  out.dataset.state = "asking";
  try {
    const res = await fetch(api("/api/capacity?" + q.toString()));
    const body = await res.json();
    if (!res.ok) {
      fillFigures(out, { delta_t_cr: null, max_robots: null, v_m_bar: null, feasible: null, problems: body.error ?? "refused" });
      out.dataset.state = "error";
      return;
    }
    const r = body.report;
    fillFigures(out, {
      delta_t_cr: r.delta_t_cr, max_robots: r.max_robots, v_m_bar: body.v_m_bar, feasible: r.feasible,
      problems: [...body.problems, ...r.violations.map((v) => v.message ?? JSON.stringify(v))].join("; ") || "none",
    });
    out.dataset.state = "answered";
  } catch (e) {
    fillFigures(out, { problems: String(e) });
    out.dataset.state = "error";
  }
}

async function start() {
  $("#whatif").addEventListener("submit", whatIf);
  const snap = await (await fetch(api("/api/snapshot"))).json();
  state.history = Object.fromEntries(Object.entries(snap.history).map(([k, v]) => [k, v.slice(-HISTORY)]));
  for (const iv of snap.intervals) mergeInterval(iv);
  if (snap.frame.stamp !== null) { state.frame = snap.frame; render(); }
  const link = $("#link");
  const es = new EventSource(api("/api/stream"));
  es.onopen = () => { link.textContent = "live"; link.className = "link up"; };
  es.onerror = () => { link.textContent = "reconnecting…"; link.className = "link down"; };
  es.addEventListener("frame", (e) => onFrame(JSON.parse(e.data)));
  es.addEventListener("event", (e) => onEvent(JSON.parse(e.data)));
}

start();
