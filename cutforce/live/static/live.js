// cutforce live: the page's logic. One WebSocket to the command; binary updates drawn on
// the next animation frame; latency measured here from the time stamps the updates carry.
"use strict";

const WINDOWS = [0.1, 0.2, 0.5, 1, 2, 5, 10];
const FORCE_MARGIN = [8, 12, 34, 54];    // top, right, bottom, left [CSS px]
const SMALL_MARGIN = [8, 12, 34, 48];
const FLUTE_COLORS = ["#4fc3f7", "#ffb020", "#c792ea", "#3fb950", "#ff7b72", "#79c0ff"];
const SEVERITY = { alarm: "--alarm", warning: "--warning", info: "--info" };

const state = {
  ws: null, connected: false, retry: 500, window: 2, smooth: true, config: null,
  latest: null, drawnSeq: 0, offset: 0, bestRtt: Infinity, pings: [],
  latencies: [], draws: [], drawTimes: [], alarms: [], alarmLatencies: [],
  forceRange: new Plot.Range(5), teethRange: new Plot.Range(5),
};
// What a test or the benchmark reads from the page.
window.cutforce = { updates: 0, latency: null, rate: 0, alarms: [], connected: false, lastHeader: null,
                    latencies: [] };

const $ = (id) => document.getElementById(id);
const serverNow = () => Date.now() / 1000 + state.offset;

function fmtTime(t) { return t === null || t === undefined ? "–" : t.toFixed(3) + " s"; }
function wallClock(epoch) {
  const d = new Date(epoch * 1000);
  return d.toLocaleTimeString([], { hour12: false }) + "." + String(d.getMilliseconds()).padStart(3, "0");
}
function quantile(values, q) {
  if (!values.length) return null;
  const s = [...values].sort((a, b) => a - b);
  return s[Math.min(s.length - 1, Math.floor(q * s.length))];
}

// -- connection ------------------------------------------------------------------------
function connect() {
  const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  ws.binaryType = "arraybuffer";
  state.ws = ws;
  ws.onopen = () => {
    state.connected = true; state.retry = 500; window.cutforce.connected = true;
    setLink(true); sendView(); ping();
  };
  ws.onmessage = (msg) => {
    if (typeof msg.data === "string") onText(JSON.parse(msg.data));
    else onUpdate(msg.data);
  };
  ws.onclose = () => {
    state.connected = false; window.cutforce.connected = false; setLink(false);
    setTimeout(connect, state.retry);            // the command may come back: keep trying
    state.retry = Math.min(5000, state.retry * 2);
  };
}

function send(obj) { if (state.connected) state.ws.send(JSON.stringify(obj)); }
function sendView() {
  send({ type: "view", window: state.window, smooth: state.smooth,
         width: Plot.plotWidth($("force"), FORCE_MARGIN) });
}
function ping() { send({ type: "ping", t: Date.now() }); }
setInterval(ping, 2000);

function setLink(up) {
  const el = $("link");
  el.className = "link " + (up ? "up" : "down");
  el.textContent = up ? "connected" : "offline – reconnecting";
}

function onText(m) {
  if (m.type === "pong") {
    const now = Date.now(), rtt = now - m.t;
    state.pings.push({ rtt, offset: m.server - (m.t + now) / 2000 });
    state.pings = state.pings.slice(-8);
    const best = state.pings.reduce((a, b) => (b.rtt < a.rtt ? b : a));
    state.offset = best.offset; state.bestRtt = best.rtt;
  } else if (m.type === "hello") {
    state.config = m.config;
    if (!state.pings.length) state.offset = m.server - Date.now() / 1000;
    state.alarms = [];
    for (const e of m.events) addAlarm(e, false);
    showRun();
    state.alarmsDirty = true;
  } else if (m.type === "event") {
    addAlarm(m.event, true);
    state.alarmsDirty = true;             // drawn on the next frame: a burst costs one render
  } else if (m.type === "alarms") {
    state.alarms = [];
    for (const e of m.events) addAlarm(e, false);
    state.alarmsDirty = true;
  }
}

function showRun() {
  const c = state.config;
  const bits = [c.machine, c.method, `${c.spindle_speed} min⁻¹ × ${c.flutes} flutes`, c.source];
  if (c.rate && c.rate !== 1) bits.push(`replay ${c.rate}×`);
  $("run").textContent = bits.filter(Boolean).join("  ·  ");
}

