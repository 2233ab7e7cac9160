// choicelfd teaching console: draws what the server sends and posts the teacher's keys.
// The server holds the robot, the learner and the session; this page holds no algorithm.
"use strict";

const COLOURS = { F: "#0072B2", L: "#009E73", R: "#D55E00" };
const TRAIL = { autonomous: "#56748f", ce: "#E69F00", cd: "#CC79A7" };
const NAMES = { F: "Forward", L: "Left", R: "Right" };
const KEYS = { ArrowUp: "F", ArrowLeft: "L", ArrowRight: "R" };

let pmap = null;       // the last /api/map

// What common.js asks of the page.
const SUCCESS = "succeeded";  // passed the post
const IGNORE_MODIFIED_KEYS = false;
const actionText = (a) => NAMES[a];
const alreadyMessage = (a) => `The robot already went ${NAMES[a]} at that step.`;
const actionOfKey = (key) => KEYS[key];

async function update(s) {
  state = s;
  hideError();
  if (!pmap || pmap.version !== s.policy.demonstrations || pmap.options !== s.options) {
    pmap = await api("GET", "/api/map");
  }
  render();
}

function flash(action) {
  const b = $("btn-" + action);
  b.classList.add("pressed");
  setTimeout(() => b.classList.remove("pressed"), 140);
}

// -- drawing ---------------------------------------------------------------------------------

function setupCanvas(c) {
  const dpr = window.devicePixelRatio || 1;
  const w = c.clientWidth || c.width, h = c.clientHeight || c.height;
  if (c.width !== Math.round(w * dpr)) {
    c.width = Math.round(w * dpr);
    c.height = Math.round(h * dpr);
  }
  const ctx = c.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  return { ctx, w, h };
}

// World coordinates (x ahead of the post, y to the left, mm) to canvas pixels: the robot walks up.
function projector(world, w, h) {
  const [x0, x1] = world.view_x, [y0, y1] = world.view_y;
  const s = Math.min(h / (x1 - x0), w / (y1 - y0));
  const ox = (w - (y1 - y0) * s) / 2, oy = (h - (x1 - x0) * s) / 2;
  return { s, px: (x, y) => [ox + (y1 - y) * s, oy + (x - x0) * s] };
}

function drawPost(ctx, P, world) {
  const [cx, cy] = P.px(0, 0);
  ctx.beginPath();
  ctx.arc(cx, cy, world.post_radius * P.s, 0, 2 * Math.PI);
  ctx.fillStyle = "#d1372a";
  ctx.fill();
  ctx.lineWidth = 1.5;
  ctx.strokeStyle = "#8c1d14";
  ctx.stroke();
}

function drawRobot(ctx, P, world, xy, colour, ghost) {
  const [cx, cy] = P.px(xy[0], xy[1]);
  const rx = world.robot_half_width * P.s, ry = world.robot_half_depth * P.s;
  ctx.save();
  ctx.beginPath();
  ctx.ellipse(cx, cy, rx, ry, 0, 0, 2 * Math.PI);
  ctx.globalAlpha = ghost ? 0.35 : 0.92;
  ctx.fillStyle = colour;
  ctx.fill();
  ctx.globalAlpha = 1;
  ctx.lineWidth = 1.5;
  ctx.strokeStyle = ghost ? colour : "#1d3557";
  ctx.stroke();
  if (!ghost) {  // the heading: it always faces up the page
    ctx.beginPath();
    ctx.moveTo(cx, cy - ry + 2);
    ctx.lineTo(cx - 6, cy - ry + 11);
    ctx.lineTo(cx + 6, cy - ry + 11);
    ctx.closePath();
    ctx.fillStyle = "#fff";
    ctx.fill();
  }
  ctx.restore();
}

