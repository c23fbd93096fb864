// The replay player: a recorded episode re-rendered on the server frame by frame, played at the
// pace it was shown, with the participant's feedback and advice marked at their corrected times.

const $ = (id) => document.getElementById(id);
const root = $("replay");
const episodeId = root.dataset.episode;
const canvas = $("canvas");
const ctx = canvas.getContext("2d");
const slider = $("slider");
const speed = $("speed");
const svg = $("timeline");
const SVG = "http://www.w3.org/2000/svg";
const PREFETCH = 8;
const KEEP = 200; // PNGs kept around the frame shown
const HOLD = 0.6; // seconds of episode time a reached mark stays on the playing frame

let T = null; // the timeline
const blobs = new Map(); // frame -> Promise<Blob>
const state = { k: 0, clock: 0, playing: false, last: null, drawing: 0, cursor: null };

function status(text, problem = false) {
  $("status").textContent = text;
  $("status").className = problem ? "status problem" : "status";
}

function notice(text) {
  $("notice").hidden = !text;
  $("notice").textContent = text ?? "";
}

const fixed = (x, digits = 2) => (x === null || x === undefined ? "–" : Number(x).toFixed(digits));
const lastPlayable = () => T.frames.playable - 1;
const frameEnd = (k) => (k + 1 < T.frames.count ? T.frames.t[k + 1] : T.duration);

function actionText(index) {
  const a = T.actions[index];
  return a ? `${a.glyph} ${a.label.en ?? a.name}` : "–";
}

function markText(i) {
  if (i.kind === "feedback") return i.value > 0 ? "+ good" : "− bad";
  if (i.kind === "advice") return `advice ${actionText(i.action)}`;
  return "veto";
}

function markClass(i) {
  const kind = i.kind === "feedback" ? (i.value > 0 ? "good" : "bad") : i.kind;
  return i.accepted ? kind : `${kind} refused`;
}

// -- frames -----------------------------------------------------------------------------------

function blob(k) {
  if (!blobs.has(k)) {
    const url = T.frames.url.replace("{k}", String(k));
    const loading = fetch(url, { credentials: "same-origin" }).then((r) => {
      if (!r.ok) throw new Error(`frame ${k}: HTTP ${r.status}`);
      return r.blob();
    });
    loading.catch(() => blobs.delete(k));
    blobs.set(k, loading);
    for (const j of blobs.keys()) if (Math.abs(j - k) > KEEP) blobs.delete(j);
  }
  return blobs.get(k);
}

async function paintFrame(k) {
  const token = ++state.drawing;
  if (k > lastPlayable()) {
    ctx.fillStyle = "#dde2ea";
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    notice("The replay is not exact from here on: see the stored observations below.");
    return;
  }
  try {
    const bitmap = await createImageBitmap(await blob(k));
    if (token === state.drawing) ctx.drawImage(bitmap, 0, 0);
    bitmap.close();
    if (token === state.drawing) notice(null);
  } catch (err) {
    if (token === state.drawing) status(`A frame could not be loaded (${err.message}).`, true);
  }
  for (let j = k + 1; j <= Math.min(k + PREFETCH, lastPlayable()); j += 1) blob(j);
}

/** Show frame ``k``; the playback clock moves to its start unless the player is running. */
function show(k, keepClock = false) {
  const n = T.frames.count;
  k = Math.max(0, Math.min(k, n - 1));
  if (!keepClock) state.clock = T.frames.t[k];
  state.k = k;
  slider.value = String(k);
  paintFrame(k);
  hud(k);
  badges(k);
  cursor();
  for (const tr of $("events").tBodies[0].rows) tr.classList.toggle("current", Number(tr.dataset.frame) === k);
}

function hud(k) {
  const steps = T.steps.length;
  $("step-counter").textContent = k < steps ? `${k} / ${steps}` : `${k} / ${steps} (end)`;
  $("hud-time").textContent = `${fixed(T.frames.t[k])} s`;
  const step = T.steps[k];
  $("hud-planned").textContent = step ? actionText(step.planned) : "–";
  $("hud-executed").textContent = step ? actionText(step.executed) : "–";
  $("hud-reward").textContent = step ? fixed(step.reward) : "–";
  $("hud-return").textContent = step ? fixed(step.return) : k > 0 ? fixed(T.steps[k - 1].return) : "–";
  $("hud-observation").textContent = step ? step.observation.map((x) => fixed(x, 3)).join(", ") : "–";
  const credited = [];
  for (const i of T.interactions) {
    for (const [s, w] of i.credited) if (s === k) credited.push(`${markText(i)} (${fixed(w)})`);
  }
  $("hud-credited").textContent = credited.length ? credited.join("; ") : "–";
}

