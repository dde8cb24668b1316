"""A TCP proxy between the API and PostgreSQL that can cut the API's connections right after the
reply to a chosen COMMIT (an outage that starts between a commit and whatever follows it).

It reads the PostgreSQL wire protocol just enough: the client's untyped startup message, then
typed messages (1 byte type, int32 length) both ways. Armed with ``cut_after_commit_of(text)``,
a connection that sent a statement containing ``text`` (e.g. ``b"INSERT INTO submissions"``)
has its next COMMIT's reply (CommandComplete + ReadyForQuery) forwarded, then every connection
is closed and new ones are refused (accepted and closed at once) for ``outage_seconds``.

Use a URL with ``sslmode=disable&gssencmode=disable`` (the SSL/GSS negotiation bytes are not
typed messages). Runs its own asyncio loop in a daemon thread.
"""

from __future__ import annotations

import asyncio
import struct
import threading
import time


class _Reader:
    """Splits a byte stream into protocol messages; ``typed=False`` for the startup message."""

    def __init__(self, typed: bool):
        self.buffer, self.typed = bytearray(), typed

    def feed(self, data: bytes) -> list[tuple[bytes, bytes]]:
        """(type byte or b"", whole message bytes) of every complete message."""
        self.buffer += data
        out = []
        while True:
            head = 5 if self.typed else 4
            if len(self.buffer) < head:
                return out
            length = struct.unpack("!I", self.buffer[head - 4:head])[0]
            total = length + (1 if self.typed else 0)
            if len(self.buffer) < total:
                return out
            message = bytes(self.buffer[:total])
            del self.buffer[:total]
            out.append((message[:1] if self.typed else b"", message))
            self.typed = True


class PgProxy:
    def __init__(self, upstream_port: int, upstream_host: str = "127.0.0.1"):
        self.upstream = (upstream_host, upstream_port)
        self.port = 0
        self.cuts = 0
        self._marker: bytes | None = None
        self._lose_reply = False
        self._outage_until = 0.0
        self._outage_seconds = 0.0
        self._writers: set[asyncio.StreamWriter] = set()
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="pg-proxy", daemon=True)
        self._thread.start()
        self._ready.wait(10)

    # --- control (from the test's thread) ---------------------------------------------------

    def cut_after_commit_of(self, marker: bytes, outage_seconds: float, *, lose_reply: bool = False) -> None:
        """Arm the cut; ``lose_reply``: cut once the COMMIT reached the server (and was applied)
        but before its reply is forwarded, so the client cannot know the outcome."""
        self._marker, self._outage_seconds, self._lose_reply = marker, outage_seconds, lose_reply

    def in_outage(self) -> bool:
        return time.monotonic() < self._outage_until

    def close(self) -> None:
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(5)

    # --- the loop ----------------------------------------------------------------------------

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        server = self._loop.run_until_complete(asyncio.start_server(self._client, "127.0.0.1", 0))
        self.port = server.sockets[0].getsockname()[1]
        self._ready.set()
        self._loop.run_forever()

    def _cut(self) -> None:
        self._marker = None  # once per arming
        self.cuts += 1
        self._outage_until = time.monotonic() + self._outage_seconds
        for writer in list(self._writers):
            writer.transport.abort()  # RST, as when the server's host goes away
        self._writers.clear()

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        if self.in_outage():
            writer.transport.abort()
            return
        try:
            up_reader, up_writer = await asyncio.open_connection(*self.upstream)
        except OSError:
            writer.transport.abort()
            return
        self._writers.update((writer, up_writer))
        state = {"marked": False, "commit_sent": False}

        async def client_to_server():
            messages = _Reader(typed=False)
            while data := await reader.read(65536):
                for kind, message in messages.feed(data):
                    if self._marker and kind in (b"Q", b"P") and self._marker in message:
                        state["marked"] = True
                    if state["marked"] and kind in (b"Q", b"P") and b"COMMIT" in message.upper()[5:20]:
                        state["commit_sent"] = True
                up_writer.write(data)
                await up_writer.drain()
                if state["commit_sent"] and self._lose_reply and self._marker:
                    await asyncio.sleep(0.5)  # the server applies the COMMIT; its reply is dropped
                    self._cut()
                    return

        async def server_to_client():
            messages = _Reader(typed=True)
            while data := await up_reader.read(65536):
                if state["commit_sent"] and self._lose_reply:
                    continue  # the COMMIT's reply never reaches the client
                cut_at = None
                for kind, message in messages.feed(data):
                    if state["commit_sent"] and kind == b"C" and b"COMMIT" in message:
                        state["commit_done"] = True
                    if state.get("commit_done") and kind == b"Z":
                        cut_at = True
                writer.write(data)
                await writer.drain()
                if cut_at and self._marker:
                    self._cut()
                    return

        tasks = [asyncio.ensure_future(client_to_server()), asyncio.ensure_future(server_to_client())]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        except (ConnectionError, OSError):
            pass
        finally:
            for task in tasks:
                task.cancel()
            for w in (writer, up_writer):
                self._writers.discard(w)
                w.transport.abort()
