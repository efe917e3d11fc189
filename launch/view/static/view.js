// shoal view: draws a run from the messages of launch/view/server.py (no build step, no
// network beyond this page's own server).  Live and replay are the same page: every update
// is appended to one timeline; the playhead follows the newest sim time ("follow live") or
// plays / is scrubbed through what has arrived.
"use strict";

const RING_WALL_S = 0.8;   // a transmission's ring takes this long (wall) to reach range_m
const MAX_RINGS = 300;     // rings drawn at once, newest first
const LOSS_AFTER_S = 3.0;  // sim s after which a transmission not received counts as lost
const $ = (id) => document.getElementById(id);

const S = {
  init: null, mode: "live", ended: false, t: 0,
  ft: [], frames: [],          // frame times, flat [id, x, y, h, ...] pose lists
  status: {},                  // id -> [[t, phase, epoch]]
  tx: [], txt: [], txOfSrc: {},  // [t, src, dst], their times, src -> indices into tx
  rxOf: new Map(),             // tx index -> [[dst, t]] (its deliveries)
  events: [], plans: [], metrics: [],
  received: {}, statuses: {}, decimated: {}, updates: 0,
};
const P = { t: 0, playing: true, speed: 10, follow: true, lastWall: null, drawnT: null,
            drawnPoses: null };
const V = { lo: null, hi: null, scale: 1, ox: 0, oy: 0 };

// ------------------------------------------------------------------ messages
function apply(u) {
  S.updates += 1;
  for (const [t, flat] of u.frames) {
    S.ft.push(t); S.frames.push(flat);
    for (let i = 0; i < flat.length; i += 4) {
      S.received[flat[i]] = (S.received[flat[i]] || 0) + 1;
      grow(flat[i + 1], flat[i + 2]);
    }
  }
  for (const [t, id, phase, epoch] of u.status) {
    (S.status[id] = S.status[id] || []).push([t, phase, epoch]);
    S.statuses[id] = (S.statuses[id] || 0) + 1;
  }
  for (const tx of u.tx) {
    (S.txOfSrc[tx[1]] = S.txOfSrc[tx[1]] || []).push(S.tx.length);
    S.tx.push(tx); S.txt.push(tx[0]);
  }
  for (const [ts, src, dst, t] of u.rx) {
    const k = matchTx(src, ts);
    if (k < 0) continue;  // its transmission was thinned out
    if (!S.rxOf.has(k)) S.rxOf.set(k, []);
    S.rxOf.get(k).push([dst, t]);
  }
  for (const e of u.events) { S.events.push(e); logEvent(e); }
  for (const p of u.plans) { S.plans.push(p); for (const s of p.slots) grow(s[2], s[3]); }
  for (const m of u.metrics) S.metrics.push(m);
  S.decimated = u.decimated || S.decimated;
  S.t = Math.max(S.t, u.t || 0);
}

function connect() {
  const ws = new WebSocket("ws://" + location.host + "/ws");
  ws.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.type === "init") start(m);
    else if (m.type === "update") apply(m);
    else if (m.type === "end") { S.ended = true; }
  };
  ws.onclose = () => { S.closed = true; };
}

function start(m) {
  S.init = m; S.mode = m.mode;
  const sc = m.scenario;
  $("title").textContent = sc.name + " (seed " + sc.seed + ", " + sc.count + " vehicles, " +
    m.mode + ")";
  for (const r of sc.rocks) {
    if (r.circle) { grow(r.circle[0] - r.circle[2], r.circle[1] - r.circle[2]);
                    grow(r.circle[0] + r.circle[2], r.circle[1] + r.circle[2]); }
    else for (const [x, y] of r.polygon) grow(x, y);
  }
  if (m.mode === "replay") { P.follow = false; $("follow").checked = false; P.t = 0; }
  $("follow").disabled = m.mode === "replay";
  legend();
}

