// The training page: the live frames of the agent and the participant's feedback, advice and
// vetoes over the live protocol (docs/protocol.md; server/live/sim_client.py is the same page in
// Python). Frames are painted in requestAnimationFrame, at the time the playout buffer sets
// (playout.js), and each paint is reported with its time; every input is stamped with the time
// of its event, on the browser's clock. Each paint is also announced on the window as a
// "coachable-paint" event with its timing (what the browser tests and benchmarks/playout.py read).

import { FrameQueue, decodeFrame, drawFrame } from "./frames.js";
import { icon } from "./icons.js";
import { Playout } from "./playout.js";
import { PreferencePanel } from "./preferences.js";

const root = document.getElementById("training");
const M = JSON.parse(document.getElementById("messages").textContent);
const lang = root.dataset.lang;
const token = root.dataset.token;
const canvas = document.getElementById("canvas");
const ctx = canvas.getContext("2d");
const $ = (id) => document.getElementById(id);

const KEY_NAMES = {
  ArrowUp: "keys.arrow_up",
  ArrowDown: "keys.arrow_down",
  ArrowLeft: "keys.arrow_left",
  ArrowRight: "keys.arrow_right",
  "+": "keys.plus",
  "-": "keys.minus",
  " ": "keys.space",
};
const FATAL = new Set([
  "replaced", "unknown_token", "not_training", "worker_failed", "server_error",
  "storage_busy", "storage_failed",
]);
const RETRY_MS = [250, 500, 1000, 2000, 3000, 5000];
const GIVE_UP_MS = 120_000;
const OFFSET_SAMPLES = 30; // about half a minute of pings: long enough to meet a quick one

/** The message ``key`` in the page's language with its {placeholders} filled in. */
function t(key, args = {}) {
  const message = M[key] ?? `⟦${key}⟧`;
  return message.replace(/\{(\w+)\}/g, (whole, name) => (name in args ? String(args[name]) : whole));
}

/** The browser's clock in epoch milliseconds at an event (protocol: timeOrigin + timeStamp). */
const eventTime = (event) => performance.timeOrigin + event.timeStamp;
const now = () => performance.timeOrigin + performance.now();

const state = {
  ws: null,
  welcome: null,
  preferences: null, // the preference queries' panel (conditions with preferences)
  onScreen: null, // header of the frame painted last
  frames: new FrameQueue(), // decoded, waiting for a paint
  playout: new Playout(null),
  rafQueued: false,
  running: false,
  phase: null,
  connectedOnce: sessionStorage.getItem(`coachable-seq-${token.slice(0, 8)}`) !== null,
  lostAt: null,
  attempt: 0,
  fatal: false,
  countdownTimer: null,
  left: null, // interactions left in the episode on screen; null: no limit
  episode: null, // the number of the episode the last frame belonged to
  offsets: [], // arrival on this clock minus the server time a message carries, ms
};

// -- the server's clock ----------------------------------------------------------------------

/** One sample of this clock against the server's: a message stamped ``serverMs`` arrived now. */
function clockSample(serverMs) {
  state.offsets.push(now() - serverMs);
  if (state.offsets.length > OFFSET_SAMPLES) state.offsets.shift();
}

/** A time on the server's clock (ms) on this browser's clock; null before the first sample. */
function browserTime(serverMs) {
  if (state.offsets.length === 0) return null;
  // The network delay only adds to a sample, so the smallest recent one is the best offset;
  // only the recent ones, so a drifting clock is followed.
  return serverMs + Math.min(...state.offsets);
}

// -- connection ------------------------------------------------------------------------------

function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${scheme}://${location.host}/ws/live`);
  ws.binaryType = "arraybuffer";
  state.ws = ws;
  ws.addEventListener("open", () => {
    const last = sessionStorage.getItem(`coachable-seq-${token.slice(0, 8)}`);
    ws.send(
      JSON.stringify({
        type: "hello",
        token,
        resume: state.connectedOnce,
        last_seq: last === null ? null : Number(last),
      }),
    );
  });
  ws.addEventListener("message", (event) => {
    if (ws !== state.ws) return;
    if (typeof event.data === "string") control(JSON.parse(event.data));
    else frame(event.data);
  });
  ws.addEventListener("close", (event) => closed(ws, event));
}

