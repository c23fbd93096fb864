"""A TCP proxy on loopback that delays every chunk by a random delay, as a jittery network does.

Each direction of each connection is delayed on its own: a chunk read at time t is written on
at t + ``delay_ms`` ± ``jitter_ms`` (uniform), but never before the chunk read before it, since
TCP keeps order. A WebSocket through it gets the uneven arrivals a remote participant's page
sees; ``tests/web/test_playout.py`` and ``benchmarks/playout.py`` put Chromium behind it.
"""

from __future__ import annotations

import asyncio
import contextlib
import random
import threading
import time


class JitterProxy:
    """Forward ``127.0.0.1:port`` to ``127.0.0.1:target`` with a delay of ``delay_ms`` ±
    ``jitter_ms`` per chunk and direction, in a thread of its own until ``stop``."""

    def __init__(
        self, target: int, delay_ms: float = 120.0, jitter_ms: float = 30.0, seed: int = 0
    ):
        self.target = target
        self.delay = delay_ms / 1000.0
        self.jitter = jitter_ms / 1000.0
        self.random = random.Random(seed)
        self.port = 0
        self._loop = asyncio.new_event_loop()
        self._server: asyncio.Server | None = None
        self._started = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> JitterProxy:
        """Listen on a free port (``self.port``) and forward from now on."""
        self._thread.start()
        if not self._started.wait(10):
            raise RuntimeError("the jitter proxy did not start")
        return self

    def stop(self) -> None:
        """Close the listening socket and every connection."""
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(10)

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._server = self._loop.run_until_complete(
            asyncio.start_server(self._connection, "127.0.0.1", 0)
        )
        self.port = self._server.sockets[0].getsockname()[1]
        self._started.set()
        try:
            self._loop.run_forever()
        finally:
            self._server.close()
            for task in asyncio.all_tasks(self._loop):
                task.cancel()
            with contextlib.suppress(Exception):
                self._loop.run_until_complete(asyncio.sleep(0))
            self._loop.close()

    async def _connection(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.target)
        except OSError:
            writer.close()
            return
        await asyncio.gather(self._direction(reader, up_writer), self._direction(up_reader, writer))

    async def _direction(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        """Read chunks as they come; write each at its time, in order."""
        queue: asyncio.Queue[tuple[float, bytes] | None] = asyncio.Queue()

        async def read() -> None:
            last = 0.0
            try:
                while chunk := await reader.read(65536):
                    at = time.monotonic() + self.delay + self.random.uniform(-1, 1) * self.jitter
                    last = max(last, at)
                    queue.put_nowait((last, chunk))
            except (OSError, asyncio.IncompleteReadError):
                pass
            queue.put_nowait(None)

        reading = asyncio.ensure_future(read())
        try:
            while (item := await queue.get()) is not None:
                at, chunk = item
                await asyncio.sleep(max(0.0, at - time.monotonic()))
                writer.write(chunk)
                await writer.drain()
        except OSError:
            pass
        finally:
            reading.cancel()
            writer.close()
