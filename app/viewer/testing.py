"""Tools to drive the 3D view without a browser (tests, benchmarks, debugging).

:class:`ViserProbe` is a minimal viser client over a real websocket: it says hello like
the browser does (a camera message), decodes every server frame and keeps the scene and
GUI state it was sent, and can press buttons or change GUI values.
:func:`serve_in_thread` runs an ASGI app under uvicorn on 127.0.0.1 for tests.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, Literal

from .protocol import Frame, decode_frame, encode_client_message, subprotocol

__all__ = ["ViserProbe", "serve_in_thread"]


@contextmanager
def serve_in_thread(app: Any, *, lifespan: Literal["on", "off"] = "on",
                    timeout_s: float = 20.0) -> Iterator[str]:
    """Serve ``app`` with uvicorn on 127.0.0.1 in a daemon thread; yields its base URL
    (``http://127.0.0.1:PORT``). The socket is bound before the server starts (an
    ephemeral port, no race with other processes for it). lifespan: run the app's
    startup and shutdown (``on``: the 3D view needs it) or not. RuntimeError when the
    server has not started within ``timeout_s`` or its thread died; on exit it is always
    stopped (and the socket closed)."""
    import uvicorn

    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    sock.listen(128)
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan=lifespan))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, name=f"uvicorn-{port}",
                              daemon=True)
    try:
        thread.start()
        deadline = time.monotonic() + timeout_s
        while not server.started:
            if not thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("the app did not start (uvicorn)")
            time.sleep(0.02)
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        if thread.is_alive():
            thread.join(timeout_s)
        sock.close()


class ViserProbe:
    """A scripted viser client (see the module docstring). Use as a context manager.

    url: ``ws://...`` of the relay (or of viser itself). headers: extra handshake headers
    (``Cookie``, ``Authorization``, ``Origin``). The handshake raises
    ``websockets.exceptions.InvalidStatus`` when the server refuses it.
    """

    def __init__(self, url: str, *, headers: dict[str, str] | None = None,
                 protocol: str | None = None, timeout_s: float = 20.0) -> None:
        from websockets.sync.client import connect

        self.url = url
        self.timeout_s = timeout_s
        self.ws = connect(url, subprotocols=[protocol or subprotocol()],  # type: ignore[list-item]
                          additional_headers=headers or {}, max_size=None, compression=None,
                          proxy=None, open_timeout=timeout_s)
        self.frames: list[Frame] = []
        self.nodes: dict[str, dict[str, Any]] = {}
        self.removed: set[str] = set()
        self.gui: dict[str, dict[str, Any]] = {}
        self.notifications: list[dict[str, Any]] = []
        self.closed_code: int | None = None

    def __enter__(self) -> ViserProbe:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        self.ws.close()

    def hello(self) -> bool:
        """Send the first camera message (viser counts a client as connected after it)."""
        from viser import _messages

        return self.send(_messages.ViewerCameraMessage(
            wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, 0.0, 0.0), fov=1.0, near=0.01, far=100.0,
            image_height=480, image_width=640, look_at=(0.0, 0.0, 1.0), up_direction=(0.0, -1.0, 0.0),
        ))

    def send(self, message: Any) -> bool:
        """Send a viser Message (or raw bytes); False (and ``closed_code`` set) when the
        server has closed the connection."""
        from websockets.exceptions import ConnectionClosed

        try:
            self.ws.send(message if isinstance(message, bytes) else encode_client_message(message))
        except ConnectionClosed as exc:
            self.closed_code = exc.rcvd.code if exc.rcvd is not None else 1006
            return False
        return True

    def _take(self, frame: Frame) -> None:
        self.frames.append(frame)
        for m in frame.messages:
            kind = m.get("type", "")
            name = m.get("name")
            if kind == "RemoveSceneNodeMessage" and isinstance(name, str):
                self.nodes.pop(name, None)
                self.removed.add(name)
            elif isinstance(name, str) and "props" in m:
                self.nodes[name] = m
                self.removed.discard(name)
            elif kind.startswith("Gui") and kind.endswith("Message") and "props" in m and "uuid" in m:
                self.gui[m["uuid"]] = m
            elif kind == "GuiUpdateMessage" and m.get("uuid") in self.gui:
                g = self.gui[m["uuid"]]
                for k, v in m.get("updates", {}).items():
                    if k == "value":
                        g["value"] = v
                    else:
                        g["props"][k] = v
            elif kind == "NotificationShowMessage":
                self.notifications.append(m["props"])

    def pump(self, until: Callable[[ViserProbe], bool] | None = None, *,
             timeout_s: float | None = None, quiet_s: float = 0.0) -> bool:
        """Receive frames until ``until(self)`` holds (True) or the time is up (False).
        With ``until`` None, receive until ``quiet_s`` seconds pass without a frame."""
        from websockets.exceptions import ConnectionClosed

        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            if until is not None and until(self):
                return True
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            try:
                # poll: ``until`` may wait on something other than frames
                data = self.ws.recv(timeout=min(left, quiet_s) if until is None and quiet_s
                                    else min(left, 0.1))
            except TimeoutError:
                if until is None:
                    return True
                continue
            except ConnectionClosed as exc:
                self.closed_code = exc.rcvd.code if exc.rcvd is not None else 1006
                return until(self) if until is not None else False
            if isinstance(data, bytes):
                self._take(decode_frame(data))

    # ---------------------------------------------------------------- queries

    def node(self, name: str) -> dict[str, Any] | None:
        return self.nodes.get(name)

    def labels(self) -> dict[str, dict[str, Any]]:
        """GUI elements by label (markdown by its content under ``_markdown``)."""
        out: dict[str, dict[str, Any]] = {}
        for g in self.gui.values():
            label = g["props"].get("label")
            if isinstance(label, str):
                out[label] = g
        return out

    def markdown(self) -> list[str]:
        return [g["props"].get("_markdown", "") for g in self.gui.values()
                if g.get("type") == "GuiMarkdownMessage"]

    def press(self, label: str) -> None:
        """Click the button ``label`` (as the browser does)."""
        self.set_value(label, True)

    def set_value(self, label: str, value: Any) -> None:
        from viser import _messages

        g = self.labels()[label]
        self.send(_messages.GuiUpdateMessage(uuid=g["uuid"], updates={"value": value}))
