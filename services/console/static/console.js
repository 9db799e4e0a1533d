// The console page: the WebSocket to the console service, the panels, and the operator's inputs.
"use strict";

const DRIVE_REPEAT_MS = 50;   // a held key or joystick repeats its command this often (dead-man)
const PING_MS = 1000;
const RECONNECT_MS = 1000;
const TOP = { vx: 0.16, vy: 0.12, wz: 0.6 };  // continuous mode at full speed (m/s, rad/s)
const KEYS = {
  w: ["vx", 1], arrowup: ["vx", 1], s: ["vx", -1], arrowdown: ["vx", -1],
  a: ["vy", 1], arrowleft: ["vy", 1], d: ["vy", -1], arrowright: ["vy", -1],
  q: ["wz", 1], e: ["wz", -1],
};
const $ = (id) => document.getElementById(id);

// What tests and the bench read (window.__console); the page's own state lives here too.
const C = window.__console = {
  ws: null, me: null, state: null, ghost: null, prediction: null, results: [], errors: [],
  frames: [], fps: 0, rtt: null, mode: "step", waypoints: [], direction: "forward",
  held: new Set(), joy: null, lastDrive: null, driveTimer: null, deadman: 0.4,
};
const map = new RagnoMap.MapView($("map"));

// ------------------------------------------------------------------------ connection
function connect() {
  const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  ws.binaryType = "arraybuffer";
  C.ws = ws;
  ws.onopen = () => { $("link").textContent = "connected"; $("link").className = "ok"; };
  ws.onclose = () => {
    $("link").textContent = "disconnected: reconnecting…"; $("link").className = "bad";
    C.me = null; stopDriving(false);
    setTimeout(connect, RECONNECT_MS);
  };
  ws.onerror = () => {};  // onclose follows and says so
  ws.onmessage = (ev) => (typeof ev.data === "string" ? onText(JSON.parse(ev.data)) : onFrame(ev.data));
}

function send(msg) {
  if (C.ws && C.ws.readyState === WebSocket.OPEN) { C.ws.send(JSON.stringify(msg)); return true; }
  return false;
}

function onText(m) {
  switch (m.type) {
    case "hello": C.me = m.you; C.deadman = m.deadman_s; break;
    case "state": C.state = m; render(m); break;
    case "pong": C.rtt = performance.now() - m.t; break;
    case "prediction": showPrediction(m); break;
    case "step_result": showResult(m); break;
    case "error": C.errors.push(m.error); toast(m.error); break;
    case "ack": break;
    default: break;
  }
}

// ------------------------------------------------------------------------ camera
let frameUrl = null;
function onFrame(buf) {
  const view = new DataView(buf);
  const n = view.getUint32(0);
  const head = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, n)));
  const blob = new Blob([new Uint8Array(buf, 4 + n)], { type: `image/${head.format || "jpeg"}` });
  const url = URL.createObjectURL(blob);
  const img = $("camera");
  img.onload = () => {
    C.frames.push({ n: head.n, stamp: head.stamp, t: Date.now() });
    if (C.frames.length > 300) C.frames.shift();
    if (frameUrl) URL.revokeObjectURL(frameUrl);
    frameUrl = url;
  };
  img.src = url;
}

function cameraFps() {
  const f = C.frames, now = Date.now();
  const recent = f.filter((x) => now - x.t < 2000);
  return recent.length / 2;
}

// ------------------------------------------------------------------------ rendering
function fmt(v, nd = 3) { return v === null || v === undefined ? "–" : Number(v).toFixed(nd); }

