// choicelfd teaching console for any task: shows the environment's frame the server renders and
// posts the teacher's keys. The server holds the robot, the learner and the session; the buttons
// and keys come from the task's action names in /api/state. This page holds no algorithm.
"use strict";

const KEY_LABEL = { ArrowLeft: "←", ArrowRight: "→", ArrowUp: "↑", ArrowDown: "↓" };

let state = null;      // the last /api/state
let running = false;   // the clock: advance the robot by itself
let queue = Promise.resolve();  // one request at a time, in order
let timer = null;
let keyOf = {};        // keyboard key -> action name
let builtFor = "";     // the action names the buttons were made for

const $ = (id) => document.getElementById(id);
const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" }[c]));

// -- talking to the server -------------------------------------------------------------------

async function api(method, path, body) {
  const opts = { method, headers: {} };
  if (method === "POST") {
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(body || {});
  }
  const res = await fetch(path, opts);
  const data = await res.json().catch(() => ({}));
  if (!res.ok) {
    const err = new Error((data.error && data.error.message) || `HTTP ${res.status}`);
    err.status = res.status;
    err.code = data.error && data.error.code;
    throw err;
  }
  return data;
}

let pending = 0;  // requests sent and not yet drawn (body[data-busy] while any)
function busy(delta) {
  pending += delta;
  if (pending > 0) document.body.dataset.busy = "1";
  else delete document.body.dataset.busy;
}

function send(method, path, body) {
  // Chain the requests so that a key press and a clock tick never overtake each other.
  busy(1);
  const p = queue.then(() => api(method, path, body)).then(async (s) => { await update(s); return s; });
  queue = p.then(() => {}, () => {});
  return p.then(
    (s) => { busy(-1); return s; },
    (err) => {
      showError(err);
      busy(-1);
      if (err.status >= 500 && running) setRunning(false);  // e.g. a full disk: stop and show it
      throw err;
    },
  );
}

function loadFrame(url) {
  // Resolve once the frame is shown, so a test (or the clock) sees the state it belongs to.
  return new Promise((resolve) => {
    const img = $("frame");
    if (img.dataset.url === url) return resolve();
    img.onload = img.onerror = () => resolve();
    img.dataset.url = url;
    img.src = url;
  });
}

async function update(s) {
  state = s;
  hideError();
  render();
  await loadFrame(s.frame.url);
}

// -- what the teacher does -------------------------------------------------------------------

function act(name) {
  if (!state) return;
  flash(name);
  if (state.phase === "asking") {
    return send("POST", "/api/demonstrate", { action: name, request: state.request.id })
      .then(() => { if (running) schedule(); }).catch(() => {});
  }
  const last = state.last_step;
  if (last && last.correctable) {
    if (last.action === name) {
      showError({ message: `The robot already did ${name} at that step.` });
      return;
    }
    return send("POST", "/api/correct", { action: name, step: last.id })
      .then(() => { if (running) schedule(); }).catch(() => {});
  }
  if (state.phase === "idle" || state.phase === "done") {
    showError({ message: "No step to correct: press Start (or New trial) first." });
  }
}

function stepOnce() {
  if (!state) return Promise.resolve();
  if (state.phase === "idle" || state.phase === "done") {
    return send("POST", "/api/reset").catch(() => {});
  }
  if (state.phase !== "ready") return Promise.resolve();
  return send("POST", "/api/step").catch(() => {});
}

function setRunning(on) {
  running = on;
  $("btn-start").textContent = on ? "Pause" : "Start";
  $("btn-start").classList.toggle("running", on);
  if (on) {
    if (state && (state.phase === "idle" || state.phase === "done")) {
      send("POST", "/api/reset").then(schedule, () => {});
    } else {
      schedule();
    }
  } else if (timer) {
    clearTimeout(timer);
    timer = null;
  }
  if (state) render();
}