// -- binary updates ----------------------------------------------------------------------
function onUpdate(buffer) {
  const dv = new DataView(buffer);
  const len = dv.getUint32(0, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, len)));
  let offset = 4 + len;
  offset += (4 - (offset % 4)) % 4;
  const arrays = {};
  for (const [name, n] of header.arrays) {
    arrays[name] = new Float32Array(buffer, offset, n);
    offset += 4 * n;
  }
  state.latest = { header, arrays };
  window.cutforce.lastHeader = header;
}

function frameLoop() {
  if (state.alarmsDirty) { renderAlarms(); state.alarmsDirty = false; }
  const u = state.latest;
  if (u && u.header.seq !== state.drawnSeq) {
    const t0 = performance.now();
    draw(u);
    state.drawnSeq = u.header.seq;
    const now = performance.now();
    state.drawTimes.push(now - t0);
    if (state.drawTimes.length > 100) state.drawTimes.shift();
    state.draws.push(now);
    while (state.draws.length && now - state.draws[0] > 1000) state.draws.shift();
    if (u.header.entered !== null) {
      // sample-to-screen: the newest sample entered the command at `entered` (its clock)
      const latency = serverNow() - u.header.entered;
      state.latencies.push(latency);
      if (window.cutforce.latencies.length < 1e6) window.cutforce.latencies.push(latency);
      if (state.latencies.length > 600) state.latencies.shift();
    }
    const report = {
      updates: ++window.cutforce.updates, rate: state.draws.length,
      p50: quantile(state.latencies, 0.5), p95: quantile(state.latencies, 0.95),
      n: state.latencies.length, rtt: state.bestRtt === Infinity ? null : state.bestRtt,
      alarm_latency: state.alarmLatencies.length ? Math.max(...state.alarmLatencies) : null,
      draw_ms: quantile(state.drawTimes, 0.5),
    };
    window.cutforce.latency = { p50: report.p50, p95: report.p95, n: report.n, rtt: report.rtt };
    window.cutforce.rate = report.rate;
    send({ type: "ack", seq: u.header.seq, report });
    renderHealth(u.header.health, report);
  }
  requestAnimationFrame(frameLoop);
}

function draw(u) {
  drawForce(u);
  drawSpectrum(u);
  drawTeeth(u);
  renderStates(u.header.states, u.header.health);
}

function drawForce(u) {
  const h = u.header, a = u.arrays;
  const f = Plot.frame($("force"), FORCE_MARGIN);
  let lo = Infinity, hi = -Infinity, last = null;
  for (let i = 0; i < a.min.length; i++) {
    if (a.min[i] === a.min[i]) { lo = Math.min(lo, a.min[i]); hi = Math.max(hi, a.max[i]); last = i; }
  }
  const yr = state.forceRange.update(lo, hi, performance.now());
  const span = h.end - h.start;
  $("smooth-label").textContent = `low-pass ${Math.round(h.cutoff)} Hz`;
  const s = Plot.axes(f, [h.start - h.end, 0], yr, {
    ylabel: h.smooth ? `force [N], low-pass ${Math.round(h.cutoff)} Hz` : "force [N], as estimated",
    xlabel: span < 1 ? "time before the newest sample" : "time [s] before the newest sample",
    xfmt: (t) => (span < 1 ? (t * 1000).toFixed(0) + " ms" : Plot.label(t)),
  });
  Plot.envelope(f, s, a.min, a.max, a.valid);
  for (const [t, reason] of h.breaks) {
    Plot.vline(f, s.sx(t - h.end), Plot.color("--warning"), [4, 3], reason === "start" ? "start" : "break: " + reason);
  }
  for (const [t, kind, severity] of h.markers) {
    Plot.vline(f, s.sx(t - h.end), Plot.color(SEVERITY[severity] || "--info"), [], kind);
  }
  $("readout").textContent = last === null ? "no samples yet" :
    `newest ${fmtTime(h.newest_time)} · ${a.min[last].toFixed(1)} … ${a.max[last].toFixed(1)} N`;
}