function closed(ws, event) {
  if (ws !== state.ws) return;
  state.ws = null;
  state.running = false;
  updateButtons();
  if (state.fatal) return;
  if (event.code === 1008) {
    // The participant is no longer on a training page: the server shows the right one.
    location.reload();
    return;
  }
  state.lostAt ??= performance.now();
  if (performance.now() - state.lostAt > GIVE_UP_MS) {
    banner(t("training.reconnect_failed"), true);
    return;
  }
  banner(t("training.connection_lost"));
  const wait = RETRY_MS[Math.min(state.attempt, RETRY_MS.length - 1)];
  state.attempt += 1;
  setTimeout(connect, wait);
}

function send(message) {
  if (state.ws && state.ws.readyState === WebSocket.OPEN) {
    state.ws.send(JSON.stringify(message));
    return true;
  }
  return false;
}

// -- what the server sends -------------------------------------------------------------------

function control(message) {
  switch (message.type) {
    case "ping":
      send({ type: "pong", id: message.id, t: now() });
      clockSample(message.t);
      return;
    case "welcome":
      clockSample(message.t);
      welcome(message);
      return;
    case "run_start":
      runStart(message);
      return;
    case "countdown":
      countdown(message);
      return;
    case "episode_end":
      episodeEnd(message);
      return;
    case "run_end":
      runEnd(message);
      return;
    case "training_end":
      trainingEnd();
      return;
    case "query":
      state.preferences?.query(message);
      return;
    case "query_closed":
      state.preferences?.closed(message.ids);
      return;
    case "ack":
      ack(message);
      return;
    case "error":
      error(message);
      return;
    default:
      return;
  }
}

function welcome(message) {
  const reconnected = state.lostAt !== null;
  state.welcome = message;
  state.frames.restart(); // a new session numbers its frames from 1 again
  state.playout = new Playout(message.playout_max_ms);
  state.connectedOnce = true;
  state.lostAt = null;
  state.attempt = 0;
  if (reconnected || message.resumed) {
    banner(t("training.reconnected"));
    setTimeout(() => banner(null), 2000);
  } else {
    banner(null);
  }
  buildControls(message);
  if (message.kinds.includes("preference") && !state.preferences) {
    state.preferences = new PreferencePanel({ t, send, now, before: $("controls") });
  }
  if (message.pause_when_hidden && document.hidden) sendVisibility(now()); // connected hidden
}

function runStart(message) {
  state.phase = message.phase;
  $("phase").textContent =
    message.phase === "familiarization" ? t("familiarization.title") : t("training.title");
  $("hud-run").textContent =
    message.phase === "familiarization"
      ? t("familiarization.intro")
      : t("training.run", { i: message.run, n: message.runs });
  $("hud-episode").textContent = "";
  updateEpisodeControls();
}

function countdown(message) {
  state.running = false;
  state.preferences?.inCountdown(true);
  updateButtons();
  // The end the server set, on this clock: a countdown that arrives late (resent after a
  // reconnect, or held up on the way) shows the seconds really left, not all of them.
  const ends = browserTime(message.ends_at) ?? now() + message.seconds * 1000;
  const most = Math.ceil(message.seconds);
  const key = $("message").dataset.after === "run" ? "training.next_run" : "training.next_episode";
  const first = !$("message").dataset.after;
  const startsIn =
    state.phase === "familiarization" ? "familiarization.starts_in" : "training.starts_in";
  clearSent();
  showMessage();
  clearInterval(state.countdownTimer);
  const tick = () => {
    const left = Math.min(most, Math.max(0, Math.ceil((ends - now()) / 1000)));
    if (first) {
      $("message-text").textContent = t(startsIn, { s: left });
      $("countdown").textContent = "";
    } else {
      $("countdown").textContent = t(key, { s: left });
    }
    if (left <= 0) clearInterval(state.countdownTimer);
  };
  tick();
  state.countdownTimer = setInterval(tick, 200);
}

