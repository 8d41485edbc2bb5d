"""viser's websocket protocol, as much of it as the relay and the tests need.

Read from viser 1.1 (``viser/infra/_infra.py``, ``client/src/WebsocketClientWorker.ts``):

- The browser offers exactly one subprotocol, ``viser-v<VERSION>``; the server picks it
  and closes with 1002 when the versions differ.
- Browser -> server: one binary message per viser ``Message``, plain msgpack of
  ``Message.as_serializable_dict()`` (a map with a ``"type"`` key).
- Server -> browser: one binary message per window of messages: 8 bytes little-endian
  size of the msgpack, 8 bytes size of its zstd compression, the compressed msgpack
  ``{"messages", "timestampSec", "binaryBufferLengths"}``, then the numpy buffers (each
  8-byte aligned) that the messages refer to by ``{"__binary_index", "dtype"}``. A 500k
  point cloud is one ~7.5 MB message.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import msgspec
import numpy as np
import numpy.typing as npt

__all__ = [
    "BLOCKED_CLIENT_MESSAGES",
    "Frame",
    "client_message_type",
    "decode_frame",
    "encode_client_message",
    "subprotocol",
]

#: Browser -> server messages the relay never forwards: viser's share tunnel
#: (a public URL to this server through share.viser.studio).
BLOCKED_CLIENT_MESSAGES = frozenset({"ShareUrlRequest", "ShareUrlDisconnect"})


def subprotocol() -> str:
    """The websocket subprotocol of the installed viser (``viser-v1.1.1``)."""
    import viser

    return f"viser-v{viser.__version__}"


def client_message_type(raw: bytes) -> str | None:
    """The ``type`` of a browser -> server message, or None when it is not a msgpack map
    with a string ``type`` (viser would fail to decode it too)."""
    try:
        data = msgspec.msgpack.decode(raw)
    except msgspec.DecodeError:
        return None
    if not isinstance(data, dict):
        return None
    kind = data.get("type")
    return kind if isinstance(kind, str) else None


def encode_client_message(message: Any) -> bytes:
    """Bytes of a viser ``Message`` as the browser sends it (tests, tools)."""
    return msgspec.msgpack.encode(message.as_serializable_dict())


@dataclass(frozen=True)
class Frame:
    """One decoded server -> browser websocket message.

    messages: the viser messages as dicts (``"type"`` and their fields), numpy fields as
    arrays (1-D, the dtype of the placeholder; reshape yourself). size: bytes on the wire.
    """

    messages: tuple[dict[str, Any], ...]
    size: int

    def of_type(self, kind: str) -> list[dict[str, Any]]:
        """The messages of type ``kind``, in order."""
        return [m for m in self.messages if m.get("type") == kind]


def _resolve(obj: Any, buffers: list[npt.NDArray[Any]]) -> Any:
    if isinstance(obj, dict):
        if "__binary_index" in obj and "dtype" in obj:
            return buffers[int(obj["__binary_index"])].view(np.dtype(obj["dtype"]))
        return {k: _resolve(v, buffers) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_resolve(v, buffers) for v in obj]
    return obj


def decode_frame(data: bytes) -> Frame:
    """Decode a server -> browser message (see the module docstring)."""
    import zstandard

    if len(data) < 16:
        raise ValueError(f"viser frame of {len(data)} bytes is shorter than its 16-byte header")
    n_inner = int.from_bytes(data[0:8], "little")
    n_comp = int.from_bytes(data[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[16 : 16 + n_comp], max_output_size=n_inner)
    payload = msgspec.msgpack.decode(inner)
    offset = 16 + n_comp
    buffers: list[npt.NDArray[Any]] = []
    raw = np.frombuffer(data, dtype=np.uint8)
    for length in payload.get("binaryBufferLengths", ()):
        offset += (8 - offset % 8) % 8
        buffers.append(raw[offset : offset + int(length)])
        offset += int(length)
    if offset > len(data):
        raise ValueError(f"viser frame truncated: buffers need {offset} bytes, got {len(data)}")
    messages = tuple(_resolve(m, buffers) for m in payload.get("messages", ()))
    return Frame(messages=messages, size=len(data))