function render(s) {
  map.draw(s, C.ghost, C.mode === "path" ? C.waypoints : null);
  const op = s.operator || {};
  const mine = op.holder && C.me && op.holder.id === C.me.id;
  $("lease").textContent = op.holder ? `driving: ${mine ? "you" : op.holder.name}` : "lease: free (watching)";
  $("take").hidden = !!mine; $("take").disabled = !!op.holder && !mine;
  $("release").hidden = !mine;
  $("resume").hidden = !(op.estop && mine);
  $("estop").classList.toggle("on", !!op.estop);
  $("send").disabled = !mine || op.estop || s.step_running;
  const r = s.robot || {};
  const clock = s.clock || {};
  const rows = [
    ["camera", `${cameraFps().toFixed(1)} fps`],
    ["round trip", C.rtt === null ? "–" : `${C.rtt.toFixed(1)} ms`],
    ["watchdog", r.watchdog === undefined ? "–" : r.watchdog ? "TRIPPED (holding)" : "ok"],
    ["supply current", r.current_a === undefined ? "–" : `${fmt(r.current_a, 2)} A`],
    ["state age", r.age_s === undefined ? "no robot state" : `${fmt(r.age_s, 2)} s`],
    ["rejected cmds", r.rejected === undefined ? "–" : String(r.rejected)],
    ["sim time", clock.sim_time === undefined ? "–" : `${fmt(clock.sim_time, 1)} s ${clock.lockstep ? "(lockstep)" : ""}`],
    ["pose", s.pose ? `x ${fmt(s.pose.x)} y ${fmt(s.pose.y)} yaw ${fmt(s.pose.yaw * 180 / Math.PI, 1)}° (${s.pose_source})` : "–"],
    ["mode", `${op.mode || "–"}${op.estop ? ", E-STOP" : ""}`],
  ];
  $("fps").textContent = `${cameraFps().toFixed(1)} fps`;
  $("health").replaceChildren(...rows.map(([k, v]) => {
    const tr = document.createElement("tr");
    tr.innerHTML = "<td></td><td></td>";
    tr.children[0].textContent = k; tr.children[1].textContent = v;
    return tr;
  }));
  $("services").replaceChildren(...Object.entries(s.services || {}).map(([name, v]) => {
    const li = document.createElement("li");
    li.className = v.alive ? "alive" : "dead";
    li.textContent = `${name}: ${v.alive ? "alive" : "gone"}, ${v.state}${v.detail ? " – " + v.detail : ""}`;
    return li;
  }));
  renderGait(s.gait);
  $("events").replaceChildren(...(s.events || []).slice().reverse().map((e) => {
    const li = document.createElement("li");
    li.className = e.kind;
    li.textContent = `${e.t === null ? "" : "t=" + fmt(e.t, 2) + " "}${e.leg ? e.leg + " " : ""}${e.kind}: ${e.detail}`;
    return li;
  }));
  renderPath(s);
}

const LEGS = ["lf", "lm", "lr", "rf", "rm", "rr"];
function renderGait(g) {
  $("gaitname").textContent = g ? `${g.name}${g.transitioning ? " (switching)" : ""}` : "no gait/phase";
  const legs = $("legs");
  if (!g) { legs.replaceChildren(); $("gaitinfo").textContent = ""; return; }
  legs.replaceChildren(...g.legs.flatMap(([swing, phase], i) => {
    const name = document.createElement("span"); name.textContent = LEGS[i];
    const bar = document.createElement("div"); bar.className = swing ? "bar swing" : "bar";
    const fill = document.createElement("i"); fill.style.width = `${Math.round(100 * (phase || 0))}%`;
    bar.append(fill);
    return [name, bar];
  }));
  $("gaitinfo").textContent = `stability margin ${fmt(g.margin * 1000, 0)} mm${g.clamp ? "\nclamped: " + g.clamp : ""}`;
}

function renderPath(s) {
  const op = s.operator || {};
  let text = C.waypoints.length ? `${C.waypoints.length} waypoint(s) to send` : "no waypoints";
  if (op.mode === "path" && op.path && op.path.length && s.pose) {
    const goal = op.path[op.path.length - 1];
    const left = Math.hypot(goal[0] - s.pose.x, goal[1] - s.pose.y);
    const total = pathLength(op.path, C.pathStart || [s.pose.x, s.pose.y]);
    const pct = total > 0 ? Math.max(0, Math.min(100, 100 * (1 - left / total))) : 100;
    text = `following: ${fmt(left, 2)} m to the goal (${pct.toFixed(0)} %)`;
  } else if (C.pathStart && op.mode !== "path") {
    text = "path done or stopped"; C.pathStart = null;
  }
  $("pathinfo").textContent = text;
}

function pathLength(pts, from) {
  let d = 0, p = from;
  for (const q of pts) { d += Math.hypot(q[0] - p[0], q[1] - p[1]); p = q; }
  return d;
}