function episodeEnd(message) {
  state.running = false;
  updateButtons();
  clearSent();
  // Success / Failure only for an episode that ran to its end, not for one the participant
  // reset or finished.
  const judged =
    message.success !== null && message.outcome !== "reset" && message.outcome !== "finished";
  const outcome = $("outcome");
  outcome.textContent = judged ? t(message.success ? "training.success" : "training.failure") : "";
  outcome.className = `outcome ${judged ? (message.success ? "good" : "bad") : ""}`;
  $("message-text").textContent =
    message.outcome === "reset" && message.counted
      ? t(message.episode >= message.episodes ? "training.reset_last" : "training.reset_counted", {
          i: message.episode,
          n: message.episodes,
          left: message.episodes - message.episode,
        })
      : t("training.episode_over");
  $("countdown").textContent = "";
  $("message").dataset.after = "episode";
  showMessage();
}

function runEnd(message) {
  state.running = false;
  updateButtons();
  clearSent();
  // Between runs the panel names the run that is over, not its last episode.
  $("hud-episode").textContent = "";
  if (message.phase === "training") {
    $("hud-run").textContent = t("training.run_done", { i: message.run, n: message.runs });
  }
  $("outcome").textContent = "";
  $("countdown").textContent = "";
  if (message.phase === "familiarization") {
    $("message-text").textContent = t("familiarization.done");
    $("message").dataset.after = "";
  } else {
    $("message-text").textContent = message.more ? t("training.run_over") : t("training.finished");
    $("message").dataset.after = message.more ? "run" : "";
  }
  showMessage();
}

function trainingEnd() {
  state.fatal = true; // nothing to reconnect to: the flow moves on
  $("outcome").textContent = "";
  $("message-text").textContent = t("training.finished");
  $("countdown").textContent = "";
  showMessage();
  setTimeout(() => location.reload(), 800);
}

function ack(message) {
  if (state.preferences?.reply(message)) return;
  if (message.interactions_left !== undefined) showLeft(message.interactions_left);
  const labels = {
    feedback: null,
    advice: () => t("training.sent_advice", { action: actionLabel(state.lastAdvice) }),
    veto: () => t("training.sent_veto"),
  };
  if (message.kind === "feedback") {
    $("sent").textContent = state.lastFeedback > 0 ? t("training.sent_good") : t("training.sent_bad");
  } else if (labels[message.kind]) {
    $("sent").textContent = labels[message.kind]();
  }
  $("sent").className = "sent";
}

function error(message) {
  state.preferences?.reply(message);
  if (message.code.startsWith("storage_") && message.ref) {
    // The event is kept and retried: its ack comes once it is committed.
    $("sent").textContent = t("errors.storage_pending");
    $("sent").className = "sent";
    return;
  }
  const text = M[`errors.${message.code}`] ?? t("errors.refused");
  if (FATAL.has(message.code)) {
    state.fatal = message.code !== "unknown_token" && message.code !== "not_training";
    if (message.code === "unknown_token" || message.code === "not_training") {
      location.reload();
      return;
    }
    banner(text, true);
    return;
  }
  $("sent").textContent = text;
  $("sent").className = "sent refused";
}

// -- frames ----------------------------------------------------------------------------------

async function frame(data) {
  const arrived = now();
  const { header, png } = decodeFrame(data);
  if (header.type === "clip_frame") return state.preferences?.keep(header.seq, png, true);
  state.preferences?.keep(header.seq, png);
  const stream = state.frames.stream;
  const atOnce = state.playout.arrive(header);
  const bitmap = await createImageBitmap(png);
  const ready = now();
  const { due, delay } = state.playout.schedule(ready, browserTime(header.t), atOnce);
  // A frame decoded after a newer one was painted is dropped: the screen never steps back.
  if (!state.frames.add(stream, { header, bitmap, due, delay, arrived, ready })) return;
  if (!state.running) {
    state.running = true;
    state.preferences?.inCountdown(false);
    hideMessage();
    clearSent(); // "no episode is running" and the last episode's notes are over
    updateButtons();
  }
  if (!state.rafQueued) {
    state.rafQueued = true;
    requestAnimationFrame(paint);
  }
}

