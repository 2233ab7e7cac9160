// choicelfd teaching console, the part every page shares: the request queue, the teacher's turns
// (answer, correct, step, the clock), the log of steps and the wiring of the controls. The page's
// own script, loaded after this one, gives what differs: update(s) and render() (what it draws),
// flash(action), actionText(action) (how an action reads), alreadyMessage(action),
// actionOfKey(key), SUCCESS (the outcome after which the clock starts the next trial by itself)
// and IGNORE_MODIFIED_KEYS; it then calls startConsole(). The server holds the robot, the learner and the session; no algorithm here.
"use strict";

let state = null;      // the last /api/state
let running = false;   // the clock: advance the robot by itself
let queue = Promise.resolve();  // one request at a time, in order
let timer = null;

const $ = (id) => document.getElementById(id);

const REASONS = {
  no_data: "it has no demonstrations yet",
  novel: "this state is far from everything it was shown",
  low_confidence: "its confidence is below the threshold here",
};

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

// -- what the teacher does -------------------------------------------------------------------

function act(action) {
  if (!state) return;
  flash(action);
  if (state.phase === "asking") {
    return send("POST", "/api/demonstrate", { action, request: state.request.id })
      .then(() => { if (running) schedule(); }).catch(() => {});
  }
  const last = state.last_step;
  if (last && last.correctable) {
    if (last.action === action) {
      showError({ message: alreadyMessage(action) });
      return;
    }
    return send("POST", "/api/correct", { action, step: last.id })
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
  render();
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
    if (state.outcome === SUCCESS) {
      // A clean success: start the next trial after a short look.
      timer = setTimeout(() => { if (running) send("POST", "/api/reset").then(schedule, () => {}); }, 900);
    } else {
      setRunning(false);  // a failure or time-out: stop, so the teacher can correct the step
    }
  }
}

// -- the text around the page's own views ---------------------------------------------------

function renderPhase() {
  // The status bar's phase and outcome (the page writes its message into #status-text).
  const el = $("status");
  el.dataset.phase = state.phase;
  el.className = "status" + (state.outcome ? " " + state.outcome : "");
  document.body.classList.toggle("asking", state.phase === "asking");
}

function renderCounts() {
  const c = state.counts;
  $("session-name").textContent = state.session;
  $("count-ce").textContent = c.ce;
  $("count-cd").textContent = c.cd;
  $("count-auto").textContent = c.autonomous;
  $("count-autonomy").textContent = `${Math.round(100 * c.autonomy)}%`;
  $("count-demos").textContent = c.demonstrations;
  $("options").checked = state.options;
}

function renderPolicy(tag, text) {
  // The policy's summary; tag(label, i) draws a label, text(s) escapes a name as the page needs.
  const p = state.policy;
  if (!p.demonstrations) {
    $("policy-text").textContent = "No demonstrations yet: the robot will ask.";
  } else {
    const tags = p.labels.map(tag).join("");
    const opt = p.option_classes.length ? `option classes: ${text(p.option_classes.join(", "))}` : "no option class yet";
    $("policy-text").innerHTML = `Trained on ${p.demonstrations} demonstrations. Labels ${tags}<br>${opt}${p.complete ? " · complete (every threshold 0)" : ""}.`;
  }
}

// -- the log and the errors ------------------------------------------------------------------

const logItems = [];
function renderLog(prev) {
  const last = state.last_step;
  if (last && (!prev || !prev.last_step || prev.last_step.id !== last.id || prev.last_step.source !== last.source)) {
    const label = { ce: "you: CE", cd: "you: CD", autonomous: "robot" }[last.source];
    const entry = `<span class="src ${last.source}">${label}</span><span>trial ${state.trial} step ${last.t}: ${actionText(last.action)}</span>`;
    if (prev && prev.last_step && prev.last_step.id === last.id) logItems[0] = entry; else logItems.unshift(entry);
    logItems.length = Math.min(logItems.length, 30);
  }
  $("log").innerHTML = logItems.map((e) => `<li>${e}</li>`).join("");
}

function showError(err) {
  const el = $("error");
  el.textContent = err.message || String(err);
  el.hidden = false;
}
function hideError() { $("error").hidden = true; }

// -- wiring ------------------------------------------------------------------------------------

function startConsole() {
  document.addEventListener("keydown", (e) => {
    if (e.target && e.target.tagName === "INPUT" && e.target.type !== "checkbox") return;
    if (IGNORE_MODIFIED_KEYS && (e.ctrlKey || e.metaKey || e.altKey)) return;
    const action = actionOfKey(e.key);
    if (action) { e.preventDefault(); act(action); }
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
}
