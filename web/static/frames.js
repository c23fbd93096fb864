// Frames of the live protocol (docs/protocol.md), shared by the participant's training page and
// the researcher's live view: a binary frame message is a 4-byte big-endian header length, the
// JSON header, then the PNG; the planned action is drawn over the picture where the header says.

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