function paint(timestamp) {
  const painted = performance.timeOrigin + timestamp;
  const next = state.frames.next(painted);
  // Frames still waiting for their time are looked at again at the next display refresh.
  state.rafQueued = state.frames.size > 0;
  if (state.rafQueued) requestAnimationFrame(paint);
  if (!next) return;
  const { header, bitmap } = next;
  if (drawFrame(canvas, ctx, bitmap, header.overlay)) {
    canvas.style.aspectRatio = `${canvas.width} / ${canvas.height}`;
    canvas.style.setProperty("--aspect", String(canvas.width / canvas.height));
  }
  state.onScreen = header;
  showPlanned(header);
  send({ type: "shown", seq: header.seq, t: performance.timeOrigin + timestamp });
  sessionStorage.setItem(`coachable-seq-${token.slice(0, 8)}`, String(header.seq));
  hud(header);
  const { arrived, ready, due, delay } = next;
  const detail = { seq: header.seq, step: header.step, arrived, ready, due, delay, painted };
  window.dispatchEvent(new CustomEvent("coachable-paint", { detail }));
}

function hud(header) {
  const episode = `${header.phase} ${header.run} ${header.episode}`;
  if (state.episode !== episode) {
    // A new episode: what was said about the last one (no interactions left) is over.
    if (state.episode !== null) clearSent();
    state.episode = episode;
  }
  if (header.phase === "training") {
    $("hud-run").textContent = t("training.run", { i: header.run, n: header.runs });
    $("hud-episode").textContent = t("training.episode", { i: header.episode, n: header.episodes });
  } else {
    $("hud-episode").textContent = "";
  }
  if (state.phase !== header.phase) {
    state.phase = header.phase;
    $("phase").textContent =
      header.phase === "familiarization" ? t("familiarization.title") : t("training.title");
    updateEpisodeControls();
  }
  showLeft(header.interactions_left);
}

/** An env without an overlay of its own (``header.overlay`` null): the planned action's icon
 * and label beside the picture, and its advice button lit. */
function showPlanned(header) {
  const action =
    (!header.overlay && state.welcome?.actions.find((a) => a.index === header.planned)) || null;
  const box = $("planned");
  box.hidden = !action;
  root.classList.toggle("names-plan", Boolean(action));
  if (action) {
    const label = action.label[lang] ?? action.label.en;
    const text = document.createElement("span");
    text.textContent = t("training.planned", { action: label });
    box.replaceChildren(icon(action.icon), text);
    box.dataset.action = String(action.index);
  }
  for (const b of root.querySelectorAll(".row.advice button")) {
    b.classList.toggle("lit", action !== null && b.dataset.action === String(action.index));
  }
}

function showLeft(left) {
  $("hud-left").textContent =
    left === null ? t("training.unlimited") : t("training.interactions_left", { n: left });
  if (left !== state.left) {
    state.left = left;
    updateButtons();
  }
}

// -- the participant's inputs ----------------------------------------------------------------

function interact(kind, fields, event) {
  if (!state.running) {
    $("sent").textContent = t("errors.not_running");
    $("sent").className = "sent refused";
    return;
  }
  const message = { type: kind, id: crypto.randomUUID(), t: eventTime(event), ...fields };
  if (state.onScreen) message.frame = state.onScreen.seq;
  if (kind === "feedback") state.lastFeedback = fields.value;
  if (kind === "advice") state.lastAdvice = fields.action;
  send(message);
}

function actionLabel(index) {
  const action = state.welcome?.actions.find((a) => a.index === index);
  return action ? (action.label[lang] ?? action.label.en) : "";
}

function keyNames(keys) {
  return keys.map((k) => (KEY_NAMES[k] ? t(KEY_NAMES[k]) : k)).join(", ");
}

