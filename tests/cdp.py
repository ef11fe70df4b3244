"""A headless Chromium driven over the Chrome DevTools Protocol with Python's standard
library only: the browser started with --remote-debugging-port, the WebSocket handshake
and frames written by hand (RFC 6455), commands sent and their replies (and events)
read back.

    with Browser("/usr/bin/chromium", folder) as browser:
        browser.call("Page.navigate", url="file:///.../index.html")
        browser.wait_event("Page.loadEventFired")
        browser.evaluate("document.title")
"""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import subprocess
import time
import urllib.request
from pathlib import Path


class Browser:
    def __init__(self, executable: str, folder: Path, width: int = 1280, height: int = 900):
        self.folder = Path(folder)
        self.process = subprocess.Popen(
            [executable, "--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--no-default-browser-check", "--disable-extensions", "--remote-debugging-port=0",
             f"--user-data-dir={self.folder}", f"--window-size={width},{height}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.events: list[dict] = []
        self._next = 0
        try:
            port = self._port()
            page = next(t for t in self._targets(port) if t["type"] == "page")
            self.socket = _connect(page["webSocketDebuggerUrl"])
        except BaseException:
            self.close()
            raise

    def _port(self, timeout: float = 60) -> int:
        """The port Chromium chose: the first line of DevToolsActivePort in its profile."""
        deadline = time.monotonic() + timeout
        marker = self.folder / "DevToolsActivePort"
        while not (marker.is_file() and marker.read_text().strip()):
            if self.process.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("Chromium did not open its DevTools port")
            time.sleep(0.05)
        return int(marker.read_text().split()[0])

    @staticmethod
    def _targets(port: int) -> list[dict]:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=30) as reply:
            return json.loads(reply.read())

    def call(self, method: str, **params) -> dict:
        """Send a command; -> its result (events that come first are kept)."""
        self._next += 1
        number = self._next
        _send(self.socket, json.dumps({"id": number, "method": method, "params": params}))
        while True:
            message = json.loads(_receive(self.socket))
            if message.get("id") == number:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})
            self.events.append(message)

    def wait_event(self, method: str, timeout: float = 30, where=lambda params: True) -> dict:
        """The first event ``method`` (already received or coming) whose params pass."""
        deadline = time.monotonic() + timeout
        while True:
            for index, event in enumerate(self.events):
                if event.get("method") == method and where(event.get("params", {})):
                    return self.events.pop(index)["params"]
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"no {method} within {timeout} s")
            self.socket.settimeout(remaining)
            try:
                self.events.append(json.loads(_receive(self.socket)))
            except socket.timeout:
                raise TimeoutError(f"no {method} within {timeout} s") from None
            finally:
                self.socket.settimeout(None)

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True,
                           awaitPromise=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def screenshot(self, path: Path) -> Path:
        data = self.call("Page.captureScreenshot", format="png", captureBeyondViewport=True)["data"]
        Path(path).write_bytes(base64.b64decode(data))
        return Path(path)

    def close(self) -> None:
        if getattr(self, "socket", None) is not None:
            self.socket.close()
        self.process.terminate()
        try:
            self.process.wait(30)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(30)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def _connect(url: str) -> socket.socket:
    """A WebSocket client connection: the HTTP Upgrade handshake of RFC 6455."""
    assert url.startswith("ws://")
    address, _, path = url[len("ws://"):].partition("/")
    host, _, port = address.partition(":")
    connection = socket.create_connection((host, int(port)), timeout=30)
    key = base64.b64encode(os.urandom(16)).decode()
    connection.sendall((f"GET /{path} HTTP/1.1\r\nHost: {address}\r\nUpgrade: websocket\r\n"
                        f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                        "Sec-WebSocket-Version: 13\r\n\r\n").encode())
    reply = b""
    while b"\r\n\r\n" not in reply:
        chunk = connection.recv(4096)
        if not chunk:
            raise ConnectionError("the browser closed the connection during the handshake")
        reply += chunk
    status = reply.split(b"\r\n", 1)[0]
    if b" 101 " not in status + b" ":
        raise ConnectionError(f"WebSocket handshake refused: {status.decode(errors='replace')}")
    connection.settimeout(None)
    return connection


def _send(connection: socket.socket, text: str) -> None:
    """One text frame, final, masked (a client must mask what it sends)."""
    payload = text.encode()
    header = bytes([0x81])
    if len(payload) < 126:
        header += bytes([0x80 | len(payload)])
    elif len(payload) < 1 << 16:
        header += bytes([0x80 | 126]) + struct.pack("!H", len(payload))
    else:
        header += bytes([0x80 | 127]) + struct.pack("!Q", len(payload))
    mask = os.urandom(4)
    masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    connection.sendall(header + mask + masked)


def _exactly(connection: socket.socket, count: int) -> bytes:
    data = b""
    while len(data) < count:
        chunk = connection.recv(count - len(data))
        if not chunk:
            raise ConnectionError("the browser closed the connection")
        data += chunk
    return data


def _receive(connection: socket.socket) -> str:
    """One whole message (continuation frames joined; pings answered)."""
    parts = []
    while True:
        first, second = _exactly(connection, 2)
        opcode, length = first & 0x0F, second & 0x7F
        if length == 126:
            length = struct.unpack("!H", _exactly(connection, 2))[0]
        elif length == 127:
            length = struct.unpack("!Q", _exactly(connection, 8))[0]
        mask = _exactly(connection, 4) if second & 0x80 else None
        payload = _exactly(connection, length)
        if mask:
            payload = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        if opcode == 0x9:  # ping
            connection.sendall(bytes([0x8A, 0x80 | len(payload)]) + b"\0\0\0\0" + payload)
            continue
        if opcode == 0x8:
            raise ConnectionError("the browser closed the WebSocket")
        parts.append(payload)
        if first & 0x80:
            return b"".join(parts).decode()