/** Under the frame: while playing, the marks just reached; paused, those pressed on this frame. */
function badges(k) {
  const shown = state.playing
    ? T.interactions.filter((i) => i.t <= state.clock && state.clock - i.t < HOLD)
    : T.interactions.filter((i) => i.frame === k);
  const box = $("badges");
  const key = shown.map((i) => i.id).join(",");
  if (box.dataset.marks === key) return;
  box.dataset.marks = key;
  box.replaceChildren(
    ...shown.map((i) => {
      const span = document.createElement("span");
      span.className = `badge ${markClass(i)}`;
      span.dataset.testid = "frame-mark";
      span.textContent = `${markText(i)}${i.accepted ? "" : " (refused)"}`;
      return span;
    }),
  );
}

// -- the timeline ------------------------------------------------------------------------------

function el(name, attrs = {}, parent = svg) {
  const node = document.createElementNS(SVG, name);
  for (const [key, value] of Object.entries(attrs)) node.setAttribute(key, String(value));
  parent.append(node);
  return node;
}

const width = () => svg.clientWidth || 800;
const xOf = (position) => (position / T.frames.count) * width();

/** The playback clock on the frame axis: frame k plus the part of its time on screen gone. */
function clockPosition() {
  const k = state.k;
  const start = T.frames.t[k];
  const span = frameEnd(k) - start;
  return k + (span > 0 ? Math.min(1, Math.max(0, (state.clock - start) / span)) : 0);
}

function drawTimeline() {
  svg.replaceChildren();
  const w = width();
  const n = T.frames.count;
  el("rect", { class: "bar", x: 0, y: 24, width: w, height: 8 });
  if (T.frames.playable < n) {
    el("rect", { class: "unplayable", x: xOf(T.frames.playable), y: 20, width: w - xOf(T.frames.playable), height: 16 });
  }
  if (n <= w / 3) for (let k = 0; k < n; k += 1) el("line", { class: "tick", x1: xOf(k), x2: xOf(k), y1: 32, y2: 36 });
  for (const i of T.interactions) {
    const x = xOf(i.position);
    const cls = `mark ${markClass(i)}`;
    let mark;
    if (i.kind === "feedback" && i.value > 0) {
      mark = el("path", { class: cls, d: `M${x - 5},20 L${x + 5},20 L${x},10 Z` });
    } else if (i.kind === "feedback") {
      mark = el("path", { class: cls, d: `M${x - 5},36 L${x + 5},36 L${x},46 Z` });
    } else if (i.kind === "advice") {
      mark = el("circle", { class: cls, cx: x, cy: 28, r: 6 });
    } else {
      mark = el("path", { class: cls, d: `M${x - 4},24 L${x + 4},32 M${x + 4},24 L${x - 4},32` });
    }
    mark.dataset.testid = "mark";
    el("title", {}, mark).textContent = `${fixed(i.t)} s, step ${i.step}: ${markText(i)}${i.accepted ? "" : ` (refused: ${i.reason})`}`;
    if (i.kind === "advice") el("text", { class: "glyph", x, y: 28 }).textContent = T.actions[i.action]?.glyph ?? "";
  }
  state.cursor = el("line", { class: "cursor", x1: 0, x2: 0, y1: 4, y2: 52 });
  cursor();
}

function cursor() {
  if (!state.cursor) return;
  const x = xOf(clockPosition());
  state.cursor.setAttribute("x1", String(x));
  state.cursor.setAttribute("x2", String(x));
}

// -- playing -----------------------------------------------------------------------------------

function play() {
  if (T.frames.playable === 0) return;
  if (state.k >= lastPlayable()) show(0);
  state.playing = true;
  state.last = null;
  $("play").textContent = "Pause";
  requestAnimationFrame(tick);
}

function pause() {
  state.playing = false;
  $("play").textContent = "Play";
  badges(state.k);
}

function tick(timestamp) {
  if (!state.playing) return;
  if (state.last !== null) state.clock += ((timestamp - state.last) / 1000) * Number(speed.value);
  state.last = timestamp;
  let k = state.k;
  while (k < lastPlayable() && frameEnd(k) <= state.clock) k += 1;
  if (k !== state.k) show(k, true);
  else {
    badges(k);
    cursor();
  }
  if (k >= lastPlayable() && state.clock >= frameEnd(k)) {
    pause();
    return;
  }
  requestAnimationFrame(tick);
}

function step(delta) {
  pause();
  show(state.k + delta);
}

function changeSpeed(delta) {
  speed.selectedIndex = Math.max(0, Math.min(speed.options.length - 1, speed.selectedIndex + delta));
}

