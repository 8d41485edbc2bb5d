"""Reading ROS bags with ``rosbags``: where a bag is (:func:`resolve_bag_path`), the typestore
of a ROS distribution for bags that store no definitions, an open reader (:func:`open_bag`),
its messages and their deserialization with one-line errors, and what a bag holds
(:class:`BagInfo`). The importers (:mod:`.rosbag`, :mod:`.realsense`) build on it."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from glassrecon_core.errors import GlassReconError

from .layout import RecordingError
from .rosmsg import require_rosbags

__all__ = [
    "DEFAULT_DISTRO",
    "DISTROS",
    "BagInfo",
    "Distro",
    "bag_error",
    "bag_info",
    "bag_messages",
    "default_typestore",
    "deserializer",
    "layout_error",
    "open_bag",
    "resolve_bag_path",
]


def resolve_bag_path(bag: str | Path) -> Path:
    """The path rosbags opens: a ROS 1 ``.bag`` file, a ROS 2 bag folder (with its
    ``metadata.yaml``; the yaml itself names its folder), or a bare ROS 2 storage file
    (``.db3`` sqlite3, ``.mcap``), read directly without a metadata.yaml. A folder without
    metadata.yaml holding exactly one storage file is read as that file. RecordingError when
    it is missing or none of these."""
    p = Path(bag)
    if not p.exists():
        raise RecordingError(f"bag not found: {p}")
    if p.is_file() and p.name == "metadata.yaml":
        p = p.parent
    if p.is_file() and p.suffix in (".db3", ".mcap"):
        if (p.parent / "metadata.yaml").exists():
            return p.parent
        return p
    if p.is_dir():
        if (p / "metadata.yaml").exists():
            return p
        storage = sorted(f for f in p.iterdir() if f.suffix in (".db3", ".mcap") and f.is_file())
        if len(storage) == 1:
            return storage[0]
        hint = (f"; it holds {', '.join(f.name for f in storage[:3])}: name one of them, or "
                f"ros2 bag reindex {p} recreates the metadata.yaml") if storage else ""
        raise RecordingError(f"{p}: not a ROS 2 bag folder (no metadata.yaml){hint}")
    if p.suffix != ".bag":
        raise RecordingError(f"{p}: not a bag (expected a ROS 1 .bag file, a ROS 2 bag folder or its "
                             ".db3 / .mcap file)")
    return p


#: ``distro``: the ROS distribution whose message layouts read a bag that stores no definitions
Distro = Literal["humble", "foxy", "galactic", "iron", "jazzy", "noetic"]
DISTROS: tuple[str, ...] = ("humble", "foxy", "galactic", "iron", "jazzy", "noetic")
#: the default ``distro``: Humble, the LTS whose default sqlite3 storage stores no definitions
DEFAULT_DISTRO: Distro = "humble"


def default_typestore(distro: str) -> Any:
    """rosbags' typestore of ROS distribution ``distro`` (one of :data:`DISTROS`)."""
    from rosbags.typesys import Stores, get_typestore

    if distro not in DISTROS:
        raise RecordingError(f"unknown ROS distribution {distro!r}; choose one of {', '.join(DISTROS)}")
    store = Stores.ROS1_NOETIC if distro == "noetic" else getattr(Stores, f"ROS2_{distro.upper()}")
    return get_typestore(store)


def _fill_missing_types(reader: Any, store: Any) -> list[str]:
    """Register the types of connections the bag has no definition for (a bag may store some
    and not others) from ``store``; returns those types."""
    known = reader.typestore.fielddefs
    missing = sorted({c.msgtype for c in reader.connections if c.msgtype not in known})
    have = {t: store.fielddefs[t] for t in missing if t in store.fielddefs}
    if have:
        reader.typestore.register(have)
    return sorted(have)


