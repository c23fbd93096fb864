// The read-only live view: the frames one participant is sent, mirrored over /ws/admin/live/{id}.
// Nothing is ever sent back; the server closes the socket if anything is.

import { FrameQueue, decodeFrame, drawFrame } from "/static/frames.js";

const root = document.getElementById("live");
const participant = root.dataset.participant;
const canvas = document.getElementById("canvas");
const ctx = canvas.getContext("2d");
const $ = (id) => document.getElementById(id);
const RETRY_MS = 1000;
const BADGE_MS = 1500;

const state = {
  welcome: null,
  via: null, // the server process whose live view this one relays (null: this one)
  frames: new FrameQueue(), // decoded, waiting for the next paint
  rafQueued: false,
  header: null,
  received: 0,
  skipped: 0,
  lastSeq: null,
  seen: new Set(),
  counts: new Map(), // episode key -> {good, bad, advice, veto, refused}
  countdown: null,
};

function status(text, problem = false) {
  $("status").textContent = text;
  $("status").className = problem ? "status problem" : "status";
}

function notice(text) {
  const el = $("notice");
  el.hidden = !text;
  el.textContent = text ?? "";
}

function actionName(index) {
  const action = state.welcome?.actions.find((a) => a.index === index);
  return action ? `${action.glyph} ${action.label.en ?? action.name}` : index === null ? "–" : String(index);
}

// -- the socket -------------------------------------------------------------------------------

function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${scheme}://${location.host}/ws/admin/live/${participant}`);
  ws.binaryType = "arraybuffer";
  state.frames.restart();
  ws.addEventListener("message", (event) => {
    if (typeof event.data === "string") control(JSON.parse(event.data));
    else frame(event.data);
  });
  ws.addEventListener("close", (event) => {
    if (event.code === 1008) {
      status(`The server refused the live view: ${event.reason || "not allowed"}.`, true);
      return;
    }
    status("The connection to the server was lost; reconnecting…", true);
    setTimeout(connect, RETRY_MS);
  });
}

function control(message) {
  switch (message.type) {
    case "relayed":
      // The session runs on another server process, whose live view this one forwards.
      state.via = message.process ? message.process.name : null;
      return;
    case "watching":
      status(state.via ? `Watching the participant's screen on ${state.via}.` : "Watching the participant's screen.");
      return;
    case "idle":
      state.frames.restart();
      status("The participant is not training right now; the view starts when they do.");
      notice("Not training");
      return;
    case "welcome":
      state.welcome = message;
      state.frames.restart(); // the session the view follows numbers its frames from 1
      $("hud-condition").textContent = `${message.env}, ${message.kinds.join(" + ")}, ${message.step_wait_ms} ms`;
      return;
    case "run_start":
      $("hud-phase").textContent = message.phase;
      $("hud-run").textContent = message.phase === "training" ? `${message.run} / ${message.runs}` : "–";
      return;
    case "countdown":
      startCountdown(message);
      return;
    case "episode_end": {
      const judged = message.success === null ? "" : message.success ? ", success" : ", failure";
      notice(`Episode ${message.episode} over: ${message.outcome}, return ${message.ret.toFixed(1)}${judged}`);
      return;
    }
    case "run_end":
      notice(message.more ? `Run ${message.run} over` : "The last run is over");
      return;
    case "training_end":
      notice("Training finished");
      return;
    case "error":
      status(`The session reported: ${message.message}`, true);
      return;
    case "interaction":
      interaction(message);
      return;
    case "query": {
      const clip = (c) => `episode ${c.episode + 1}, steps ${c.first}–${c.last}`;
      notice(`Preference query ${message.id}: ${clip(message.left)} or ${clip(message.right)}`);
      return;
    }
    case "query_answered":
      notice(`Preference query ${message.id} answered: ${message.answer} (${message.response_s.toFixed(1)} s)`);
      return;
    default:
      return;
  }
}

function startCountdown(message) {
  clearInterval(state.countdown);
  const ends = performance.now() + message.seconds * 1000;
  const tick = () => {
    const left = Math.max(0, Math.ceil((ends - performance.now()) / 1000));
    notice(`Episode ${message.episode} starts in ${left} s`);
    if (left <= 0) clearInterval(state.countdown);
  };
  tick();
  state.countdown = setInterval(tick, 250);
}

// -- frames -----------------------------------------------------------------------------------

async function frame(data) {
  const { header, png } = decodeFrame(data);
  if (state.lastSeq !== null && header.seq > state.lastSeq + 1) state.skipped += header.seq - state.lastSeq - 1;
  state.lastSeq = header.seq;
  state.received += 1;
  const stream = state.frames.stream;
  const bitmap = await createImageBitmap(png);
  // A frame decoded after a newer one was painted is dropped, as on the participant's page.
  if (!state.frames.add(stream, { header, bitmap, due: -Infinity })) return;
  if (!state.rafQueued) {
    state.rafQueued = true;
    requestAnimationFrame(paint);
  }
}

function paint() {
  state.rafQueued = false;
  const next = state.frames.next(Infinity);
  if (!next) return;
  const { header, bitmap } = next;
  drawFrame(canvas, ctx, bitmap, header.overlay);
  clearInterval(state.countdown);
  notice(null);
  state.header = header;
  hud(header);
}

const episodeKey = (phase, run, episode) => `${phase}-${run}-${episode}`;

function counts(key) {
  if (!state.counts.has(key)) state.counts.set(key, { good: 0, bad: 0, advice: 0, veto: 0, refused: 0 });
  return state.counts.get(key);
}

function hud(header) {
  $("hud-phase").textContent = header.phase;
  $("hud-run").textContent = header.phase === "training" ? `${header.run} / ${header.runs}` : "–";
  $("hud-episode").textContent = `${header.episode} / ${header.episodes}`;
  $("hud-step").textContent = String(header.step);
  $("hud-planned").textContent = actionName(header.planned);
  $("hud-left").textContent = header.interactions_left === null ? "unlimited" : String(header.interactions_left);
  const c = counts(episodeKey(header.phase, header.run, header.episode));
  $("hud-interactions").textContent = `${c.good} good, ${c.bad} bad, ${c.advice} advice, ${c.veto} vetoes, ${c.refused} refused`;
  $("hud-frames").textContent = `${state.received} received, ${state.skipped} skipped`;
}

// -- what the participant pressed -------------------------------------------------------------

function describe(m) {
  if (m.kind === "feedback") return m.value > 0 ? ["+ good", "good"] : ["− bad", "bad"];
  if (m.kind === "advice") return [`advice ${actionName(m.action)}`, "advice"];
  return ["veto", "veto"];
}

function interaction(m) {
  if (state.seen.has(m.id)) return;
  state.seen.add(m.id);
  const [text, kind] = describe(m);
  const c = counts(episodeKey(m.phase, m.run, m.episode));
  if (!m.accepted) c.refused += 1;
  else c[kind] += 1;
  if (state.header) hud(state.header);
  const li = document.createElement("li");
  li.className = m.accepted ? kind : "refused";
  li.textContent = `episode ${m.episode}, step ${m.step}: ${text}${m.accepted ? "" : ` (refused: ${m.reason})`}`;
  $("events").prepend(li);
  if (!m.live) return; // pressed before the view opened: listed, not flashed
  // Flashed in the row under the frame (watching.css), where it hides nothing the participant sees.
  const badge = document.createElement("span");
  badge.className = `badge ${m.accepted ? kind : "refused"}`;
  badge.dataset.testid = "badge";
  badge.textContent = text;
  $("badges").append(badge);
  setTimeout(() => badge.remove(), BADGE_MS);
}

connect();