function drawWorld() {
  const { ctx, w, h } = setupCanvas($("world"));
  ctx.clearRect(0, 0, w, h);
  if (!state) return;
  const world = state.world;
  const P = projector(world, w, h);
  ctx.fillStyle = "#fbfbf8";
  ctx.fillRect(0, 0, w, h);
  // a floor grid, one robot step apart
  ctx.strokeStyle = "#efefe9";
  ctx.lineWidth = 1;
  for (let x = Math.ceil(world.view_x[0] / 100) * 100; x <= world.view_x[1]; x += 100) {
    const [, yy] = P.px(x, 0);
    ctx.beginPath(); ctx.moveTo(0, yy); ctx.lineTo(w, yy); ctx.stroke();
  }
  for (let y = Math.ceil(world.view_y[0] / 100) * 100; y <= world.view_y[1]; y += 100) {
    const [xx] = P.px(0, y);
    ctx.beginPath(); ctx.moveTo(xx, 0); ctx.lineTo(xx, h); ctx.stroke();
  }
  // the corridor the robot's body sweeps straight at the post
  const [ax, ay] = P.px(world.view_x[1], world.clearance);
  const [bx, by] = P.px(-world.contact_x, -world.clearance);
  ctx.fillStyle = "rgba(214, 205, 178, 0.28)";
  ctx.fillRect(ax, by, bx - ax, ay - by);
  // distance marks
  ctx.fillStyle = "#9a9a90";
  ctx.font = "11px system-ui, sans-serif";
  for (const m of [500, 1000, 1500]) {
    const [, yy] = P.px(m, 0);
    ctx.fillText(`${m / 1000} m`, 6, yy - 3);
    ctx.strokeStyle = "#deded4";
    ctx.setLineDash([4, 4]);
    ctx.beginPath(); ctx.moveTo(0, yy); ctx.lineTo(34, yy); ctx.stroke();
    ctx.setLineDash([]);
  }
  drawPost(ctx, P, world);
  // the trajectory, each segment coloured by where its action came from
  const traj = state.trajectory, src = state.trail_sources;
  ctx.lineWidth = 3;
  ctx.lineCap = "round";
  for (let i = 0; i + 1 < traj.length; i++) {
    const [x0, y0] = P.px(traj[i][0], traj[i][1]);
    const [x1, y1] = P.px(traj[i + 1][0], traj[i + 1][1]);
    ctx.strokeStyle = TRAIL[src[i]] || "#999";
    ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x1, y1); ctx.stroke();
  }
  for (let i = 0; i < traj.length; i++) {
    const [x, y] = P.px(traj[i][0], traj[i][1]);
    ctx.beginPath(); ctx.arc(x, y, 2.5, 0, 2 * Math.PI);
    ctx.fillStyle = i < src.length ? TRAIL[src[i]] : "#555";
    ctx.fill();
  }
  if (!state.robot) {
    ctx.fillStyle = "#6b7280";
    ctx.font = "14px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.fillText("Press Start to put the robot down", w / 2, h * 0.8);
    ctx.textAlign = "left";
    return;
  }
  const collided = state.outcome === "failed";  // the one failure here: the post
  drawRobot(ctx, P, world, state.robot.true, collided ? "#e76f51" : "#3a6ea5", false);
  // what the robot sees (its noisy estimate)
  const [ox, oy] = P.px(state.robot.observed[0], state.robot.observed[1]);
  ctx.strokeStyle = "#1d3557";
  ctx.lineWidth = 1.2;
  ctx.beginPath(); ctx.moveTo(ox - 5, oy); ctx.lineTo(ox + 5, oy); ctx.moveTo(ox, oy - 5); ctx.lineTo(ox, oy + 5); ctx.stroke();
  if (state.phase === "asking") {
    const [cx, cy] = P.px(state.robot.true[0], state.robot.true[1]);
    const bx0 = cx + world.robot_half_width * P.s * 0.55, by0 = cy - world.robot_half_depth * P.s - 30;
    ctx.fillStyle = "#fff4dc";
    ctx.strokeStyle = "#e0a526";
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.roundRect(bx0, by0, 30, 26, 8);
    ctx.fill(); ctx.stroke();
    ctx.fillStyle = "#6b4500";
    ctx.font = "bold 18px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.fillText("?", bx0 + 15, by0 + 19);
    ctx.textAlign = "left";
  }
}