function schedule() {
  if (timer) clearTimeout(timer);
  if (!running) return;
  timer = setTimeout(tick, 1000 / Number($("speed").value));
}

async function tick() {
  timer = null;
  if (!running || !state) return;
  if (state.phase === "ready") {
    await stepOnce();
    if (state.phase === "asking") return;  // wait for the teacher; act() resumes the clock
    schedule();
  } else if (state.phase === "done") {
    if (state.outcome === "succeeded") {
      timer = setTimeout(() => { if (running) send("POST", "/api/reset").then(schedule, () => {}); }, 900);
    } else {
      setRunning(false);  // a failure or time-out: stop, so the teacher can correct the step
    }
  }
}

function flash(name) {
  const b = document.querySelector(`#keys button[data-action="${CSS.escape(name)}"]`);
  if (!b) return;
  b.classList.add("pressed");
  setTimeout(() => b.classList.remove("pressed"), 140);
}

// -- drawing ---------------------------------------------------------------------------------

function buildKeys() {
  const names = state.actions.map((a) => a.name).join(",");
  if (names === builtFor) return;
  builtFor = names;
  keyOf = {};
  const box = $("keys");
  box.innerHTML = "";
  state.actions.forEach((a, i) => {
    const b = document.createElement("button");
    b.className = `act a${i % 6}`;
    b.dataset.action = a.name;
    b.id = `btn-${i}`;
    const shown = a.keys.map((k) => KEY_LABEL[k] || k);
    b.title = `${a.name} (${shown.join(" or ")})`;
    b.innerHTML = `<kbd>${esc(shown.join(" "))}</kbd>${esc(a.name)}`;
    b.addEventListener("click", () => act(a.name));
    box.appendChild(b);
    for (const k of a.keys) keyOf[k] = a.name;
  });
}

const REASONS = {
  no_data: "it has no demonstrations yet",
  novel: "this state is far from everything it was shown",
  low_confidence: "its confidence is below the threshold here",
};

function keysHint() {
  return state.actions.map((a) => `<kbd>${esc(KEY_LABEL[a.keys[0]] || a.keys[0] || "")}</kbd> ${esc(a.name)}`).join(" · ");
}

function renderStatus() {
  const el = $("status"), text = $("status-text");
  el.dataset.phase = state.phase;
  el.className = "status" + (state.outcome ? " " + state.outcome : "");
  document.body.classList.toggle("asking", state.phase === "asking");
  const last = state.last_step;
  let msg;
  if (state.phase === "idle") {
    msg = "Press <b>Start</b> to begin a trial.";
  } else if (state.phase === "asking") {
    const r = state.request;
    const why = REASONS[r.reason] || esc(r.reason);
    const guess = r.reason === "low_confidence" && r.guess
      ? ` (its best guess: ${esc(r.guess)}, confidence ${r.confidence.toFixed(2)} ≤ ${r.threshold.toFixed(2)})` : "";
    msg = `The robot is not sure and asks what to do: ${keysHint()} — ${why}${guess}.`;
  } else if (state.phase === "done") {
    const what = { succeeded: "Success!", failed: "The episode failed.", truncated: "Out of time." }[state.outcome] || esc(state.outcome);
    msg = what + (last && last.correctable ? " Press an action to correct the robot's last step, or start a new trial." : (running ? " Next trial…" : " Press Start for a new trial."));
  } else if (last && last.source === "autonomous") {
    msg = `Acting on its own: <b>${esc(last.action)}</b> (${esc(last.label)}, confidence ${last.confidence.toFixed(2)}). Press an action to correct it.`;
  } else if (last) {
    msg = `Did what you said: <b>${esc(last.action)}</b>.` + (running ? "" : " Press Start or Step to go on.");
  } else {
    msg = running ? "Starting…" : "The robot is ready. Press Start, or Step for one step.";
  }
  text.innerHTML = msg;
}