// ------------------------------------------------------------------ time and lookup
// A delivery's t_sent is the world's step time when it took the Tx (a multi-process
// vehicle stamps its Tx with its own clock): the sender's Tx nearest to it, within 0.5 s.
function matchTx(src, ts) {
  const idx = S.txOfSrc[src] || [];
  let best = -1, bd = 0.5;
  for (let j = idx.length - 1; j >= 0; j--) {
    const d = Math.abs(S.tx[idx[j]][0] - ts);
    if (d <= bd) { best = idx[j]; bd = d; }
    if (S.tx[idx[j]][0] < ts - 0.5) break;
  }
  return best;
}
function bisect(arr, t) {  // index of the last element <= t (-1 if none)
  let lo = 0, hi = arr.length;
  while (lo < hi) { const mid = (lo + hi) >> 1; if (arr[mid] <= t) lo = mid + 1; else hi = mid; }
  return lo - 1;
}
function phaseAt(id, t) {
  const tl = S.status[id];
  if (!tl) return "";
  let p = "";
  for (const [t0, ph] of tl) { if (t0 > t) break; p = ph; }
  return p;
}
function colour(phase, a) {
  const c = (S.init && S.init.colours.phases[phase]) || (S.init ? S.init.colours.unknown : [120, 120, 120]);
  return a === undefined ? `rgb(${c[0]},${c[1]},${c[2]})` : `rgba(${c[0]},${c[1]},${c[2]},${a})`;
}
function posesAt(t) {
  const i = bisect(S.ft, t);
  if (i < 0) return null;
  const flat = S.frames[i], out = new Map();
  for (let k = 0; k < flat.length; k += 4) out.set(flat[k], [flat[k + 1], flat[k + 2], flat[k + 3]]);
  return { t: S.ft[i], poses: out };
}
function planAt(t) {
  let p = null;
  for (const q of S.plans) { if (q.t > t) break; p = q; }
  return p;
}

// ------------------------------------------------------------------ view transform
function grow(x, y) {
  const m = 2.0;
  if (!V.lo) { V.lo = [x - m, y - m]; V.hi = [x + m, y + m]; return; }
  V.lo = [Math.min(V.lo[0], x - m), Math.min(V.lo[1], y - m)];
  V.hi = [Math.max(V.hi[0], x + m), Math.max(V.hi[1], y + m)];
}
function fit(cv) {
  if (!V.lo) return;
  const w = V.hi[0] - V.lo[0], h = V.hi[1] - V.lo[1];
  V.scale = Math.min(cv.width / w, cv.height / h);
  V.ox = (cv.width - w * V.scale) / 2 - V.lo[0] * V.scale;
  V.oy = (cv.height + h * V.scale) / 2 + V.lo[1] * V.scale;
}
const px = (x, y) => [V.ox + x * V.scale, V.oy - y * V.scale];

