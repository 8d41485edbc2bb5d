"""Optional third-party modules in tests: import one, or skip with the reason.

``pytest.importorskip`` skips only when the module is not installed; a module that is
installed but cannot load (Open3D without Debian's ``libusb-1.0-0``: ``ImportError:
libusb-1.0.so.0: cannot open shared object file``) makes it *raise*, which is a collection
error on a fresh machine. :func:`import_or_skip` skips in both cases, naming the missing
module or the missing system library and its Debian package.
"""

from __future__ import annotations

import importlib
from types import ModuleType

import pytest

from glassrecon_core.nav.mapping import OPEN3D_SYSTEM_LIBRARIES, missing_system_library

__all__ = ["import_or_skip"]


def import_or_skip(name: str) -> ModuleType:
    """Import module ``name`` or skip the calling test (or module, at import time).

    Skips when ``name`` (or a module it needs) is not installed, and when it is installed but
    the loader cannot find a shared library; any other import error is raised (a real bug)."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        pytest.skip(f"{name}: the Python module {exc.name or name} is not installed "
                    "(pip install -e '.[dev]' installs every test dependency)", allow_module_level=True)
    except (ImportError, OSError) as exc:
        lib = missing_system_library(exc)
        if lib is None:
            raise
        pkg = OPEN3D_SYSTEM_LIBRARIES.get(lib)
        hint = f"apt-get install {pkg}" if pkg else f"install the system package that provides {lib}"
        pytest.skip(f"{name} is installed but cannot load: the system library {lib} is missing "
                    f"({hint}; scripts/system-packages nav)", allow_module_level=True)
