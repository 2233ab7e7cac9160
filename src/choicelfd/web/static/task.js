// choicelfd teaching console for any task: shows the environment's frame the server renders and
// posts the teacher's keys. The server holds the robot, the learner and the session; the buttons
// and keys come from the task's action names in /api/state. This page holds no algorithm.
"use strict";

const KEY_LABEL = { ArrowLeft: "←", ArrowRight: "→", ArrowUp: "↑", ArrowDown: "↓" };

let keyOf = {};        // keyboard key -> action name
let builtFor = "";     // the action names the buttons were made for

const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" }[c]));

// What common.js asks of the page.
const SUCCESS = "succeeded";
const IGNORE_MODIFIED_KEYS = true;
const actionText = esc;
const alreadyMessage = (name) => `The robot already did ${name} at that step.`;
const actionOfKey = (key) => keyOf[key];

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

function keysHint() {
  return state.actions.map((a) => `<kbd>${esc(KEY_LABEL[a.keys[0]] || a.keys[0] || "")}</kbd> ${esc(a.name)}`).join(" · ");
}

function renderStatus() {
  const text = $("status-text");
  renderPhase();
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
  $("domain").textContent = state.domain;
  const d = state.description || "";
  $("description").textContent = d && !d.endsWith(".") ? d + "." : d;
  renderCounts();
  $("count-trials").textContent = `${state.trials.succeeded} / ${state.trials.failed} / ${state.trials.truncated}`;
  $("features").textContent = state.features
    ? "[" + state.features.map((v) => (Number.isInteger(v) ? String(v) : v.toFixed(2))).join(", ") + "]" : "–";
  renderPolicy((n, i) => {
    const col = state.policy.choices[i].length > 1 ? "#5b5f97" : "#3a6ea5";
    return `<span class="tag" style="background:${col}" title="${esc(state.policy.choices[i].join(", "))}">${esc(n)}</span>`;
  }, esc);
  $("trail").innerHTML = state.trail_sources.map((s) => `<i class="${s}"></i>`).join("");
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

// -- wiring ------------------------------------------------------------------------------------

startConsole();
