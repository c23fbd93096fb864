"""What a training page painted and reported, recorded in Chromium, next to what the server stored.

``RECORD_PAINTS`` is an init script for the page: it notes each frame the socket brought (its
header and arrival on the page's clock), each `shown` report the page sent, and each picture
drawn onto a canvas, by the frame it was decoded from. ``SLOW_DECODES`` makes some decodes take
longer than a step. The browser tests and ``benchmarks/playout.py`` read them back with
``page_record`` and ``stored_episodes``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from sqlalchemy import select

from server.db.models import Episode, Step, TrainingRun
from server.participants.service import participant_by_token

RECORD_PAINTS = """
(() => {
  // Frames in arrival order: the page decodes them in that order, so the i-th decode is of the
  // i-th frame; the bitmaps it makes are tagged with i, and so is every drawImage of one.
  const clock = () => performance.timeOrigin + performance.now();
  const record = { frames: [], shown: [], painted: [], decodes: 0, paints: [] };
  window.__record = record;
  window.__bitmapFrame = new WeakMap();
  const Native = window.WebSocket;
  window.WebSocket = class extends Native {
    constructor(...args) {
      super(...args);
      this.addEventListener("message", (event) => {
        if (typeof event.data === "string") return;
        const view = new DataView(event.data);
        const n = view.getUint32(0, false);
        const header = JSON.parse(new TextDecoder().decode(new Uint8Array(event.data, 4, n)));
        record.frames.push({ seq: header.seq, step: header.step, episode: header.episode,
          phase: header.phase, sent: header.t, arrived: clock() });
      });
    }
    send(data) {
      if (typeof data === "string") {
        const message = JSON.parse(data);
        if (message.type === "shown") record.shown.push({ seq: message.seq, t: message.t });
      }
      return super.send(data);
    }
  };
  const draw = CanvasRenderingContext2D.prototype.drawImage;
  CanvasRenderingContext2D.prototype.drawImage = function (image, ...rest) {
    const index = window.__bitmapFrame.get(image);
    if (index !== undefined) record.painted.push({ index, t: clock() });
    return draw.call(this, image, ...rest);
  };
  const decode = window.createImageBitmap.bind(window);
  window.createImageBitmap = async (...args) => {
    const index = record.decodes++;
    const bitmap = await decode(...args);
    if (window.__slowDecode) await window.__slowDecode(index);
    window.__bitmapFrame.set(bitmap, index);
    return bitmap;
  };
  // The page's own account of each paint (training.js announces it for tests and benchmarks).
  window.addEventListener("coachable-paint", (event) => record.paints.push(event.detail));
})();
"""


def slow_decodes(every: int, ms: float) -> str:
    """An init script that holds back every ``every``-th decode (from the second) by ``ms``."""
    return f"""
window.__slowDecode = (index) =>
  index % {every} === 1 ? new Promise((resolve) => setTimeout(resolve, {ms})) : null;
"""


@dataclass
class PageRecord:
    """What the page saw and did: frames by arrival, `shown` reports, paints by frame."""

    frames: list[dict[str, Any]]
    shown: list[dict[str, Any]]
    painted: list[dict[str, Any]]
    """Each drawImage of a decoded frame: ``index`` into ``frames`` and the time."""
    decodes: int
    paints: list[dict[str, Any]]
    """The page's own ``coachable-paint`` announcements."""

    @property
    def painted_seqs(self) -> list[int]:
        """The seqs of the frames drawn, in drawing order."""
        return [self.frames[p["index"]]["seq"] for p in self.painted]


def page_record(page: Any) -> PageRecord:
    """Read back what ``RECORD_PAINTS`` noted so far."""
    data = page.evaluate("JSON.stringify(window.__record)")
    return PageRecord(**json.loads(data))


def stored_episodes(db: Any, token: str) -> list[dict[str, Any]]:
    """The participant's closed training episodes with their frame counts and steps in order."""

    def load(session: Any) -> list[dict[str, Any]]:
        participant = participant_by_token(session, token)
        runs = select(TrainingRun.id).where(TrainingRun.participant_id == participant.id)
        episodes = session.scalars(
            select(Episode)
            .where(Episode.run_id.in_(runs), Episode.outcome.is_not(None))
            .order_by(Episode.id)
        ).all()
        return [
            {
                "number": e.number,
                "outcome": e.outcome,
                "sent": e.frames_sent,
                "shown": e.frames_shown,
                "dropped": e.frames_dropped,
                "steps": [
                    {
                        "index": s.index,
                        "frame_seq": s.frame_seq,
                        "t_sent": s.t_sent,
                        "t_shown": s.t_shown,
                        "t_shown_browser": s.t_shown_browser,
                    }
                    for s in session.scalars(
                        select(Step).where(Step.episode_id == e.id).order_by(Step.index)
                    )
                ],
            }
            for e in episodes
        ]

    return db.call(load)
