// Attention and engagement on the training page (server/participants/attention.py): when the
// page is hidden or shown, loses or regains focus, leaves or enters fullscreen, and spans
// without any input longer than the server's idle limit, each with the browser time of its
// event, posted to /api/participant/attention (not the live socket: a hidden page's socket may
// be gone). Where the study asks for it, the page offers fullscreen before training.

const ENDPOINT = "/api/participant/attention";
const INPUTS = ["keydown", "pointerdown", "pointermove", "wheel", "touchstart"];
const RETRY_MS = 2000;
const BATCH = 100;

/** Browser time of an event (or now), ms since the epoch, as the live protocol stamps inputs. */
function browserTime(event) {
  return performance.timeOrigin + (event ? event.timeStamp : performance.now());
}

/** Watch the page for attention events and report them for the participant of ``root``. */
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

  document.addEventListener("visibilitychange", (e) =>
    report(document.hidden ? "hidden" : "visible", browserTime(e)));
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

  fetch(ENDPOINT, { headers })
    .then((response) => (response.ok ? response.json() : null))
    .then((settings) => {
      if (!settings) return;
      idleMs = settings.idle_s * 1000;
      if (settings.fullscreen && !document.fullscreenElement) askFullscreen(root, messages);
    })
    .catch(() => {});
}

/** A dialog over the training asking to go fullscreen (a browser needs the click for it). */
function askFullscreen(root, messages) {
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
    document.documentElement.requestFullscreen?.().catch(() => {});
    ask.remove();
  });
  const skip = document.createElement("button");
  skip.type = "button";
  skip.className = "button";
  skip.textContent = messages["training.attention.fullscreen_skip"] ?? "";
  skip.addEventListener("click", () => ask.remove());
  ask.append(text, go, skip);
  root.prepend(ask);
  go.focus({ preventScroll: true });
}
