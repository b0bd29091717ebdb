"""
A TCP front for a WebSocket server that refuses the handshakes of foreign web origins.

A browser sends the page's origin in the ``Origin`` header of every WebSocket handshake,
and a page cannot change it; a native client sends none. A WebSocket server on the
loopback that accepts any origin can be driven by any web page open in any browser of the
machine (cross-site WebSocket hijacking). foxglove-sdk's server (0.30.3) offers no origin
check, so :class:`OriginGate` listens where clients connect, reads each handshake's
request head, answers ``403 Forbidden`` to an origin not allowed, and pipes the bytes of an
allowed connection, its head included, to the server on its own loopback port, unchanged.
"""

import asyncio
import threading
from urllib.parse import urlsplit

# The Foxglove app's origins: the web app (and its former name), and the desktop app,
# whose Electron pages are file:// pages (browsers send "null" for those, never file://).
FOXGLOVE_APP_ORIGINS = ('https://app.foxglove.dev', 'https://studio.foxglove.dev',
                        'file://')
# The longest request head read (bytes), and how long a client may take to send it (s).
MAX_HEAD_BYTES = 16384
HEAD_TIMEOUT = 10.0
FORBIDDEN = (b'HTTP/1.1 403 Forbidden\r\nContent-Type: text/plain\r\nConnection: close\r\n'
             b'Content-Length: 42\r\n\r\nthis origin may not connect to this server\n')


class OriginError(ValueError):
    """An origin that is not ``scheme://host[:port]``; the message says what to write."""


def normal_origin(text):
    """
    Return the origin ``text`` as browsers send it (lower case, no path), checked.

    :raises OriginError: unless ``text`` is ``scheme://host[:port]`` or ``file://``.
    """
    if not isinstance(text, str):
        raise OriginError(f'an origin is a string, got {text!r}')
    origin = text.strip().lower().rstrip('/')
    if origin == 'file:':
        return 'file://'
    parts = urlsplit(origin)
    if not parts.scheme or not parts.netloc or parts.path or parts.query or parts.fragment:
        raise OriginError(f'an origin is scheme://host[:port] (e.g. https://app.foxglove.dev), '
                          f'got {text!r}')
    return f'{parts.scheme}://{parts.netloc}'


def handshake_origins(head):
    """Return the values of every ``Origin`` header of an HTTP request head (bytes)."""
    lines = head.decode('latin-1').split('\r\n')[1:]
    return [value.strip() for name, _, value in (line.partition(':') for line in lines)
            if name.strip().lower() == 'origin']


def origin_allowed(origins, allowed):
    """
    Return whether a handshake with the ``Origin`` values ``origins`` may connect.

    None is a native client's handshake and may; one origin may if it is in ``allowed``
    (normalized origins); anything else, several origins included, may not.
    """
    if not origins:
        return True
    if len(origins) > 1:
        return False
    try:
        return normal_origin(origins[0]) in allowed
    except OriginError:
        return False


class OriginGate:
    """
    Listen on ``host:port`` (0: any free port, read :attr:`port`) in front of a server.

    Each connection whose handshake may connect (:func:`origin_allowed`) is piped to
    ``127.0.0.1:backend_port``; the others get ``403`` and are closed, and ``on_refused``
    is called with their origins (on the gate's thread). The gate runs on a thread of its
    own; :meth:`close` stops it and every connection it pipes.

    :raises OSError: if ``host:port`` cannot be listened on (raised here, not on the thread).
    """

    def __init__(self, backend_port, host, port, allowed_origins, on_refused):
        self.allowed = frozenset(normal_origin(origin) for origin in allowed_origins)
        self._backend_port, self._on_refused = backend_port, on_refused
        self._tasks = set()
        self._loop = asyncio.new_event_loop()
        try:
            self._server = self._loop.run_until_complete(
                asyncio.start_server(self._serve, host, port, limit=MAX_HEAD_BYTES))
        except BaseException:
            self._loop.close()
            raise
        self.port = self._server.sockets[0].getsockname()[1]
        self._thread = threading.Thread(target=self._loop.run_forever, name='origin_gate',
                                        daemon=True)
        self._thread.start()

    async def _serve(self, reader, writer):
        task = asyncio.current_task()
        self._tasks.add(task)
        try:
            try:
                head = await asyncio.wait_for(reader.readuntil(b'\r\n\r\n'), HEAD_TIMEOUT)
            except (asyncio.IncompleteReadError, asyncio.LimitOverrunError, TimeoutError,
                    ConnectionError):
                return  # not a whole request head in time: nothing to pass on
            origins = handshake_origins(head)
            if not origin_allowed(origins, self.allowed):
                writer.write(FORBIDDEN)
                await writer.drain()
                self._on_refused(origins)
                return
            backend_reader, backend_writer = await asyncio.open_connection(
                '127.0.0.1', self._backend_port)
            try:
                backend_writer.write(head)
                await asyncio.gather(_pipe(reader, backend_writer),
                                     _pipe(backend_reader, writer))
            finally:
                backend_writer.close()
        except (ConnectionError, OSError):
            return  # either side went away
        finally:
            writer.close()
            self._tasks.discard(task)

    def close(self):
        """Stop listening and end every piped connection (idempotent)."""
        if self._loop.is_closed():
            return

        async def stop():
            self._server.close()
            for task in list(self._tasks):
                task.cancel()
            await asyncio.gather(*self._tasks, return_exceptions=True)
        asyncio.run_coroutine_threadsafe(stop(), self._loop).result(timeout=HEAD_TIMEOUT)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=HEAD_TIMEOUT)
        self._loop.close()


async def _pipe(reader, writer):
    """
    Copy ``reader`` to ``writer`` until it ends, then end ``writer``'s direction.

    A side that fails closes ``writer`` whole, which ends the pipe of the other direction.
    """
    try:
        while data := await reader.read(65536):
            writer.write(data)
            await writer.drain()
        if writer.can_write_eof():
            writer.write_eof()
    except (ConnectionError, OSError):
        writer.close()