function drawSpectrum(u) {
  const sp = u.header.spectrum, amp = u.arrays.spectrum;
  const f = Plot.frame($("spectrum"), SMALL_MARGIN);
  if (!sp || !amp.length) { $("spectrum-note").textContent = "waiting for samples"; return; }
  const fmax = sp.step * (amp.length - 1);
  let top = 0;
  for (let k = 1; k < amp.length; k++) top = Math.max(top, amp[k]);
  const s = Plot.axes(f, [0, fmax], [0, Math.max(top * 1.1, 0.5)], { ylabel: "amplitude [N]", xlabel: "frequency [Hz]" });
  sp.harmonics.forEach((fh, k) => Plot.vline(f, s.sx(fh), "rgba(255,176,32,.55)", [3, 3], k < 6 ? `${k + 1}×` : ""));
  Plot.peaks(f, s, amp, sp.step, fmax, Plot.color("--force"));
  const tp = sp.harmonics.length ? sp.harmonics[0] : null;
  $("spectrum-note").textContent = `last ${(1 / sp.step).toFixed(2)} s, Hann window` +
    (tp ? ` · tooth pass ${tp.toFixed(1)} Hz (dashed: harmonics)` : "");
}

function drawTeeth(u) {
  const peaks = u.arrays.teeth, flutes = u.header.teeth.flute, z = u.header.teeth.flutes;
  const f = Plot.frame($("teeth"), SMALL_MARGIN);
  let hi = 0;
  for (const p of peaks) if (p === p) hi = Math.max(hi, p);
  let lo = 0;
  for (const p of peaks) if (p === p) lo = Math.min(lo, p);
  const yr = state.teethRange.update(lo, hi, performance.now());
  const n = Math.max(peaks.length, 1);
  const s = Plot.axes(f, [0, n], yr, { ylabel: "peak [N]", xlabel: "tooth periods, oldest left",
                                       xfmt: () => "" });
  const { ctx, dpr } = f;
  const w = (f.x1 - f.x0) / n;
  for (let i = 0; i < peaks.length; i++) {
    if (!(peaks[i] === peaks[i])) continue;
    ctx.fillStyle = FLUTE_COLORS[flutes[i] % FLUTE_COLORS.length];
    const y = s.sy(Math.max(peaks[i], yr[0])), y0 = s.sy(Math.max(0, yr[0]));
    ctx.fillRect(f.x0 + i * w + w * 0.12, Math.min(y, y0), w * 0.76, Math.abs(y0 - y));
    if (flutes[i] === 0 && i > 0) {
      ctx.fillStyle = Plot.color("--dim");
      ctx.fillRect(Math.round(f.x0 + i * w), f.y1 - 6 * dpr, 1, 6 * dpr);
    }
  }
  const lastRev = [];
  for (let i = Math.max(0, peaks.length - z); i < peaks.length; i++) lastRev[flutes[i]] = peaks[i];
  $("teeth-note").innerHTML = lastRev.length ?
    "last revolution: " + lastRev.map((p, k) => `<b style="color:${FLUTE_COLORS[k % FLUTE_COLORS.length]}">■ flute ${k}</b> ${p === p ? p.toFixed(1) : "–"} N`).join(", ") : "";
}

// -- monitors, alarms, health ------------------------------------------------------------
function renderStates(states, health) {
  const el = $("states");
  const kinds = Object.keys(states);
  const monitors = health.monitors || [];
  if (!kinds.length) {
    el.innerHTML = `<div class="state none">${monitors.length ? "running: " + monitors.join(", ") + " — no event yet" : "no monitor attached"}</div>`;
    return;
  }
  el.innerHTML = kinds.map((k) =>
    `<div class="state ${states[k] === "ok" ? "" : states[k]}">${k.replace("_", " ")}<small>${states[k]}</small></div>`).join("");
}

function addAlarm(e, fresh) {
  e.fresh = fresh;
  if (fresh && e.time_wall !== null) {
    // shown on the page this long after the event happened (its sample entered)
    e.shown_latency = serverNow() - e.time_wall;
    state.alarmLatencies.push(e.shown_latency);
  }
  state.alarms.push(e);
  if (state.alarms.length > 1000) state.alarms.splice(0, state.alarms.length - 1000);
  window.cutforce.alarms = state.alarms;
}

