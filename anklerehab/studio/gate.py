"""The studio's front door: a small HTTP/WebSocket gate on 127.0.0.1 that lets through only requests
carrying the one-time token and forwards them, byte for byte, to the viewer (viser) listening on an
internal port of 127.0.0.1.

Why a gate and not viser itself: viser serves its page and its websocket with no access control; any
local process or web page could connect and edit the user's files. The gate checks every request:

- the token in the query (``?token=...``, the printed URL): answered with a redirect that stores it in
  an HttpOnly, SameSite=Strict cookie, so that the page's own requests (assets, the websocket) carry it;
- or that cookie; anything else gets ``403 Forbidden`` and never reaches viser;
- the ``Host`` header must be 127.0.0.1 or localhost at the gate's port (no DNS rebinding);
- plain HTTP requests are forwarded with ``Connection: close``, so every request opens a new
  connection and is checked (a kept-alive connection cannot smuggle unchecked requests);
- viser's own internal port refuses everything that did not come through the gate: the gate adds
  ``GATE_HEADER`` with this process's secret to every forwarded request (a client's own copy is
  dropped), and :func:`guard_viewer_server` makes viser's server answer 403 without it.
"""
from __future__ import annotations

import asyncio
import hmac
import logging
import secrets
import threading
from urllib.parse import parse_qsl, urlencode, urlsplit

log = logging.getLogger(__name__)

COOKIE = "anklerehab_studio_token"
HEAD_LIMIT = 64 * 1024      # bytes of a request head; more is refused
HEAD_TIMEOUT_S = 10.0       # a client must send its request head within this
CONNECT_TIMEOUT_S = 5.0     # to the viewer on the internal port
LOOPBACK = "127.0.0.1"
#: the header by which the viewer's internal port knows a request came through the gate
GATE_HEADER = "X-Anklerehab-Studio-Gate"
#: this process's gate secret (never leaves the process: the gate writes it, the viewer checks it)
GATE_SECRET = secrets.token_urlsafe(32)


def _gated(process_request):
    """websockets' ``process_request`` hook that refuses (403) a request without the gate's secret."""
    from http import HTTPStatus

    def check(connection, request):
        if not hmac.compare_digest(request.headers.get(GATE_HEADER, ""), GATE_SECRET):
            return connection.respond(HTTPStatus.FORBIDDEN, "forbidden: open the studio through its printed URL\n")
        return process_request(connection, request) if process_request is not None else None

    return check


_guarded = False


def guard_viewer_server() -> None:
    """Make every websockets server this process starts (viser's, the only one here) refuse requests
    that did not come through a gate; viser offers no hook of its own. Idempotent."""
    global _guarded
    if _guarded:
        return
    import websockets.asyncio.server as ws_server

    original = ws_server.serve

    def serve(*args, process_request=None, **kwargs):
        return original(*args, process_request=_gated(process_request), **kwargs)

    ws_server.serve = serve
    _guarded = True


def new_token() -> str:
    return secrets.token_urlsafe(24)


def _headers(lines: list[bytes]) -> list[tuple[str, str]]:
    out = []
    for line in lines:
        name, sep, value = line.decode("latin-1").partition(":")
        if sep:
            out.append((name.strip(), value.strip()))
    return out


def _cookie_token(headers) -> str | None:
    for name, value in headers:
        if name.lower() == "cookie":
            for part in value.split(";"):
                key, _, val = part.strip().partition("=")
                if key == COOKIE:
                    return val
    return None


def _response(status: str, extra: list[str] = (), body: bytes = b"") -> bytes:
    head = [f"HTTP/1.1 {status}", "Content-Type: text/plain; charset=utf-8", f"Content-Length: {len(body)}",
            "Connection: close", "Cache-Control: no-store", *extra]
    return ("\r\n".join(head) + "\r\n\r\n").encode("latin-1") + body