// ------------------------------------------------------------------ drawing
function drawRocks(g) {
  const c = S.init.colours.rock;
  g.fillStyle = `rgb(${c[0]},${c[1]},${c[2]})`;
  for (const r of S.init.scenario.rocks) {
    g.beginPath();
    if (r.circle) { const [x, y] = px(r.circle[0], r.circle[1]);
                    g.arc(x, y, Math.max(2, r.circle[2] * V.scale), 0, 2 * Math.PI); }
    else r.polygon.forEach(([x, y], i) => { const q = px(x, y); i ? g.lineTo(...q) : g.moveTo(...q); });
    g.closePath(); g.fill();
  }
}
function drawPlan(g, t) {
  const p = planAt(t);
  if (!p || !$("slots").checked) return;
  const at = new Map(p.slots.map((s) => [s[0], px(s[2], s[3])]));
  g.strokeStyle = "rgba(0,0,0,0.35)"; g.lineWidth = 1; g.setLineDash([4, 3]);
  for (const [c, par] of p.links) {
    if (!at.has(c) || !at.has(par)) continue;
    g.beginPath(); g.moveTo(...at.get(c)); g.lineTo(...at.get(par)); g.stroke();
  }
  g.setLineDash([]); g.strokeStyle = "rgba(0,0,0,0.6)";
  const r = Math.max(5, 0.4 * V.scale);
  for (const [id, q] of at) {
    g.beginPath(); g.arc(q[0], q[1], r, 0, 2 * Math.PI); g.stroke();
    g.fillStyle = "rgba(0,0,0,0.45)"; g.font = "9px sans-serif";
    g.fillText(String(id), q[0] - r - 8, q[1] + r + 8);
  }
}
function drawFov(g, poses) {
  const cam = S.init.scenario.camera, half = cam.hfov_deg * Math.PI / 360;
  g.fillStyle = "rgba(255,200,0,0.12)"; g.strokeStyle = "rgba(200,150,0,0.5)";
  for (const [, [x, y, h]] of poses) {
    const a = h * Math.PI / 180, [cx, cy] = px(x, y), R = cam.range_m * V.scale;
    g.beginPath(); g.moveTo(cx, cy); g.arc(cx, cy, R, -(a + half), -(a - half)); g.closePath();
    g.fill(); g.stroke();
  }
}
function drawRings(g, t, poses) {
  if (!$("rings").checked) return;
  const ch = S.init.scenario.channel, life = RING_WALL_S * Math.max(P.speed, 1e-3);
  let n = 0;
  for (let i = bisect(S.txt, t); i >= 0 && n < MAX_RINGS; i--, n++) {
    const [ts, src, dst] = S.tx[i], frac = (t - ts) / life;
    if (frac > 1) { if (t - ts > life + 1) break; continue; }  // Tx times of two vehicles may interleave
    const from = poses.get(src);
    if (!from || frac < 0) continue;
    const [cx, cy] = px(from[0], from[1]), rad = frac * ch.range_m;
    g.strokeStyle = `rgba(0,90,200,${0.8 * (1 - frac)})`; g.lineWidth = 1.5;
    g.beginPath(); g.arc(cx, cy, rad * V.scale, 0, 2 * Math.PI); g.stroke();
    const got = new Map((S.rxOf.get(i) || []).map((r) => [r[0], r[1]]));
    for (const [id, [x, y]] of poses) {
      if (id === src || (dst !== 0 && id !== dst)) continue;
      const d = Math.hypot(x - from[0], y - from[1]);
      if (d > rad || d > ch.range_m) continue;
      const q = px(x, y);
      const r = got.get(id);
      if (r !== undefined && r > t) continue;  // in flight: it arrives later
      if (r === undefined && S.t < ts + LOSS_AFTER_S) continue;  // an Rx may still come
      if (r !== undefined) { g.strokeStyle = `rgba(0,160,60,${0.7 * (1 - frac)})`;
                         g.beginPath(); g.moveTo(cx, cy); g.lineTo(...q); g.stroke(); }
      else { g.strokeStyle = `rgba(220,0,0,${0.9 * (1 - frac)})`; const k = 5;
             g.beginPath(); g.moveTo(q[0] - k, q[1] - k - 9); g.lineTo(q[0] + k, q[1] + k - 9);
             g.moveTo(q[0] + k, q[1] - k - 9); g.lineTo(q[0] - k, q[1] + k - 9); g.stroke(); }
    }
  }
}
function drawHulls(g, t, poses) {
  const hull = S.init.scenario.hull;
  const L = Math.max(14, hull.length_m * V.scale), W = Math.max(10, hull.width_m * V.scale);
  for (const [id, [x, y, h]] of poses) {
    const a = -h * Math.PI / 180, [cx, cy] = px(x, y);
    g.save(); g.translate(cx, cy); g.rotate(a);
    g.beginPath(); g.moveTo(L * 0.6, 0); g.lineTo(-L * 0.4, W / 2); g.lineTo(-L * 0.4, -W / 2);
    g.closePath(); g.fillStyle = colour(phaseAt(id, t)); g.fill();
    g.restore();
    g.fillStyle = "#000"; g.font = "11px sans-serif"; g.fillText(String(id), cx + L * 0.6, cy - L * 0.6);
  }
}
function activeFaults(t) {
  const out = [];
  for (const [t0, kind, d] of S.events) {
    if (t0 > t) break;
    if (kind !== "fault") continue;
    const until = t0 + (d.duration_s || 0);
    if (t < until || !d.duration_s) out.push(`${d.kind || kind} ${d.groups ? JSON.stringify(d.groups) : ""}` +
      `${d.value !== undefined ? " " + d.value : ""}${d.vehicle !== undefined ? " v" + d.vehicle : ""}` +
      ` @${t0.toFixed(1)} s${d.duration_s ? " until " + until.toFixed(1) + " s" : ""}`);
  }
  return out;
}
function drawMap() {
  const cv = $("map"), g = cv.getContext("2d");
  g.fillStyle = "#eaf2f8"; g.fillRect(0, 0, cv.width, cv.height);
  if (!S.init) return;
  fit(cv);
  drawRocks(g);
  drawPlan(g, P.t);
  const f = posesAt(P.t);
  P.drawnT = f ? f.t : null;
  P.drawnPoses = f ? Object.fromEntries(f.poses) : null;
  if (!f) return;
  if ($("fov").checked) drawFov(g, f.poses);
  drawRings(g, P.t, f.poses);
  drawHulls(g, P.t, f.poses);
  g.fillStyle = "#000"; g.font = "13px sans-serif";
  g.fillText(`t = ${P.t.toFixed(1)} s`, 8, 18);
  activeFaults(P.t).slice(-6).forEach((s, i) => { g.fillStyle = "#b00"; g.fillText(s, 8, 36 + 16 * i); });
}
function drawChart() {
  const cv = $("chart"), g = cv.getContext("2d"), W = cv.width, H = cv.height;
  g.fillStyle = "#fff"; g.fillRect(0, 0, W, H);
  const tmax = Math.max(S.t, 1), ms = S.metrics.filter((m) => m[0] <= P.t);
  const x = (t) => 40 + (W - 50) * t / tmax;
  let emax = 0.05;  // the y axis: up to the largest error so far, at most 100 %
  for (const m of ms) for (const v of [m[1], m[2]]) if (v !== null) emax = Math.max(emax, Math.min(v, 1));
  const y = (v) => H - 20 - (H - 40) * Math.min(v, emax) / emax;
  const n = S.init ? S.init.scenario.count : 1, phases = S.init ? Object.keys(S.init.colours.phases) : [];
  ms.forEach((m, i) => {  // phase counts: stacked bars, each up to the next sample
    const bw = Math.max(1, x(i + 1 < ms.length ? ms[i + 1][0] : P.t) - x(m[0]));
    let acc = 0;
    for (const ph of phases) { const c = m[3][ph] || 0; if (!c) continue;
      g.fillStyle = colour(ph, 0.35); g.fillRect(x(m[0]), H - 20 - (H - 40) * (acc + c) / n, bw, (H - 40) * c / n); acc += c; }
  });
  for (const [k, col, lab] of [[1, "#c00", "max rel. distance error"], [2, "#06c", "max rel. angle error"]]) {
    g.strokeStyle = col; g.lineWidth = 1.5; g.beginPath(); let on = false;
    for (const m of ms) { if (m[k] === null) { on = false; continue; }
      on ? g.lineTo(x(m[0]), y(m[k])) : g.moveTo(x(m[0]), y(m[k])); on = true; }
    g.stroke(); g.fillStyle = col; g.fillText(lab, 60 + (k - 1) * 180, 14);
  }
  g.fillStyle = "#000"; g.fillText((100 * emax).toFixed(0) + " %", 2, 24); g.fillText("0", 2, H - 20);
  g.fillText(`${tmax.toFixed(0)} s`, W - 40, H - 5); g.fillText("phase counts (bars)", 420, 14);
  g.strokeStyle = "#888"; g.beginPath(); g.moveTo(x(P.t), 0); g.lineTo(x(P.t), H); g.stroke();
}
function sidebar() {
  const f = posesAt(P.t), counts = {};
  if (f) for (const id of f.poses.keys()) { const p = phaseAt(id, P.t) || "?"; counts[p] = (counts[p] || 0) + 1; }
  $("phases").innerHTML = Object.entries(counts).map(([p, c]) =>
    `<div><span class="sw" style="background:${colour(p)}"></span>${p}: ${c}</div>`).join("");
  $("active").textContent = activeFaults(P.t).join("\n");
  const d = S.decimated, dec = d && (d.tx || d.rx || d.truth) ? `; not drawn: ${d.tx} tx, ${d.rx} rx, ${d.truth} truth` : "";
  $("status").textContent = `${S.mode}${S.ended ? " (ended)" : ""} t ${P.t.toFixed(1)} / ${S.t.toFixed(1)} s; ` +
    `${S.tx.length} tx${dec}`;
}
function logEvent([t, kind, d]) {
  const el = $("log");
  el.textContent += `${t.toFixed(1)} ${kind} ${JSON.stringify(d)}\n`;
  if (el.textContent.length > 20000) el.textContent = el.textContent.slice(-15000);
}
function legend() {
  const ph = S.init.colours.phases;
  $("legend").innerHTML = Object.keys(ph).map((p) => `<div><span class="sw" style="background:${colour(p)}"></span>${p}</div>`).join("") +
    `<div><span class="sw" style="background:rgb(${S.init.colours.rock.join(",")})"></span>rock</div>` +
    `<div>rings: each transmission reaches range (${S.init.scenario.channel.range_m} m) in ${RING_WALL_S} s of screen time; ` +
    `green spoke = delivered, red &times; = lost (in range, not received)</div><div>dashed: parent links of the agreed pattern; circles: its slots</div>`;
}