function renderAlarms() {
  const body = $("alarms").querySelector("tbody");
  const rows = state.alarms.slice(-200).reverse().map((e) => {
    const cls = [e.severity, e.acknowledged ? "acknowledged" : "", e.fresh ? "new" : ""].join(" ");
    const value = e.value === null ? "–" : Plot.label(e.value);
    const limit = e.threshold === null ? "–" : Plot.label(e.threshold);
    const unit = e.data && e.data.unit ? " " + e.data.unit : "";
    return `<tr class="${cls}" data-id="${e.id}" data-kind="${e.kind}"><td>${wallClock(e.received)}<br><small>t = ${fmtTime(e.time)}</small></td>` +
      `<td>${e.kind.replace("_", " ")}<br><small>${e.severity}</small></td><td>${value} / ${limit}${unit}</td><td>${escapeHtml(e.detail)}</td></tr>`;
  });
  body.innerHTML = rows.join("");
  for (const e of state.alarms) e.fresh = false;
  $("alarm-count").textContent = state.alarms.length ? `${state.alarms.length} event(s)` : "none";
  const open = state.alarms.filter((e) => !e.acknowledged && e.severity !== "info");
  const banner = $("banner");
  if (open.length) {
    const worst = open.find((e) => e.severity === "alarm") || open[open.length - 1];
    banner.hidden = false;
    banner.className = worst.severity === "alarm" ? "" : "warning";
    $("banner-text").textContent = `${worst.severity.toUpperCase()}: ${worst.kind.replace("_", " ")} at ${wallClock(worst.received)} — ${worst.detail}` +
      (open.length > 1 ? `  (+${open.length - 1} more)` : "");
  } else {
    banner.hidden = true;
  }
}

function escapeHtml(text) {
  return String(text).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" }[c]));
}

function renderHealth(h, report) {
  const fr = h.frames || {};
  const silent = h.silent;
  const status = h.source_ended ? "ended" : silent === null ? "waiting for data" :
    silent > 1 ? `silent for ${silent.toFixed(1)} s` : "receiving";
  const rows = [
    ["source", h.source, ""],
    ["state", status, status === "receiving" ? "good" : "bad"],
    ["sample rate", h.sample_rate === null ? "–" : (h.sample_rate / 1000).toFixed(2) + " kHz", ""],
    ["samples", h.samples.toLocaleString("en"), ""],
    ["lost frames", `${fr.lost || 0} lost · ${fr.late || 0} late · ${fr.malformed || 0} bad`, (fr.lost || fr.late || fr.malformed) ? "bad" : ""],
    ["breaks", String(h.breaks), h.breaks ? "bad" : ""],
    ["no estimate", h.refused ? `${h.refused} samples: ${h.last_refusal}` : "0", h.refused ? "bad" : ""],
    ["latency", report.p95 === null ? "–" : `${(report.p50 * 1000).toFixed(0)} ms median · ${(report.p95 * 1000).toFixed(0)} ms p95`, report.p95 > 0.2 ? "bad" : "good"],
    ["updates", `${report.rate} /s`, report.rate < 20 ? "bad" : ""],
  ];
  if (h.mqtt) rows.push(["MQTT", `${h.mqtt.broker} ${h.mqtt.connected ? "connected" : "disconnected"} · ${h.mqtt.published} sent`, h.mqtt.connected ? "good" : "bad"]);
  if (h.last_monitor_error) rows.push(["monitor error", h.last_monitor_error, "bad"]);
  $("health").innerHTML = rows.map(([k, v, c]) => `<dt>${k}</dt><dd class="${c}">${escapeHtml(v)}</dd>`).join("");
}

// -- controls ---------------------------------------------------------------------------
function setupControls() {
  const box = $("windows");
  for (const w of WINDOWS) {
    const b = document.createElement("button");
    b.type = "button"; b.textContent = w < 1 ? `${w * 1000} ms` : `${w} s`; b.dataset.window = w;
    b.onclick = () => { state.window = w; sendView(); markWindow(); };
    box.appendChild(b);
  }
  for (const b of $("filter").children) {
    b.onclick = () => { state.smooth = b.dataset.smooth === "1"; sendView(); markWindow(); };
  }
  markWindow();
  $("ack").onclick = () => send({ type: "acknowledge" });
  let timer = null;
  window.addEventListener("resize", () => { clearTimeout(timer); timer = setTimeout(sendView, 150); });
}
function markWindow() {
  for (const b of $("windows").children) b.classList.toggle("on", +b.dataset.window === state.window);
  for (const b of $("filter").children) b.classList.toggle("on", (b.dataset.smooth === "1") === state.smooth);
}

setupControls();
connect();
requestAnimationFrame(frameLoop);
