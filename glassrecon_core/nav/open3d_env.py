"""Loading Open3D: the system libraries it needs, and one-line messages when it cannot load.

Kept apart from :mod:`glassrecon_core.nav.mapping` (which re-exports these names) so that
the mapping module stays about maps.
"""

from __future__ import annotations

import re
from typing import Any

from glassrecon_core.errors import GlassReconError

__all__ = ["OPEN3D_SYSTEM_LIBRARIES", "missing_system_library", "o3d_message", "open3d_load_error",
           "require_open3d"]

#: Debian package of each shared library Open3D (open3d-cpu 0.20, ``readelf -d``) loads from the
#: system; the same names as scripts/system-packages.txt's ``nav`` group (a test keeps them in step).
OPEN3D_SYSTEM_LIBRARIES: dict[str, str] = {
    "libusb-1.0.so.0": "libusb-1.0-0",
    "libGL.so.1": "libgl1",
    "libEGL.so.1": "libegl1",
    "libX11.so.6": "libx11-6",
    "libudev.so.1": "libudev1",
    "libidn2.so.0": "libidn2-0",
}

_MISSING_SO = re.compile(r"(?P<lib>[^\s:/]+\.so(?:\.[0-9]+)*): cannot open shared object file")


def missing_system_library(exc: BaseException) -> str | None:
    """The shared library (``libusb-1.0.so.0``) that the dynamic loader could not find, as
    named in an ImportError / OSError message, or None when the error is of another kind."""
    m = _MISSING_SO.search(str(exc))
    return m.group("lib") if m else None


def open3d_load_error(exc: BaseException) -> str:
    """One line saying why ``import open3d`` failed with ``exc`` and how to fix it: the missing
    system library and its Debian package when the loader names one, the pip extra when Open3D
    is not installed at all, the loader's own message otherwise."""
    if isinstance(exc, ModuleNotFoundError) and (exc.name or "").split(".")[0] == "open3d":
        return "Open3D is not installed: pip install 'glassrecon[nav]' (or pip install open3d-cpu)"
    lib = missing_system_library(exc)
    if lib is None:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return f"Open3D is installed but cannot load: {first}"
    pkg = OPEN3D_SYSTEM_LIBRARIES.get(lib)
    fix = (f"apt-get install {pkg}" if pkg else
           f"install the system package that provides {lib} (Debian: apt-file search {lib})")
    return (f"Open3D is installed but cannot load: the system library {lib} is missing; "
            f"install it with: {fix} (Debian/Ubuntu, as root)")


def require_open3d() -> Any:
    """Import Open3D, or raise GlassReconError saying what is missing (a system library and
    its Debian package, or the ``nav`` extra) and how to install it."""
    try:
        import open3d as o3d  # noqa: PLC0415
    except (ImportError, OSError) as exc:
        raise GlassReconError(f"mapping needs Open3D. {open3d_load_error(exc)}") from exc
    return o3d


def o3d_message(exc: BaseException) -> str:
    """The message of an Open3D error on one line: without its colour codes and the C++
    signature and source position in front of it."""
    text = " ".join(re.sub(r"\x1b\[[0-9;]*m", "", str(exc)).split())
    m = re.search(r"\.(?:cpp|h|cu):\d+: (.*)$", text)
    return (m.group(1) if m else text).strip() or type(exc).__name__