function mixWhite(hex, t) {  // t = 0: the colour, t = 1: white
  const n = parseInt(hex.slice(1), 16);
  const c = [(n >> 16) & 255, (n >> 8) & 255, n & 255];
  return c.map((v) => Math.round(v + (255 - v) * t));
}

function drawMap() {
  const { ctx, w, h } = setupCanvas($("map"));
  ctx.clearRect(0, 0, w, h);
  ctx.fillStyle = "#f3f3f0";
  ctx.fillRect(0, 0, w, h);
  if (!state) return;
  const world = state.world;
  const P = projector(world, w, h);
  if (pmap && pmap.labels.length) {
    // one cell = 4x4 pixels of an offscreen image; option classes striped with their actions
    const k = 4, rows = pmap.rows, cols = pmap.cols;
    const img = new ImageData(cols * k, rows * k);
    const colours = pmap.choices.map((acts) => acts.map((a) => [mixWhite(COLOURS[a], 0.45), mixWhite(COLOURS[a], 0.86)]));
    for (let r = 0; r < rows; r++) {
      for (let c = 0; c < cols; c++) {
        const i = r * cols + c, lab = pmap.label[i], ask = pmap.ask[i];
        const opts = colours[lab];
        // column c runs from the right (y = y0) to the left: flip so the left is on the left
        const cc = cols - 1 - c;
        for (let dy = 0; dy < k; dy++) {
          for (let dx = 0; dx < k; dx++) {
            const gx = cc * k + dx, gy = r * k + dy;
            const stripe = opts.length > 1 ? Math.floor((gx + gy) / 6) % opts.length : 0;
            const rgb = opts[stripe][ask ? 1 : 0];
            const p = (gy * cols * k + gx) * 4;
            img.data[p] = rgb[0]; img.data[p + 1] = rgb[1]; img.data[p + 2] = rgb[2]; img.data[p + 3] = 255;
          }
        }
      }
    }
    const off = document.createElement("canvas");
    off.width = cols * k; off.height = rows * k;
    off.getContext("2d").putImageData(img, 0, 0);
    const half = pmap.x[2] / 2, halfY = pmap.y[2] / 2;
    const [lx, ty] = P.px(pmap.x[0] - half, pmap.y[1] + halfY);
    const [rx, by] = P.px(pmap.x[1] + half, pmap.y[0] - halfY);
    ctx.imageSmoothingEnabled = false;
    ctx.drawImage(off, lx, ty, rx - lx, by - ty);
  } else {
    ctx.fillStyle = "#6b7280";
    ctx.font = "14px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.fillText("No policy yet: it asks everywhere", w / 2, h * 0.8);
    ctx.textAlign = "left";
  }
  drawPost(ctx, P, world);
  // the demonstrations: dots for answers (CE), diamonds for corrections (CD)
  for (const d of (pmap ? pmap.demonstrations : [])) {
    const [x, y] = P.px(d.state[0], d.state[1]);
    ctx.fillStyle = COLOURS[d.action];
    ctx.strokeStyle = "#fff";
    ctx.lineWidth = 1.2;
    ctx.beginPath();
    if (d.source === "cd") {
      ctx.moveTo(x, y - 5); ctx.lineTo(x + 5, y); ctx.lineTo(x, y + 5); ctx.lineTo(x - 5, y); ctx.closePath();
    } else {
      ctx.arc(x, y, 3.6, 0, 2 * Math.PI);
    }
    ctx.fill(); ctx.stroke();
  }
  if (state.robot) {
    const [x, y] = P.px(state.robot.observed[0], state.robot.observed[1]);
    ctx.beginPath(); ctx.arc(x, y, 8, 0, 2 * Math.PI);
    ctx.strokeStyle = "#1d3557"; ctx.lineWidth = 2; ctx.stroke();
    ctx.beginPath(); ctx.arc(x, y, 2, 0, 2 * Math.PI); ctx.fillStyle = "#1d3557"; ctx.fill();
  }
}