function onKey(event) {
  if (!T || event.ctrlKey || event.metaKey || event.altKey) return;
  const target = event.target;
  if (target instanceof HTMLSelectElement) return;
  if ((target instanceof HTMLButtonElement) && (event.key === " " || event.key === "Enter")) return;
  if (target === slider && event.key.startsWith("Arrow")) return; // the slider moves itself
  const keys = {
    " ": () => (state.playing ? pause() : play()),
    ArrowLeft: () => step(-1),
    ArrowRight: () => step(1),
    Home: () => step(-T.frames.count),
    End: () => step(T.frames.count),
    "+": () => changeSpeed(1),
    "=": () => changeSpeed(1),
    "-": () => changeSpeed(-1),
  };
  const action = keys[event.key];
  if (!action) return;
  event.preventDefault();
  action();
}

// -- the tables --------------------------------------------------------------------------------

function row(cells, parent) {
  const tr = document.createElement("tr");
  for (const text of cells) {
    const td = document.createElement("td");
    td.textContent = text;
    tr.append(td);
  }
  parent.append(tr);
  return tr;
}

function eventsTable() {
  const body = $("events").tBodies[0];
  body.replaceChildren();
  for (const i of T.interactions) {
    const credited = i.credited.map(([s, w]) => `${s} (${fixed(w)})`).join(", ") || "–";
    const accepted = i.accepted ? "yes" : `no: ${i.reason}`;
    const tr = row([fixed(i.t), markText(i), String(i.step), credited, accepted], body);
    tr.dataset.frame = String(i.frame);
    tr.addEventListener("click", () => {
      pause();
      show(i.frame);
    });
  }
  if (!T.interactions.length) row(["No interactions in this episode."], body);
}

function queriesTable() {
  const queries = T.queries ?? [];
  $("queries").hidden = queries.length === 0;
  const body = $("queries").querySelector("tbody");
  body.replaceChildren();
  const clip = (c) => `episode ${c.episode + 1}, steps ${c.first}–${c.last}`;
  for (const q of queries) {
    const asked = q.asked_after ? "after this episode" : "earlier";
    const answer = q.answer ?? "not answered";
    const when = q.answered_here && q.t !== null ? fixed(q.t) : "–";
    const response = q.response_s === null ? "–" : fixed(q.response_s);
    row([String(q.query), clip(q.left), clip(q.right), asked, answer, when, response], body);
  }
}

function observationsTable() {
  $("observations").hidden = false;
  const body = $("observations").querySelector("tbody");
  body.replaceChildren();
  for (const s of T.steps) {
    const tr = row(
      [String(s.index), s.observation.map((x) => fixed(x, 6)).join(", "), actionText(s.planned), actionText(s.executed), fixed(s.reward)],
      body,
    );
    if (s.index >= T.frames.playable) tr.className = "current";
  }
}

async function load() {
  const response = await fetch(`/api/admin/episodes/${episodeId}/timeline`, { credentials: "same-origin" });
  if (response.status === 401) {
    location.href = "/admin/login";
    return;
  }
  if (!response.ok) {
    status(`The episode could not be replayed (HTTP ${response.status}).`, true);
    return;
  }
  T = await response.json();
  canvas.width = T.frames.width;
  canvas.height = T.frames.height;
  slider.max = String(T.frames.count - 1);
  const n = T.interactions.length;
  if (T.exact) {
    const unchecked = T.checked
      ? ""
      : " The env's observations are pictures, which are not stored: the replay re-executes " +
        "the seed and actions without a check that it retraces the episode.";
    status(
      `${T.frames.count} frames (${T.steps.length} steps and the state after the last), ${n} interactions.${unchecked}`,
    );
  } else {
    status(
      `The replay is not exact: ${T.divergence.reason}. Frames from step ${T.divergence.step} on are ` +
        "not shown; the stored observations are listed below.",
      true,
    );
    observationsTable();
  }
  $("play").disabled = T.frames.playable === 0;
  eventsTable();
  queriesTable();
  drawTimeline();
  show(0);
  $("play").addEventListener("click", () => (state.playing ? pause() : play()));
  $("back").addEventListener("click", () => step(-1));
  $("forward").addEventListener("click", () => step(1));
  $("first").addEventListener("click", () => step(-T.frames.count));
  $("last").addEventListener("click", () => step(T.frames.count));
  slider.addEventListener("input", () => {
    pause();
    show(Number(slider.value));
  });
  svg.addEventListener("click", (event) => {
    pause();
    show(Math.floor((event.offsetX / width()) * T.frames.count));
  });
  window.addEventListener("keydown", onKey);
  window.addEventListener("resize", drawTimeline);
}

load();
