// The training page's playout buffer (docs/protocol.md, "Playout"). The server sends the steps
// at its own steady pace, but the network delivers them unevenly; painted as they come, a step
// may stay on screen for one refresh and the next for two steps. As a video player does, the
// page paints each frame at the time it was sent, mapped onto this clock, plus a small delay that
// covers the network's recent jitter: the steps keep the server's pace on screen.

const WINDOW = 50; // frames whose lateness the delay follows: a few seconds at a usual pace
const PERCENTILE = 0.95;

/** The buffer's delay in ms for recent latenesses (ready on this clock minus sent, mapped onto
 * it): how much later than the quickest frame a frame of the recent ones came at the
 * ``PERCENTILE``, between 0 and ``maxMs``. */
export function jitterDelay(latenesses, maxMs) {
  if (latenesses.length === 0) return 0;
  const sorted = [...latenesses].sort((a, b) => a - b);
  const high = sorted[Math.min(sorted.length - 1, Math.floor(PERCENTILE * sorted.length))];
  return Math.min(maxMs, Math.max(0, high - sorted[0]));
}

/** When each decoded frame is painted: at once (``maxMs`` null: the buffer is off), or at its
 * send time on this clock plus the quickest recent lateness and the jitter delay. */
export class Playout {
  #maxMs;
  #latenesses = [];
  #last = null; // header of the frame before

  constructor(maxMs) {
    this.#maxMs = maxMs ?? null;
  }

  /** Whether frames wait at all. */
  get on() {
    return this.#maxMs !== null;
  }

  /** Note a frame as it arrives, in the order sent; true when it is painted at once: the first
   * frame of an episode, and a frame that repeats the step before (the answer to advice or a
   * veto, or the step on screen again after a reconnect), since nothing on screen keeps a pace
   * with them and a participant waits for the answer. */
  arrive(header) {
    const last = this.#last;
    this.#last = header;
    const repeat =
      last !== null &&
      last.phase === header.phase &&
      last.run === header.run &&
      last.episode === header.episode &&
      last.step === header.step;
    return header.step === 0 || repeat;
  }

  /** The time (this clock, ms) to paint a frame decoded at ``ready`` that was sent at ``sent``
   * (on this clock; null while the clocks are not compared yet), and the buffer's delay then.
   * A frame whose time has passed (or ``atOnce``, from ``arrive``) is painted at once. */
  schedule(ready, sent, atOnce) {
    if (!this.on || sent === null) return { due: -Infinity, delay: 0 };
    this.#latenesses.push(ready - sent);
    if (this.#latenesses.length > WINDOW) this.#latenesses.shift();
    const delay = jitterDelay(this.#latenesses, this.#maxMs);
    if (atOnce) return { due: -Infinity, delay };
    return { due: sent + Math.min(...this.#latenesses) + delay, delay };
  }
}