function renderLegend() {
  const el = $("map-legend");
  const parts = [];
  const seen = new Set();
  if (pmap && pmap.labels.length) {
    pmap.labels.forEach((name, i) => {
      if (seen.has(name)) return;
      seen.add(name);
      const acts = pmap.choices[i];
      const bg = acts.length > 1
        ? `repeating-linear-gradient(45deg, ${acts.map((a, j) => `${COLOURS[a]}b0 ${j * 4}px ${(j + 1) * 4}px`).join(", ")})`
        : `${COLOURS[acts[0]]}b0`;
      parts.push(`<span><i class="sw" style="background:${bg}"></i>${name}</span>`);
    });
    parts.push(`<span><i class="sw" style="background:#e9ecef"></i>pale: asks</span>`);
  }
  parts.push(`<span><i class="sw dot" style="background:#777"></i>answer (CE)</span>`);
  parts.push(`<span><i class="sw diamond" style="background:#777"></i>correction (CD)</span>`);
  el.innerHTML = parts.join("");
}

// -- the text around the drawings --------------------------------------------------------------

function renderStatus() {
  const text = $("status-text");
  renderPhase();
  const last = state.last_step;
  let msg;
  if (state.phase === "idle") {
    msg = "Press <b>Start</b> to put the robot in front of the post.";
  } else if (state.phase === "asking") {
    const r = state.request;
    const why = REASONS[r.reason] || r.reason;
    const guess = r.guess ? ` (its best guess: ${NAMES[r.guess]}, confidence ${r.confidence.toFixed(2)} ≤ ${r.threshold.toFixed(2)})` : "";
    msg = `The robot is not sure and asks: which way? <kbd>↑</kbd> <kbd>←</kbd> <kbd>→</kbd> — ${why}${r.reason === "low_confidence" ? guess : ""}.`;
  } else if (state.phase === "done") {
    const what = { succeeded: "Passed the post.", failed: "Collision with the post!", truncated: "Out of time." }[state.outcome] || state.outcome;
    msg = what + (last && last.correctable ? " Press an arrow to correct the robot's last step, or start a new trial." : (running ? " Next trial…" : " Press Start for a new trial."));
  } else if (last && last.source === "autonomous") {
    msg = `Acting on its own: went <b>${NAMES[last.action]}</b> (${last.label}, confidence ${last.confidence.toFixed(2)}). Press an arrow to correct it.`;
  } else if (last) {
    msg = `Did what you said: <b>${NAMES[last.action]}</b>.` + (running ? "" : " Press Start or Step to go on.");
  } else {
    msg = running ? "Starting…" : "The robot is ready. Press Start, or Step for one step.";
  }
  text.innerHTML = msg;
}

function renderSide() {
  renderCounts();
  $("count-trials").textContent = `${state.trials.succeeded} / ${state.trials.failed}`;
  renderPolicy((n) => {
    const col = n.length === 1 ? COLOURS[n] : "#5b5f97";
    return `<span class="tag" style="background:${col}">${n}</span>`;
  }, (s) => s);
}

let previous = null;
function render() {
  if (!state) return;
  renderStatus();
  renderSide();
  renderLog(previous);
  renderLegend();
  drawWorld();
  drawMap();
  previous = state;
  document.body.dataset.ready = "1";
}

// -- wiring ------------------------------------------------------------------------------------

for (const a of ["F", "L", "R"]) $("btn-" + a).addEventListener("click", () => act(a));
window.addEventListener("resize", render);

startConsole();
