// The pre-session check page (server/participants/check_socket.py): answers the server's pings
// at once with this clock, pings the server itself, paints the test frames at the next display
// refresh and reports each paint's requestAnimationFrame time, measures the refresh rate from
// the intervals of its animation frames, and reports that when asked. The server decides; a
// failed check reloads the page, which then shows the screen-out. Each step is announced on the
// window as a "coachable-check" event (what the browser tests read).

import { FrameQueue, decodeFrame, drawFrame } from "./frames.js";

const root = document.getElementById("check");
const M = JSON.parse(document.getElementById("check-messages").textContent);
const token = root.dataset.token;
const canvas = document.getElementById("check-canvas");
const ctx = canvas.getContext("2d");
const status = document.getElementById("check-status");
const PAGE_PINGS = 10;
const PAGE_PING_MS = 100;

/** The message ``key`` in the page's language with its {placeholders} filled in. */
function t(key, args = {}) {
  const message = M[`check.${key}`] ?? `⟦check.${key}⟧`;
  return message.replace(/\{(\w+)\}/g, (whole, name) => (name in args ? String(args[name]) : whole));
}

const now = () => performance.timeOrigin + performance.now();
const median = (xs) => {
  if (xs.length === 0) return null;
  const s = [...xs].sort((a, b) => a - b);
  const m = Math.floor(s.length / 2);
  return s.length % 2 ? s[m] : (s[m - 1] + s[m]) / 2;
};

const state = {
  ws: null,
  frames: new FrameQueue(),
  total: 0,
  painted: 0,
  rafs: [], // animation-frame times (ms), for the refresh rate
  measuring: true,
  pageRtts: [],
  pageOffsets: [], // page minus server clock, ms (NTP midpoint)
  done: false,
};

function announce(kind, detail = {}) {
  window.dispatchEvent(new CustomEvent("coachable-check", { detail: { kind, ...detail } }));
}

function send(message) {
  if (state.ws && state.ws.readyState === WebSocket.OPEN) state.ws.send(JSON.stringify(message));
}

// -- the display: every animation frame counts for the refresh rate, and paints what is due ----

function tick(timestamp) {
  if (state.measuring) state.rafs.push(timestamp);
  const next = state.frames.next(performance.timeOrigin + timestamp);
  if (next) {
    drawFrame(canvas, ctx, next.bitmap, null);
    send({ type: "shown", seq: next.header.seq, t: performance.timeOrigin + timestamp });
    state.painted += 1;
    status.textContent = t("frames", { i: state.painted, n: state.total });
  }
  if (state.measuring || state.frames.size > 0) requestAnimationFrame(tick);
}

function refreshHz() {
  const intervals = [];
  for (let i = 1; i < state.rafs.length; i += 1) intervals.push(state.rafs[i] - state.rafs[i - 1]);
  const typical = median(intervals);
  return typical && typical > 0 ? Math.min(1000, 1000 / typical) : null;
}

// -- the socket ------------------------------------------------------------------------------

function pingServer(id) {
  if (id >= PAGE_PINGS || state.done) return;
  send({ type: "ping", id, t: now() });
  setTimeout(() => pingServer(id + 1), PAGE_PING_MS);
}

async function frame(data) {
  const { header, png } = decodeFrame(data);
  const stream = state.frames.stream;
  const bitmap = await createImageBitmap(png);
  // Painted at the first display refresh after decoding, as the training page without playout.
  state.frames.add(stream, { header, bitmap, due: -Infinity });
}

function control(message) {
  switch (message.type) {
    case "welcome":
      state.total = message.frames;
      announce("welcome", message);
      pingServer(0);
      break;
    case "ping":
      send({ type: "pong", id: message.id, t: now() });
      break;
    case "pong": {
      const back = now();
      state.pageRtts.push(back - message.echo);
      state.pageOffsets.push((message.echo + back) / 2 - message.t); // page minus server
      break;
    }
    case "report_due": {
      state.measuring = false;
      const best = state.pageRtts.indexOf(Math.min(...state.pageRtts));
      const report = {
        type: "report",
        refresh_hz: refreshHz(),
        rtt_ms: median(state.pageRtts),
        offset_ms: best >= 0 ? state.pageOffsets[best] : null,
      };
      send(report);
      status.textContent = t("deciding");
      announce("report", report);
      break;
    }
    case "result":
      state.done = true;
      announce("result", message);
      if (message.passed) {
        status.textContent = t("passed");
        document.getElementById("check-actions").hidden = false;
        document.getElementById("check-continue").focus();
      } else {
        location.reload(); // the server shows the screen-out with what it measured
      }
      break;
    case "error":
      state.done = true;
      announce("error", message);
      showProblem(message.code === "not_checking" ? null : t("error", { code: message.code }));
      break;
    default:
      break;
  }
}

function showProblem(text) {
  if (text === null) {
    location.reload(); // the check is over already: the server shows the current page
    return;
  }
  state.measuring = false;
  status.textContent = text;
  const actions = document.getElementById("check-actions");
  const link = document.getElementById("check-continue");
  link.textContent = t("reload");
  actions.hidden = false;
}

function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  const ws = new WebSocket(`${scheme}://${location.host}/ws/check`);
  ws.binaryType = "arraybuffer";
  state.ws = ws;
  ws.addEventListener("open", () => ws.send(JSON.stringify({ type: "hello", token })));
  ws.addEventListener("message", (event) => {
    if (typeof event.data === "string") control(JSON.parse(event.data));
    else frame(event.data);
  });
  ws.addEventListener("close", () => {
    if (!state.done) {
      state.done = true;
      announce("lost");
      showProblem(t("lost"));
    }
  });
}

requestAnimationFrame(tick);
connect();
