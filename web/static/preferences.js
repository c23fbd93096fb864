// Preference queries on the training page (docs/protocol.md, "Preference queries"): the page
// keeps the frames it was sent, and a query names its two clips by their frames, so both are
// played from what the page holds, side by side, in a loop at the env's pace, while the episode
// goes on. The participant answers with keys (left and right arrows, = for equally good, ? for
// can't tell) or the buttons under the clips.

const KEPT_FRAMES = 6000; // a few episodes of Mountain Car: more than the clips draw from
const FETCH_WAIT_MS = 3000; // how long a query waits for its frames sent again
const KEYS = { ArrowLeft: "left", ArrowRight: "right", "=": "equal", "?": "cant_tell" };

export class PreferencePanel {
  /** ``t`` words the page's messages, ``send`` sends a protocol message, ``now`` is the
   * browser's clock (epoch ms); the panel goes before the element ``before``. */
  constructor({ t, send, now, before }) {
    this.t = t;
    this.send = send;
    this.now = now;
    this.frames = new Map(); // seq -> PNG Blob, oldest first
    this.waiting = []; // queries not shown yet
    this.current = null; // { message, shown, timer, sent }
    this.countdown = false;
    this.ids = 0;
    this.el = this.build(before);
  }

  /** Keep frame ``seq`` for the clips of later queries (``again``: a ``clip_frame`` the
   * server sent again for a query whose frames the page lacked). */
  keep(seq, png, again = false) {
    this.frames.set(seq, png);
    if (this.frames.size > KEPT_FRAMES) this.frames.delete(this.frames.keys().next().value);
    if (again) this.next();
  }

  build(before) {
    const el = document.createElement("section");
    el.id = "preference";
    el.className = "preference";
    el.hidden = true;
    el.setAttribute("aria-live", "polite");
    const title = document.createElement("h2");
    title.textContent = this.t("training.query_title");
    const clips = document.createElement("div");
    clips.className = "preference-clips";
    this.canvases = {};
    for (const side of ["left", "right"]) {
      const figure = document.createElement("figure");
      const canvas = document.createElement("canvas");
      canvas.dataset.testid = `clip-${side}`;
      const caption = document.createElement("figcaption");
      caption.textContent = this.t(`training.query_${side}_clip`);
      figure.append(canvas, caption);
      clips.append(figure);
      this.canvases[side] = canvas;
    }
    const buttons = document.createElement("div");
    buttons.className = "preference-buttons";
    for (const answer of ["left", "right", "equal", "cant_tell"]) {
      const b = document.createElement("button");
      b.type = "button";
      b.dataset.testid = `answer-${answer}`;
      b.textContent = this.t(`training.query_${answer}`);
      b.addEventListener("click", (event) => {
        this.answer(answer, performance.timeOrigin + event.timeStamp);
        b.blur(); // the keys go on working
      });
      buttons.append(b);
    }
    const keys = document.createElement("p");
    keys.className = "keys";
    keys.textContent = this.t("training.query_keys");
    // Outside the panel: the thanks stay when the panel closes.
    this.note = document.createElement("p");
    this.note.id = "preference-note";
    this.note.className = "sent";
    el.append(title, clips, buttons, keys);
    before.before(el, this.note);
    return el;
  }

  /** A ``query`` message: shown now, or in the next countdown, or after the one on screen. */
  query(message) {
    this.waiting.push(message);
    this.next();
  }

  /** The page shows a countdown (``on``) or an episode again. */
  inCountdown(on) {
    this.countdown = on;
    this.next();
  }

  next() {
    if (this.current) return;
    const at = this.waiting.findIndex((q) => q.when === "between" || this.countdown);
    if (at < 0) return;
    const message = this.waiting[at];
    const have = (clip) => clip.frames.length > 0 && clip.frames.every((s) => this.frames.has(s));
    if (!have(message.left) || !have(message.right)) {
      // The page lost the frames (it reloaded): the server sends them again, once.
      if (!message.fetching) {
        message.fetching = true;
        this.send({ type: "frames", query: message.id });
        // Frames the server no longer holds never come: the query is left unanswered.
        setTimeout(() => {
          if (!this.waiting.includes(message)) return;
          this.waiting = this.waiting.filter((q) => q !== message);
          this.next();
        }, FETCH_WAIT_MS);
      }
      return;
    }
    this.waiting.splice(at, 1);
    this.show(message);
  }

  async show(message) {
    const current = { message, shown: this.now(), timer: null, sent: false };
    this.current = current;
    const decode = (clip) => Promise.all(clip.frames.map((s) => createImageBitmap(this.frames.get(s))));
    const [left, right] = await Promise.all([decode(message.left), decode(message.right)]);
    if (this.current !== current) return;
    this.el.hidden = false;
    let i = 0;
    const draw = () => {
      for (const [side, bitmaps] of [["left", left], ["right", right]]) {
        const canvas = this.canvases[side];
        const bitmap = bitmaps[i % bitmaps.length];
        if (canvas.width !== bitmap.width) canvas.width = bitmap.width;
        if (canvas.height !== bitmap.height) canvas.height = bitmap.height;
        canvas.getContext("2d").drawImage(bitmap, 0, 0);
      }
      this.el.dataset.frame = String(i);
      i += 1;
    };
    draw();
    current.timer = setInterval(draw, Math.max(16, message.step_wait_ms));
  }

  close() {
    if (this.current?.timer) clearInterval(this.current.timer);
    this.current = null;
    this.el.hidden = true;
    this.next();
  }

  /** ``query_closed``: the run ended; those queries are not shown any more. */
  closed(ids) {
    this.waiting = this.waiting.filter((q) => !ids.includes(q.id));
    if (this.current && ids.includes(this.current.message.id)) this.close();
  }

  answer(answer, t) {
    const current = this.current;
    if (!current || current.sent) return;
    this.ids += 1;
    const id = `q${current.message.id}-${this.ids}-${Math.random().toString(36).slice(2, 8)}`;
    current.sent = id;
    this.note.textContent = "";
    this.send({ type: "answer", id, query: current.message.id, answer, t, shown: current.shown });
  }

  /** An ``ack`` or ``error`` message: true when it was about an answer of this panel. */
  reply(message) {
    const current = this.current;
    const ref = message.type === "ack" ? message.id : message.ref;
    if (!current || !ref || current.sent !== ref) return false;
    if (message.type === "ack") {
      this.note.textContent = this.t("training.query_sent");
      this.close();
      return true;
    }
    if (message.code === "unknown_query" || message.code === "answered") {
      this.close();
      return false;
    }
    current.sent = false; // refused for its time or the rate: it may be answered again
    return false;
  }

  /** A key press: true when it answered the query on screen. */
  onKey(event) {
    const answer = KEYS[event.key];
    if (!this.current || this.el.hidden || !answer) return false;
    event.preventDefault();
    if (!event.repeat) this.answer(answer, performance.timeOrigin + event.timeStamp);
    return true;
  }
}