function button({ label, text, iconName, className, onClick, testid }) {
  const b = document.createElement("button");
  b.type = "button";
  b.className = `button ${className ?? ""}`;
  b.setAttribute("aria-label", label);
  b.title = label;
  if (testid) b.dataset.testid = testid;
  if (iconName) b.append(icon(iconName));
  if (text) {
    const span = document.createElement("span");
    span.textContent = text;
    b.append(span);
  }
  b.addEventListener("click", (event) => {
    // A mouse click leaves no focus behind: Enter or space afterwards must not press the
    // button again (a key press is an interaction of its own). Keyboard presses keep it.
    if (event.detail > 0) b.blur();
    onClick(event);
  });
  return b;
}

function buildControls(welcome) {
  const controls = $("controls");
  controls.replaceChildren();
  const keys = $("keys");
  keys.replaceChildren();
  const addKey = (text) => {
    const li = document.createElement("li");
    li.textContent = text;
    keys.append(li);
  };
  if (welcome.kinds.includes("feedback")) {
    const row = document.createElement("div");
    row.className = "row feedback";
    row.append(
      button({
        label: t("training.good_label"),
        text: t("training.good"),
        iconName: "thumb-up",
        className: "interact teach good",
        testid: "good",
        onClick: (e) => interact("feedback", { value: 1 }, e),
      }),
      button({
        label: t("training.bad_label"),
        text: t("training.bad"),
        iconName: "thumb-down",
        className: "interact teach bad",
        testid: "bad",
        onClick: (e) => interact("feedback", { value: -1 }, e),
      }),
    );
    controls.append(row);
    addKey(t("training.keys_feedback"));
  }
  if (welcome.kinds.includes("advice")) {
    const heading = document.createElement("p");
    heading.className = "controls-heading";
    heading.textContent = t("training.advice");
    const row = document.createElement("div");
    row.className = "row advice";
    for (const action of welcome.actions) {
      const label = action.label[lang] ?? action.label.en;
      row.append(
        button({
          label: t("training.advise_label", { action: label, key: keyNames(action.keys) }),
          text: label,
          iconName: action.icon,
          className: "interact teach",
          testid: `advise-${action.name}`,
          onClick: (e) => interact("advice", { action: action.index }, e),
        }),
      );
      row.lastChild.dataset.action = String(action.index);
    }
    row.style.setProperty("--columns", String(adviceColumns(welcome.actions.length)));
    controls.append(heading, row);
    const keys = welcome.actions.map(
      (action) => `${keyNames(action.keys)}: ${action.label[lang] ?? action.label.en}`,
    );
    addKey(t("training.keys_advice", { keys: keys.join("; ") }));
  }
  if (welcome.kinds.includes("veto")) {
    controls.append(
      button({
        label: t("training.veto_label"),
        text: t("training.veto"),
        iconName: "stop",
        className: "interact teach veto",
        testid: "veto",
        onClick: (e) => interact("veto", {}, e),
      }),
    );
    addKey(t("training.keys_veto"));
  }
  updateEpisodeControls();
  updateButtons();
}

function updateEpisodeControls() {
  const welcome = state.welcome;
  const box = $("episode-controls");
  box.replaceChildren();
  if (!welcome) return;
  if (welcome.resettable && state.phase !== "familiarization") {
    const hint = document.createElement("p");
    hint.className = "hint reset-hint";
    hint.id = "reset-hint";
    hint.dataset.testid = "reset-hint";
    // Said before the press: a reset ends the episode, which counts as one of the run's.
    hint.textContent = t("training.reset_hint", { n: welcome.episodes });
    const reset = button({
      label: t("training.reset_label"),
      text: t("training.reset"),
      iconName: "reset",
      className: "interact secondary",
      testid: "reset",
      onClick: (e) => {
        if (state.running) send({ type: "reset", t: eventTime(e) });
      },
    });
    reset.setAttribute("aria-describedby", "reset-hint");
    box.append(reset, hint);
  }
  if (state.phase === "familiarization") {
    box.append(
      button({
        label: t("familiarization.end"),
        text: t("familiarization.end"),
        iconName: "check",
        className: "secondary",
        testid: "finish",
        onClick: (e) => send({ type: "finish", t: eventTime(e) }),
      }),
    );
  } else if (welcome.stoppable) {
    box.append(
      button({
        label: t("training.finish_label"),
        text: t("training.finish"),
        iconName: "flag",
        className: "secondary",
        testid: "finish",
        onClick: (e) => {
          const t0 = eventTime(e);
          if (window.confirm(t("training.finish_confirm"))) send({ type: "finish", t: t0 });
        },
      }),
    );
  }
  updateButtons();
}