function renderSide() {
  const c = state.counts;
  $("domain").textContent = state.domain;
  const d = state.description || "";
  $("description").textContent = d && !d.endsWith(".") ? d + "." : d;
  $("session-name").textContent = state.session;
  $("count-ce").textContent = c.ce;
  $("count-cd").textContent = c.cd;
  $("count-auto").textContent = c.autonomous;
  $("count-autonomy").textContent = `${Math.round(100 * c.autonomy)}%`;
  $("count-demos").textContent = c.demonstrations;
  $("count-trials").textContent = `${state.trials.succeeded} / ${state.trials.failed} / ${state.trials.truncated}`;
  $("options").checked = state.options;
  $("features").textContent = state.features
    ? "[" + state.features.map((v) => (Number.isInteger(v) ? String(v) : v.toFixed(2))).join(", ") + "]" : "–";
  const p = state.policy;
  if (!p.demonstrations) {
    $("policy-text").textContent = "No demonstrations yet: the robot will ask.";
  } else {
    const tags = p.labels.map((n, i) => {
      const col = p.choices[i].length > 1 ? "#5b5f97" : "#3a6ea5";
      return `<span class="tag" style="background:${col}" title="${esc(p.choices[i].join(", "))}">${esc(n)}</span>`;
    }).join("");
    const opt = p.option_classes.length ? `option classes: ${esc(p.option_classes.join(", "))}` : "no option class yet";
    $("policy-text").innerHTML = `Trained on ${p.demonstrations} demonstrations. Labels ${tags}<br>${opt}${p.complete ? " · complete (every threshold 0)" : ""}.`;
  }
  $("trail").innerHTML = state.trail_sources.map((s) => `<i class="${s}"></i>`).join("");
}

const logItems = [];
function renderLog(prev) {
  const last = state.last_step;
  if (last && (!prev || !prev.last_step || prev.last_step.id !== last.id || prev.last_step.source !== last.source)) {
    const label = { ce: "you: CE", cd: "you: CD", autonomous: "robot" }[last.source];
    const entry = `<span class="src ${last.source}">${label}</span><span>trial ${state.trial} step ${last.t}: ${esc(last.action)}</span>`;
    if (prev && prev.last_step && prev.last_step.id === last.id) logItems[0] = entry; else logItems.unshift(entry);
    logItems.length = Math.min(logItems.length, 30);
  }
  $("log").innerHTML = logItems.map((e) => `<li>${e}</li>`).join("");
}

let previous = null;
function render() {
  buildKeys();
  renderStatus();
  renderSide();
  renderLog(previous);
  previous = state;
  document.body.dataset.ready = "1";
}

function showError(err) {
  const el = $("error");
  el.textContent = err.message || String(err);
  el.hidden = false;
}
function hideError() { $("error").hidden = true; }

// -- wiring ------------------------------------------------------------------------------------

document.addEventListener("keydown", (e) => {
  if (e.target && e.target.tagName === "INPUT" && e.target.type !== "checkbox") return;
  if (e.ctrlKey || e.metaKey || e.altKey) return;
  if (keyOf[e.key]) { e.preventDefault(); act(keyOf[e.key]); }
  else if (e.key === " ") { e.preventDefault(); setRunning(!running); }
  else if (e.key === "s") { stepOnce(); }
  else if (e.key === "n") { send("POST", "/api/reset").catch(() => {}); }
});
$("btn-start").addEventListener("click", () => setRunning(!running));
$("btn-step").addEventListener("click", () => stepOnce());
$("btn-reset").addEventListener("click", () => send("POST", "/api/reset").then(() => { if (running) schedule(); }, () => {}));
$("speed").addEventListener("input", () => { $("speed-out").textContent = `${$("speed").value} steps/s`; });
$("options").addEventListener("change", (e) => {
  send("POST", "/api/options", { enabled: e.target.checked }).catch(() => { $("options").checked = !e.target.checked; });
});

api("GET", "/api/state").then(update).catch(showError);