// ------------------------------------------------------------------ the loop
function frame(now) {
  const wall = now / 1000, dt = P.lastWall === null ? 0 : wall - P.lastWall;
  P.lastWall = wall;
  if (P.follow && S.mode === "live") P.t = S.t;
  else if (P.playing) P.t = Math.min(P.t + dt * P.speed, S.t);
  const sc = $("scrub"); sc.max = String(Math.max(S.t, 0.01)); sc.value = String(P.t);
  if (S.mode === "live" && P.follow && S.init) P.speed = S.init.scenario.rtf;
  drawMap(); drawChart(); sidebar();
  requestAnimationFrame(frame);
}

$("play").onclick = () => { P.playing = !P.playing; $("play").textContent = P.playing ? "pause" : "play";
  if (P.playing && P.t >= S.t && S.mode === "replay") P.t = 0; };
$("speed").onchange = (e) => { P.speed = parseFloat(e.target.value); };
$("scrub").oninput = (e) => { P.t = parseFloat(e.target.value); P.follow = false; $("follow").checked = false; };
$("follow").onchange = (e) => { P.follow = e.target.checked; };
P.speed = parseFloat($("speed").value);
connect();
requestAnimationFrame(frame);

// for tests and the curious: what the page received and where it draws a point
window.shoal = {
  project: (x, y) => { const r = $("map").getBoundingClientRect(), [a, b] = px(x, y); return [r.left + a, r.top + b]; },
  stats: () => ({ mode: S.mode, ended: S.ended, t: S.t, playhead: P.t, drawn_t: P.drawnT,
                  drawn: P.drawnPoses, frames: S.ft.length, received: S.received,
                  statuses: S.statuses, tx: S.tx.length, plans: S.plans.length,
                  metrics: S.metrics.length, updates: S.updates, ready: !!S.init }),
  seek: (t) => { P.t = t; P.follow = false; P.playing = false; },
};