function updateButtons() {
  const spent = state.left === 0;
  for (const b of root.querySelectorAll("button.interact")) {
    // Feedback, advice and vetoes also wait for the next episode once none are left.
    b.disabled = !state.running || (spent && b.classList.contains("teach"));
  }
}

/** Columns of the advice buttons: all in one row up to three, else rows of equal length. */
function adviceColumns(count) {
  return count <= 3 ? count : Math.ceil(count / Math.ceil(count / 3));
}

function onKey(event) {
  const welcome = state.welcome;
  if (!welcome || event.ctrlKey || event.metaKey || event.altKey) return;
  if (event.target instanceof HTMLInputElement || event.target instanceof HTMLTextAreaElement) return;
  if (state.preferences?.onKey(event)) return;
  const key = event.key;
  let handled = null;
  if (welcome.kinds.includes("feedback")) {
    if ((welcome.feedback_keys.good ?? []).includes(key)) handled = ["feedback", { value: 1 }];
    else if ((welcome.feedback_keys.bad ?? []).includes(key)) handled = ["feedback", { value: -1 }];
  }
  if (!handled && welcome.kinds.includes("advice")) {
    const action = welcome.actions.find((a) => a.keys.includes(key));
    if (action) handled = ["advice", { action: action.index }];
  }
  if (!handled && key === " " && welcome.kinds.includes("veto")) handled = ["veto", {}];
  if (!handled) return;
  event.preventDefault(); // no scrolling, no second press through a focused button
  if (event.repeat) return; // a held key is one press
  interact(handled[0], handled[1], event);
}

// -- messages on the page --------------------------------------------------------------------

function banner(text, withReload = false) {
  const el = $("banner");
  if (!text) {
    el.hidden = true;
    el.replaceChildren();
    return;
  }
  el.hidden = false;
  el.className = `banner ${withReload ? "fatal" : ""}`;
  el.replaceChildren(document.createTextNode(text));
  if (withReload) {
    const b = document.createElement("button");
    b.type = "button";
    b.className = "button";
    b.textContent = t("buttons.reload");
    b.addEventListener("click", () => location.reload());
    el.append(" ", b);
  }
}

/** Clear the note under the buttons: what it said (sent, refused) is over. */
function clearSent() {
  $("sent").textContent = "";
  $("sent").className = "sent";
}

function showMessage() {
  $("message").hidden = false;
}

function hideMessage() {
  clearInterval(state.countdownTimer);
  $("message").hidden = true;
  $("message-text").textContent = "";
  $("outcome").textContent = "";
  $("countdown").textContent = "";
  $("message").dataset.after = "";
}

// -- Attention and engagement: hidden, focus, fullscreen, idle (web/static/attention.js) -------
import { unloading, watchAttention } from "./attention.js";

window.addEventListener("keydown", onKey);
banner(t("training.connecting"));
// The page connects once the attention watch says the training may start: where the study asks
// for fullscreen, its dialog holds the first countdown until the participant answered it.
watchAttention(root, M).then(connect);

// Where the study pauses the episode while the page is hidden, the page says when it is hidden
// and shown again; the steps wait meanwhile (docs/protocol.md, "visibility"). A page that is
// unloading (a reload, leaving the page) says nothing: its socket closes, which pauses the steps.
function sendVisibility(t) {
  send({ type: "visibility", hidden: document.hidden, t });
}
document.addEventListener("visibilitychange", (e) => {
  if (state.welcome?.pause_when_hidden && !unloading()) sendVisibility(eventTime(e));
});
