// Attention and engagement on the training page (server/participants/attention.py): when the
// page is hidden or shown, loses or regains focus, leaves or enters fullscreen, and spans
// without any input longer than the server's idle limit, each with the browser time of its
// event, posted to /api/participant/attention (not the live socket: a hidden page's socket may
// be gone). Where the study asks for it, the page offers fullscreen before training, and the
// training waits for the answer: the page connects (and the countdown runs) only after it.

const ENDPOINT = "/api/participant/attention";
const INPUTS = ["keydown", "pointerdown", "pointermove", "wheel", "touchstart"];
const RETRY_MS = 2000;
const BATCH = 100;

let leaving = false;
window.addEventListener("pagehide", () => { leaving = true; });
window.addEventListener("pageshow", () => { leaving = false; });

/** True while the page is unloading (after ``pagehide``): Chromium then says it is hidden too,
 * which is the page going away (the server sees its socket close), not a hidden page. */
export const unloading = () => leaving;

/** Browser time of an event (or now), ms since the epoch, as the live protocol stamps inputs. */
function browserTime(event) {
  return performance.timeOrigin + (event ? event.timeStamp : performance.now());
}

/** Watch the page for attention events and report them for the participant of ``root``;
 * resolves once the training may start (where the study asks for fullscreen: once the
 * participant went fullscreen or declined). */
export function watchAttention(root, messages) {
  const headers = {
    "Content-Type": "application/json",
    Authorization: `Bearer ${root.dataset.token}`,
  };
  const queue = [];
  let sending = false;

  async function flush() {
    if (sending || queue.length === 0) return;
    sending = true;
    const events = queue.splice(0, BATCH);
    let retry = false;
    try {
      const response = await fetch(ENDPOINT, {
        method: "POST", headers, body: JSON.stringify({ events }), keepalive: true,
      });
      retry = response.status >= 500 || response.status === 429;
    } catch {
      retry = true; // the network is gone: keep them for later
    }
    if (retry) queue.unshift(...events);
    sending = false;
    if (queue.length) setTimeout(flush, retry ? RETRY_MS : 0);
  }

  function report(kind, t) {
    queue.push({ kind, t });
    flush();
  }

  document.addEventListener("visibilitychange", (e) => {
    if (!unloading()) report(document.hidden ? "hidden" : "visible", browserTime(e));
  });
  window.addEventListener("blur", (e) => report("blur", browserTime(e)));
  window.addEventListener("focus", (e) => report("focus", browserTime(e)));
  document.addEventListener("fullscreenchange", (e) =>
    report(document.fullscreenElement ? "fullscreen_enter" : "fullscreen_exit", browserTime(e)));

  let idleMs = 10_000;
  let lastInput = browserTime();
  let idle = false;
  for (const type of INPUTS) {
    window.addEventListener(type, (e) => {
      const t = browserTime(e);
      if (idle) {
        idle = false;
        report("idle_end", t);
      }
      lastInput = t;
    }, { passive: true, capture: true });
  }
  setInterval(() => {
    if (!idle && browserTime() - lastInput > idleMs) {
      idle = true;
      report("idle_start", lastInput); // the span began with the last input
    }
  }, 1000);

  return fetch(ENDPOINT, { headers })
    .then((response) => (response.ok ? response.json() : null))
    .then((settings) => {
      if (!settings) return undefined;
      idleMs = settings.idle_s * 1000;
      if (settings.fullscreen && !document.fullscreenElement) return askFullscreen(root, messages);
      return undefined;
    })
    .catch(() => {}); // without the settings the training starts as in a study without them
}

/** A dialog over the training asking to go fullscreen (a browser needs the click for it);
 * resolves when the participant answered it. */
function askFullscreen(root, messages) {
  let answered;
  const answer = new Promise((resolve) => { answered = resolve; });
  const ask = document.createElement("div");
  ask.className = "notice fullscreen-ask";
  ask.dataset.testid = "fullscreen-ask";
  ask.setAttribute("role", "dialog");
  ask.setAttribute("aria-labelledby", "fullscreen-ask-text");
  const text = document.createElement("p");
  text.id = "fullscreen-ask-text";
  text.textContent = messages["training.attention.fullscreen"] ?? "";
  const go = document.createElement("button");
  go.type = "button";
  go.className = "button primary";
  go.textContent = messages["training.attention.fullscreen_button"] ?? "";
  go.addEventListener("click", () => {
    // The training starts once the window is fullscreen (or the browser refused it).
    const going = document.documentElement.requestFullscreen?.() ?? Promise.resolve();
    going.catch(() => {}).finally(answered);
    ask.remove();
  });
  const skip = document.createElement("button");
  skip.type = "button";
  skip.className = "button";
  skip.textContent = messages["training.attention.fullscreen_skip"] ?? "";
  skip.addEventListener("click", () => {
    ask.remove();
    answered();
  });
  ask.append(text, go, skip);
  root.prepend(ask);
  go.focus({ preventScroll: true });
  return answer;
}