class TokenGate:
    """Listen on 127.0.0.1:``port`` (0: any free port) and forward authorised requests to
    127.0.0.1:``upstream_port``. Runs its own event loop in a daemon thread (``start``/``stop``)."""

    def __init__(self, upstream_port: int, port: int = 0, token: str | None = None):
        self.upstream_port = int(upstream_port)
        self.requested_port = int(port)
        self.token = token or new_token()
        self.port: int | None = None
        self.refused = 0  # requests refused (for the log and the tests)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None

    @property
    def url(self) -> str:
        return f"http://{LOOPBACK}:{self.port}/?token={self.token}"

    # ---- life cycle -------------------------------------------------------------------------------
    def start(self, timeout: float = 10.0) -> "TokenGate":
        self._thread = threading.Thread(target=self._run, name="studio-gate", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout):
            raise TimeoutError(f"the studio gate did not start within {timeout:g} s")
        if self._error is not None:
            raise self._error
        return self

    def _run(self) -> None:
        loop = self._loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        try:
            self._server = loop.run_until_complete(
                asyncio.start_server(self._handle, LOOPBACK, self.requested_port, limit=HEAD_LIMIT))
            self.port = self._server.sockets[0].getsockname()[1]
        except BaseException as exc:  # noqa: BLE001  (reported to start())
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        try:
            loop.run_forever()
        finally:
            loop.close()

    def stop(self, timeout: float = 5.0) -> None:
        loop = self._loop
        if loop is None or not loop.is_running():
            return

        async def shutdown():
            self._server.close()
            for task in [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]:
                task.cancel()
            loop.stop()

        asyncio.run_coroutine_threadsafe(shutdown(), loop)
        if self._thread is not None:
            self._thread.join(timeout)

    # ---- one connection ------------------------------------------------------------------------------
    def authorised(self, target: str, headers) -> tuple[bool, bool]:
        """(allowed, token given in the query) for a request of ``target`` with ``headers``."""
        query = dict(parse_qsl(urlsplit(target).query))
        in_query = "token" in query and hmac.compare_digest(query["token"].encode(), self.token.encode())
        cookie = _cookie_token(headers)
        in_cookie = cookie is not None and hmac.compare_digest(cookie.encode(), self.token.encode())
        return in_query or in_cookie, in_query

    def _host_ok(self, headers) -> bool:
        hosts = [v for k, v in headers if k.lower() == "host"]
        return len(hosts) == 1 and hosts[0] in (f"{LOOPBACK}:{self.port}", f"localhost:{self.port}")

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            try:
                head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), HEAD_TIMEOUT_S)
            except (asyncio.IncompleteReadError, asyncio.LimitOverrunError, asyncio.TimeoutError, ConnectionError):
                return
            lines = head[:-4].split(b"\r\n")
            parts = lines[0].decode("latin-1").split(" ")
            if len(parts) != 3 or not parts[2].startswith("HTTP/"):
                writer.write(_response("400 Bad Request", body=b"bad request\n"))
                return
            method, target, _version = parts
            headers = _headers(lines[1:])
            allowed, in_query = self.authorised(target, headers)
            if not allowed or not self._host_ok(headers):
                self.refused += 1
                log.warning("studio: refused %s %s (no valid token)", method, urlsplit(target).path)
                writer.write(_response("403 Forbidden", body=b"forbidden: this studio needs the token of its URL\n"))
                return
            if in_query and method == "GET":
                # keep the token in a cookie for the page's own requests, and out of the address bar
                split = urlsplit(target)
                rest = urlencode([(k, v) for k, v in parse_qsl(split.query) if k != "token"])
                location = split.path + (f"?{rest}" if rest else "")
                writer.write(_response("303 See Other", [f"Location: {location}",
                                                         f"Set-Cookie: {COOKIE}={self.token}; HttpOnly; "
                                                         "SameSite=Strict; Path=/"]))
                return
            await self._forward(method, target, headers, reader, writer)
        finally:
            try:
                await writer.drain()
            except ConnectionError:
                pass
            writer.close()

    async def _forward(self, method, target, headers, reader, writer) -> None:
        try:
            up_reader, up_writer = await asyncio.wait_for(
                asyncio.open_connection(LOOPBACK, self.upstream_port), CONNECT_TIMEOUT_S)
        except (OSError, asyncio.TimeoutError):
            writer.write(_response("502 Bad Gateway", body=b"the studio's viewer is not running\n"))
            return
        upgrade = any(k.lower() == "upgrade" for k, _ in headers)
        kept = [(k, v) for k, v in headers if (upgrade or k.lower() not in ("connection", "keep-alive"))
                and k.lower() != GATE_HEADER.lower()]
        if not upgrade:
            kept.append(("Connection", "close"))
        kept.append((GATE_HEADER, GATE_SECRET))
        out = [f"{method} {target} HTTP/1.1"] + [f"{k}: {v}" for k, v in kept]
        up_writer.write(("\r\n".join(out) + "\r\n\r\n").encode("latin-1"))

        async def pipe(src: asyncio.StreamReader, dst: asyncio.StreamWriter):
            try:
                while data := await src.read(65536):
                    dst.write(data)
                    await dst.drain()
            except (ConnectionError, asyncio.CancelledError):
                pass
            finally:
                try:
                    dst.close()
                except RuntimeError:
                    pass

        await asyncio.gather(pipe(reader, up_writer), pipe(up_reader, writer))
