// Frames of the live protocol (docs/protocol.md), shared by the participant's training page and
// the researcher's live view: a binary frame message is a 4-byte big-endian header length, the
// JSON header, then the PNG; the planned action is drawn over the picture where the header says.
// Decoding a PNG takes its own time, so frames may come out of decoding in another order than
// they arrived; FrameQueue keeps the screen in the frames' order.

const LIT = "rgb(255, 196, 0)";
const FAINT = "rgb(150, 150, 150)";
const EDGE = "rgb(40, 40, 40)";
const DIRECTIONS = { up: [0, -1], right: [1, 0], down: [0, 1], left: [-1, 0] };

/** The header (an object) and the PNG (a Blob) of a binary frame message (an ArrayBuffer). */
export function decodeFrame(data) {
  const view = new DataView(data);
  const length = view.getUint32(0, false);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(data, 4, length)));
  const png = new Blob([new Uint8Array(data, 4 + length)], { type: "image/png" });
  return { header, png };
}

/** The planned action where the server says: arrows around the agent or the box under the car. */
export function drawOverlay(ctx, overlay) {
  ctx.save();
  ctx.lineWidth = 1.5;
  if (overlay.kind === "segments") {
    const n = overlay.slots.length;
    const height = Math.max(6, Math.floor(overlay.size / 4));
    const left = overlay.x - Math.floor(overlay.size / 2);
    const top = overlay.y - Math.floor(height / 2);
    const width = overlay.size / n;
    for (let i = 0; i < n; i += 1) {
      const x0 = Math.round(left + i * width);
      const x1 = Math.round(left + (i + 1) * width) - 1;
      if (i === overlay.lit) {
        ctx.fillStyle = LIT;
        ctx.fillRect(x0, top, x1 - x0 + 1, height);
        ctx.strokeStyle = EDGE;
      } else {
        ctx.strokeStyle = FAINT;
      }
      ctx.strokeRect(x0 + 0.5, top + 0.5, x1 - x0, height - 1);
    }
  } else if (overlay.kind === "arrows") {
    const half = Math.max(3, overlay.size / 3);
    overlay.slots.forEach((slot, i) => {
      const [dx, dy] = DIRECTIONS[slot];
      const cx = overlay.x + dx * overlay.size;
      const cy = overlay.y + dy * overlay.size;
      const bx = cx - dx * half;
      const by = cy - dy * half;
      ctx.beginPath();
      ctx.moveTo(cx + dx * half, cy + dy * half);
      ctx.lineTo(bx - dy * half, by + dx * half);
      ctx.lineTo(bx + dy * half, by - dx * half);
      ctx.closePath();
      if (i === overlay.lit) {
        ctx.fillStyle = LIT;
        ctx.fill();
        ctx.strokeStyle = EDGE;
      } else {
        ctx.strokeStyle = FAINT;
      }
      ctx.stroke();
    });
  }
  ctx.restore();
}

/** Paint a decoded frame (an ImageBitmap, closed here) and its planned-action overlay onto the
 * canvas, sized to the frame; true when the canvas had to change size. */
export function drawFrame(canvas, ctx, bitmap, overlay) {
  const resized = canvas.width !== bitmap.width || canvas.height !== bitmap.height;
  if (resized) {
    canvas.width = bitmap.width;
    canvas.height = bitmap.height;
  }
  ctx.drawImage(bitmap, 0, 0);
  bitmap.close();
  if (overlay) drawOverlay(ctx, overlay);
  return resized;
}

/** The decoded frames waiting for a paint, which never puts a frame on screen after a newer one.
 *
 * Frames of one stream (one socket of the training page, one session the live view follows) are
 * numbered by ``seq``; a frame decoded after a newer one was painted is dropped (its bitmap
 * closed, its paint never reported), and of the frames due at a paint only the newest is painted.
 * ``restart`` begins a new stream, whose numbers start again: the frames of the old one still
 * being decoded are dropped when they come out.
 */
export class FrameQueue {
  #stream = 0;
  #painted = -Infinity; // seq of the frame on screen
  #waiting = []; // {header, bitmap, due, ...}, by seq

  /** The stream a frame arriving now belongs to (pass it to ``add`` once the frame is decoded). */
  get stream() {
    return this.#stream;
  }

  /** How many decoded frames wait for their paint. */
  get size() {
    return this.#waiting.length;
  }

  /** A new stream begins: the waiting frames are dropped, and the next frames' seqs start anew. */
  restart() {
    this.#stream += 1;
    this.#painted = -Infinity;
    for (const f of this.#waiting) f.bitmap.close();
    this.#waiting = [];
  }

  /** Keep a decoded frame (``{header, bitmap, due}``, ``due`` on the page's clock in ms) of
   * ``stream`` for a paint; false (its bitmap closed) when it may never be painted: it is of an
   * older stream, or not newer than the frame on screen. */
  add(stream, frame) {
    if (stream !== this.#stream || frame.header.seq <= this.#painted) {
      frame.bitmap.close();
      return false;
    }
    if (this.#waiting.some((f) => f.header.seq === frame.header.seq)) {
      frame.bitmap.close();
      return false;
    }
    let i = this.#waiting.length;
    while (i > 0 && this.#waiting[i - 1].header.seq > frame.header.seq) i -= 1;
    this.#waiting.splice(i, 0, frame);
    return true;
  }

  /** The frame to paint at ``t`` (page clock, ms): the newest one due by then, now counted as on
   * screen; the older ones waiting are dropped. Null when none is due. */
  next(t) {
    let k = -1;
    for (let i = 0; i < this.#waiting.length; i += 1) if (this.#waiting[i].due <= t) k = i;
    if (k < 0) return null;
    const taken = this.#waiting.splice(0, k + 1);
    for (const f of taken.slice(0, -1)) f.bitmap.close(); // replaced before it was painted
    const frame = taken[taken.length - 1];
    this.#painted = frame.header.seq;
    return frame;
  }
}