def bag_error(path: Path, exc: BaseException) -> RecordingError:
    """A failure of the bag reader on ``path`` (a corrupt chunk, a truncated file) as one line."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    if len(text) > 200:
        text = text[:200] + "..."
    return RecordingError(f"{path}: cannot read the bag, it is corrupt or truncated ({text})")


def layout_error(topic: str, msgtype: str, exc: BaseException, *, distro: str | None) -> RecordingError:
    """A message that cannot be deserialized with the layout it was read with, in one line;
    ``distro``: the distribution whose typestore gave the layout (None: the bag's own)."""
    why = " ".join(str(exc).split())[:160] or type(exc).__name__
    if distro is None:
        return RecordingError(f"topic '{topic}': a {msgtype} message does not match the bag's own "
                              f"definition of it, the bag is corrupt ({why})")
    return RecordingError(f"topic '{topic}': a {msgtype} message does not match the {distro} layout of "
                          f"{msgtype} (the bag stores no definition; {why}): read it with the distro it "
                          f"was recorded with ({', '.join(DISTROS)})")


@contextmanager
def open_bag(bag: str | Path, *, distro: str = DEFAULT_DISTRO) -> Iterator[Any]:
    """An open ``AnyReader`` on ``bag`` (see :func:`resolve_bag_path`); message types the bag
    stores no definition of come from ``distro``'s typestore (the reader's ``from_store``
    lists them). Errors while opening become one-line RecordingErrors naming the bag."""
    rb = require_rosbags()
    path = resolve_bag_path(bag)
    store = default_typestore(distro)
    try:
        reader = rb.AnyReader([path], default_typestore=store)
        reader.open()
        reader.from_store = set(_fill_missing_types(reader, store))
        if not any(c.msgdef.data for c in reader.connections):
            reader.from_store |= {c.msgtype for c in reader.connections}
        reader.distro = distro
    except GlassReconError:
        raise
    except Exception as exc:  # noqa: BLE001 - any failure of a third-party reader is a bad bag
        raise bag_error(path, exc) from None
    try:
        yield reader
    finally:
        try:
            reader.close()
        except Exception:  # noqa: BLE001, S110 - closing a broken reader
            pass


def deserializer(reader: Any, topics: dict[str, str]) -> Callable[[Any, str], Any]:
    """``deser(raw, msgtype)`` of an open :func:`open_bag` reader: a message that does not
    deserialize is a one-line :func:`layout_error` naming its topic (``topics``: msgtype ->
    a topic of that type) and, for a type from the typestore, the distribution."""
    from_store: set[str] = getattr(reader, "from_store", set())
    distro = getattr(reader, "distro", None)

    def deser(raw: Any, typ: str) -> Any:
        try:
            return reader.deserialize(raw, typ)
        except Exception as exc:  # noqa: BLE001 - the serde's errors (SerdeError, struct, index)
            raise layout_error(topics.get(typ, "?"), typ, exc,
                               distro=distro if typ in from_store else None) from None
    return deser


@dataclass(frozen=True)
class BagInfo:
    """path; format ``ros1`` or ``ros2``; storage ``bag``, ``sqlite3`` or ``mcap``;
    topics: name -> (message type, message count); start_ns, end_ns: bag time span."""

    path: Path
    format: str
    storage: str
    topics: dict[str, tuple[str, int]]
    start_ns: int
    end_ns: int

    def listing(self) -> str:
        """The topics as ``name (type, N msgs)``, comma separated."""
        return ", ".join(f"{k} ({t}, {n} msgs)" for k, (t, n) in sorted(self.topics.items())) or "none"


def bag_info(reader: Any, path: Path) -> BagInfo:
    """What :class:`BagInfo` says of an open reader."""
    topics = {name: (str(info.msgtype), int(info.msgcount)) for name, info in reader.topics.items()}
    if reader.is2:
        files = [path] if path.is_file() else list(path.iterdir())
        storage = "mcap" if any(p.suffix == ".mcap" for p in files) else "sqlite3"
    else:
        storage = "bag"
    start = int(reader.start_time) if topics and reader.message_count else 0
    end = int(reader.end_time) if topics and reader.message_count else 0
    return BagInfo(path, "ros2" if reader.is2 else "ros1", storage, topics, start, end)


def bag_messages(reader: Any, path: Path, conns: list[Any], start: int | None,
                 stop: int | None) -> Iterator[tuple[Any, int, Any]]:
    """``(connection, bag time ns, raw bytes)`` of ``conns`` between ``start`` and ``stop``
    (bag time ns, None: open) of an open reader; a failure of the reader (a corrupt chunk, a
    truncated file) is a one-line :func:`bag_error` naming ``path``."""
    try:
        yield from reader.messages(connections=conns, start=start, stop=stop)
    except GlassReconError:
        raise
    except Exception as exc:  # noqa: BLE001 - a corrupt chunk, a truncated file
        raise bag_error(path, exc) from None