// ------------------------------------------------------------------------ short steps
function stepRequest() {
  return {
    direction: C.direction, steps: parseInt($("steps").value, 10) || 1,
    gait: $("gait").value, speed: parseFloat($("speed").value),
  };
}

function showPrediction(m) {
  C.prediction = m; C.ghost = m.prediction;
  const p = m.prediction;
  const lines = [
    `${m.step.steps} ${m.step.gait} step(s) ${m.step.direction}:`,
    `ends at x ${fmt(p.end[0])} y ${fmt(p.end[1])} yaw ${fmt(p.end[2] * 180 / Math.PI, 1)}°`,
    `moves ${fmt(Math.hypot(p.end[0] - p.start[0], p.end[1] - p.start[1]) * 1000, 0)} mm`,
    `stability margin ≥ ${fmt(p.min_margin * 1000, 0)} mm`,
    p.collisions.length ? `LEG COLLISIONS: ${p.collisions.join(", ")}` : `no leg collision (closest ${fmt(p.min_clearance * 1000, 0)} mm)`,
    p.fell ? "THE ROBOT FALLS" : "",
    `(${fmt(p.sim_s, 1)} s simulated in ${fmt(p.wall_s, 2)} s)`,
  ];
  $("prediction").textContent = lines.filter(Boolean).join("\n");
  drawMargins(p.margins);
}

function drawMargins(ms) {
  const c = $("margins"), g = c.getContext("2d");
  g.clearRect(0, 0, c.width, c.height);
  if (!ms || !ms.length) return;
  const hi = Math.max(0.06, ...ms);
  g.strokeStyle = "#c8f"; g.beginPath();
  ms.forEach((m, i) => {
    const x = (i / Math.max(1, ms.length - 1)) * c.width, y = c.height - (Math.max(0, m) / hi) * c.height;
    i ? g.lineTo(x, y) : g.moveTo(x, y);
  });
  g.stroke();
  g.fillStyle = "#999"; g.font = "10px sans-serif"; g.fillText("margin along the way", 4, 10);
}

function showResult(m) {
  if (m.cancelled) { $("result").textContent = "short step cancelled"; return; }
  C.results.push(m);
  const notes = m.gait_notes && m.gait_notes.length ? `\nthe gait: ${m.gait_notes.join(", ")} (not predicted)` : "";
  $("result").textContent = `ended ${fmt(m.error_m * 1000, 0)} mm and ${fmt(m.error_yaw_rad * 180 / Math.PI, 1)}° from the prediction${notes}`;
}

// ------------------------------------------------------------------------ continuous driving
function currentTwist() {
  const k = parseFloat($("dspeed").value);
  const v = { vx: 0, vy: 0, wz: 0 };
  for (const key of C.held) { const [axis, sign] = KEYS[key]; v[axis] = sign; }
  if (C.joy) { v.vx = C.joy.vx; v.vy = C.joy.vy; v.wz = C.joy.wz; }
  return { vx: v.vx * TOP.vx * k, vy: v.vy * TOP.vy * k, wz: v.wz * TOP.wz * k };
}

function driving() { return C.held.size > 0 || C.joy !== null; }

function pushDrive() {
  const t = currentTwist();
  send({ type: "drive", ...t });
  C.lastDrive = t;
  $("drive").textContent = `vx ${fmt(t.vx, 2)} vy ${fmt(t.vy, 2)} wz ${fmt(t.wz, 2)}`;
}

function startDriving() {
  pushDrive();
  if (!C.driveTimer) C.driveTimer = setInterval(() => (driving() ? pushDrive() : stopDriving(true)), DRIVE_REPEAT_MS);
}

function stopDriving(tell) {
  if (C.driveTimer) { clearInterval(C.driveTimer); C.driveTimer = null; }
  C.held.clear(); C.joy = null;
  if (tell) send({ type: "drive", vx: 0, vy: 0, wz: 0 });
  $("drive").textContent = "stopped";
}

function typing(e) { return ["INPUT", "SELECT", "TEXTAREA"].includes(e.target.tagName) && e.target.type !== "range"; }

