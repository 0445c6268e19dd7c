// elbowcal live view: /events (one JSON row per output row) drives the numbers and plots; /status
// (polled once a second) gives the range of motion, the zero pose and the drop counters.
"use strict";

const HINTS = { zeroing: "hold still", calibrating: "move your arm", tracking: "tracking" };
const PLOT_S = 10;          // angle plot span [s]
const AXES_MAX_S = 300;     // axis plot: since the start, at most the last 5 min [s]
const AXES_MIN_S = 30;      // ... and at least 30 s wide
const AXES_EVERY = 50;      // one axis point every 50 rows (0.5 s, as /history)
const $ = (id) => document.getElementById(id);

const angles = [];          // {t, f, p} for the last PLOT_S seconds
const axes = [];            // {t, a1: [x,y,z] | null, a2} for the last AXES_S seconds
let rowCount = 0;
let lastRow = null;
let rateWindow = [];        // arrival times (ms) of the last second's rows
let seenRom = { fmin: Infinity, fmax: -Infinity, pmin: Infinity, pmax: -Infinity };
let dirty = true;

function fmt(v, digits) {
  return v === null || v === undefined || !isFinite(v) ? "—" : v.toFixed(digits);
}

function onRow(row) {
  lastRow = row;
  rowCount++;
  const now = performance.now();
  rateWindow.push(now);
  while (rateWindow.length && now - rateWindow[0] > 1000) rateWindow.shift();
  const f = row.flexion_deg, p = row.pronation_deg;
  angles.push({ t: row.t, f: f, p: p });
  while (angles.length && row.t - angles[0].t > PLOT_S) angles.shift();
  if (f !== null) { seenRom.fmin = Math.min(seenRom.fmin, f); seenRom.fmax = Math.max(seenRom.fmax, f); }
  if (p !== null) { seenRom.pmin = Math.min(seenRom.pmin, p); seenRom.pmax = Math.max(seenRom.pmax, p); }
  if (rowCount % AXES_EVERY === 0) {
    const a1 = row.axis1_x === null ? null : [row.axis1_x, row.axis1_y, row.axis1_z];
    const a2 = row.axis2_x === null ? null : [row.axis2_x, row.axis2_y, row.axis2_z];
    axes.push({ t: row.t, a1: a1, a2: a2 });
    while (axes.length && row.t - axes[0].t > AXES_MAX_S) axes.shift();
  }
  dirty = true;
}

function showRow(row) {
  const box = $("state-box");
  box.className = "card state " + row.state;
  $("state-hint").textContent = HINTS[row.state] || row.state;
  $("state").textContent = row.state;
  $("quality").textContent = fmt(row.quality * 100, 0) + " %";
  $("quality-bar").style.width = Math.max(0, Math.min(1, row.quality)) * 100 + "%";
  $("hold").textContent = row.hold && row.hold !== "none" ? "axis estimate on hold: " + row.hold.replace(/_/g, " ") : "";
  $("flexion").textContent = fmt(row.flexion_deg, 1);
  $("pronation").textContent = fmt(row.pronation_deg, 1);
  $("t").textContent = fmt(row.t, 2);
  $("rate").textContent = String(rateWindow.length);
}

function sizeCanvas(c) {
  const ratio = window.devicePixelRatio || 1;
  const w = Math.max(100, Math.floor(c.clientWidth * ratio));
  const h = Math.floor(Number(c.getAttribute("height")) * ratio);
  if (c.width !== w) c.width = w;
  if (c.dataset.h !== String(h)) { c.height = h; c.dataset.h = String(h); }
  c.style.height = c.getAttribute("height") + "px";
  return ratio;
}

function drawSeries(canvas, points, tEnd, span, lo, hi, series, gridStep) {
  const ratio = sizeCanvas(canvas);
  const g = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height, pad = 28 * ratio;
  g.clearRect(0, 0, w, h);
  g.font = 10 * ratio + "px sans-serif";
  g.fillStyle = "#5d6575";
  g.strokeStyle = "#e3e6eb";
  g.lineWidth = 1;
  const y = (v) => h - 4 * ratio - (v - lo) / (hi - lo) * (h - 8 * ratio);
  const x = (t) => pad + (t - (tEnd - span)) / span * (w - pad - 4 * ratio);
  for (let v = Math.ceil(lo / gridStep) * gridStep; v <= hi; v += gridStep) {
    g.beginPath(); g.moveTo(pad, y(v)); g.lineTo(w, y(v)); g.stroke();
    g.fillText(String(Math.round(v * 100) / 100), 2, y(v) + 3 * ratio);
  }
  g.lineWidth = 2 * ratio;
  for (const s of series) {
    g.strokeStyle = s.color;
    g.beginPath();
    let pen = false;
    for (const pt of points) {
      const v = s.get(pt);
      if (v === null || v === undefined) { pen = false; continue; }
      const px = x(pt.t), py = y(Math.max(lo, Math.min(hi, v)));
      if (pen) g.lineTo(px, py); else g.moveTo(px, py);
      pen = true;
    }
    g.stroke();
  }
}

function css(name) { return getComputedStyle(document.documentElement).getPropertyValue(name).trim(); }

function draw() {
  if (dirty && lastRow) {
    dirty = false;
    showRow(lastRow);
    let lo = -30, hi = 150;  // widened to what the angles reach
    for (const a of angles) {
      if (a.f !== null) { lo = Math.min(lo, a.f); hi = Math.max(hi, a.f); }
      if (a.p !== null) { lo = Math.min(lo, a.p); hi = Math.max(hi, a.p); }
    }
    drawSeries($("plot"), angles, lastRow.t, PLOT_S, lo, hi,
      [{ color: css("--flexion"), get: (a) => a.f }, { color: css("--pronation"), get: (a) => a.p }], 30);
    const comp = (key, i) => (pt) => (pt[key] ? pt[key][i] : null);
    const colors = [css("--x"), css("--y"), css("--z")];
    const span = Math.min(AXES_MAX_S, Math.max(AXES_MIN_S, axes.length ? lastRow.t - axes[0].t : 0));
    drawSeries($("axis1"), axes, lastRow.t, span, -1, 1, colors.map((c, i) => ({ color: c, get: comp("a1", i) })), 0.5);
    drawSeries($("axis2"), axes, lastRow.t, span, -1, 1, colors.map((c, i) => ({ color: c, get: comp("a2", i) })), 0.5);
  }
  requestAnimationFrame(draw);
}

function setLink(up, text) {
  const l = $("link");
  l.className = "link " + (up ? "up" : "down");
  l.textContent = text;
}

function connect() {
  const source = new EventSource("events");
  source.onopen = () => setLink(true, "live");
  source.onmessage = (e) => {
    try { onRow(JSON.parse(e.data)); } catch (err) { /* a malformed row is skipped */ }
  };
  source.addEventListener("drops", (e) => {
    try { $("my-drops").textContent = String(JSON.parse(e.data).dropped_rows); } catch (err) { /* skipped */ }
  });
  // EventSource reconnects by itself (after a 503 it does not: retry then).
  source.onerror = () => {
    setLink(false, "reconnecting…");
    if (source.readyState === EventSource.CLOSED) setTimeout(connect, 5000);
  };
}

function showRom(status) {
  const rom = status.range_of_motion;
  const cell = (id, v) => { $(id).textContent = fmt(v, 1); };
  if (rom && rom.flexion_min_deg !== undefined) {
    $("rom-note").textContent = "(this session)";
    cell("rom-flex-min", rom.flexion_min_deg); cell("rom-flex-max", rom.flexion_max_deg);
    cell("rom-flex-range", rom.flexion_range_deg);
    cell("rom-pro-min", rom.pronation_min_deg); cell("rom-pro-max", rom.pronation_max_deg);
    cell("rom-pro-range", rom.pronation_range_deg);
    $("rom-reps").textContent = String(rom.flexion_repetitions);
    $("rom-tracking").textContent = fmt(rom.tracking_s, 0);
    return;
  }
  $("rom-note").textContent = "(since this page opened)";
  const r = seenRom;
  const ok = (a, b) => isFinite(a) && isFinite(b);
  cell("rom-flex-min", ok(r.fmin, r.fmax) ? r.fmin : null); cell("rom-flex-max", ok(r.fmin, r.fmax) ? r.fmax : null);
  cell("rom-flex-range", ok(r.fmin, r.fmax) ? r.fmax - r.fmin : null);
  cell("rom-pro-min", ok(r.pmin, r.pmax) ? r.pmin : null); cell("rom-pro-max", ok(r.pmin, r.pmax) ? r.pmax : null);
  cell("rom-pro-range", ok(r.pmin, r.pmax) ? r.pmax - r.pmin : null);
}

async function pollStatus() {
  try {
    const r = await fetch("status", { cache: "no-store" });
    const s = await r.json();
    showRom(s);
    $("zero-t").textContent = s.zero_pose && s.zero_pose.taken ? fmt(s.zero_pose.t_s, 2) : "—";
    $("rezeros").textContent = String(s.zero_pose ? s.zero_pose.rezeros : 0);
    $("client-drops").textContent = String(s.drops.clients);
    $("out-drops").textContent = String(s.drops.output_ring);
    $("missed").textContent = String(s.drops.missed_ticks);
    $("rezero-box").hidden = !(s.rezero && s.rezero.enabled);
    if (!lastRow && s.row) { onRow(s.row); }
  } catch (err) {
    setLink(false, "elbowd unreachable");
  }
  setTimeout(pollStatus, 1000);
}

$("rezero-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  const token = $("token").value.trim();
  try { sessionStorage.setItem("elbowd-token", token); } catch (err) { /* private mode */ }
  const out = $("rezero-result");
  out.textContent = "sending…";
  try {
    const r = await fetch("rezero", { method: "POST", headers: { Authorization: "Bearer " + token } });
    const body = await r.json().catch(() => ({}));
    out.textContent = r.ok ? "re-zero requested: hold still" : "refused: " + (body.error || r.status);
  } catch (err) {
    out.textContent = "elbowd unreachable";
  }
});
try { $("token").value = sessionStorage.getItem("elbowd-token") || ""; } catch (err) { /* private mode */ }

// The axes so far (elbowd keeps the last 5 min), so a page opened late still sees them converge.
async function loadHistory() {
  try {
    const r = await fetch("history", { cache: "no-store" });
    const h = await r.json();
    const first = axes.length ? axes[0].t : Infinity;
    const past = h.points.filter((p) => p[0] < first).map((p) => ({
      t: p[0], a1: p[1] === null ? null : [p[1], p[2], p[3]], a2: p[4] === null ? null : [p[4], p[5], p[6]] }));
    axes.unshift(...past);
    dirty = true;
  } catch (err) { /* the plot then starts empty */ }
}

loadHistory();
connect();
pollStatus();
requestAnimationFrame(draw);