document.addEventListener("keydown", (e) => {
  const key = e.key.toLowerCase();
  if (!(key in KEYS) || typing(e)) return;
  e.preventDefault();
  if (e.repeat || C.held.has(key)) return;
  C.held.add(key);
  startDriving();
});
document.addEventListener("keyup", (e) => {
  const key = e.key.toLowerCase();
  if (!C.held.delete(key)) return;
  e.preventDefault();
  if (driving()) pushDrive(); else stopDriving(true);
});
window.addEventListener("blur", () => { if (driving()) stopDriving(true); });

function joystick() {
  const c = $("joystick"), g = c.getContext("2d"), R = c.width / 2;
  const draw = (jx, jy) => {
    g.clearRect(0, 0, c.width, c.height);
    g.strokeStyle = "#444"; g.beginPath(); g.arc(R, R, R - 2, 0, 2 * Math.PI); g.stroke();
    g.fillStyle = C.joy ? "#5b8fc7" : "#555"; g.beginPath(); g.arc(R + jx * (R - 20), R + jy * (R - 20), 18, 0, 2 * Math.PI); g.fill();
  };
  const at = (e) => {
    const r = c.getBoundingClientRect();
    let x = ((e.clientX - r.left) / r.width) * 2 - 1, y = ((e.clientY - r.top) / r.height) * 2 - 1;
    const n = Math.hypot(x, y); if (n > 1) { x /= n; y /= n; }
    return [x, y];
  };
  const move = (e) => {
    const [x, y] = at(e);
    C.joy = e.shiftKey ? { vx: -y, vy: -x, wz: 0 } : { vx: -y, vy: 0, wz: -x };
    draw(x, y);
  };
  c.addEventListener("pointerdown", (e) => { c.setPointerCapture(e.pointerId); move(e); startDriving(); });
  c.addEventListener("pointermove", (e) => { if (C.joy) move(e); });
  const up = () => { if (C.joy) { C.joy = null; draw(0, 0); if (!driving()) stopDriving(true); } };
  c.addEventListener("pointerup", up); c.addEventListener("pointercancel", up);
  draw(0, 0);
}

// ------------------------------------------------------------------------ controls
function toast(text) {
  const t = $("toast"); t.textContent = text; t.hidden = false;
  clearTimeout(toast.timer); toast.timer = setTimeout(() => { t.hidden = true; }, 4000);
}

function setMode(mode) {
  C.mode = mode;
  document.querySelectorAll(".tabs button").forEach((b) => b.classList.toggle("on", b.dataset.mode === mode));
  ["step", "drive", "path"].forEach((m) => { $(`mode-${m}`).hidden = m !== mode; });
}

function wire() {
  $("take").onclick = () => send({ type: "take" });
  $("release").onclick = () => send({ type: "release" });
  $("resume").onclick = () => send({ type: "resume" });
  $("estop").onclick = () => { stopDriving(false); send({ type: "estop" }); };
  document.querySelectorAll(".tabs button").forEach((b) => { b.onclick = () => setMode(b.dataset.mode); });
  document.querySelectorAll("#dirs button").forEach((b) => {
    b.onclick = () => {
      C.direction = b.dataset.dir;
      document.querySelectorAll("#dirs button").forEach((x) => x.classList.toggle("on", x === b));
    };
  });
  $("preview").onclick = () => { $("prediction").textContent = "predicting…"; send({ type: "preview", step: stepRequest() }); };
  $("send").onclick = () => { $("result").textContent = "executing…"; send({ type: "send", step: stepRequest() }); };
  $("map").addEventListener("click", (e) => {
    if (C.mode !== "path") return;
    const [x, y] = map.toWorld(e.clientX, e.clientY);
    C.waypoints.push([Number(x.toFixed(3)), Number(y.toFixed(3))]);
  });
  $("sendpath").onclick = () => {
    if (!C.waypoints.length) { toast("click the map to add waypoints first"); return; }
    C.pathStart = C.state && C.state.pose ? [C.state.pose.x, C.state.pose.y] : null;
    send({ type: "path", waypoints: C.waypoints }); C.waypoints = [];
  };
  $("clearpath").onclick = () => { C.waypoints = []; };
  $("stoppath").onclick = () => send({ type: "stop" });
  setInterval(() => send({ type: "ping", t: performance.now() }), PING_MS);
  joystick();
}

wire();
connect();
