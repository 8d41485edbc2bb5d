"""A fresh machine: the system package list, its installer, a clear ``glassrecon map`` error
when Open3D cannot load, and tests that skip (never error) without Open3D's libraries."""

from __future__ import annotations

import builtins
import importlib
import os
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from app.cli import main
from glassrecon_core.nav.mapping import OPEN3D_SYSTEM_LIBRARIES, missing_system_library, open3d_load_error
from tests.optional import import_or_skip

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "system-packages"
LIST = ROOT / "scripts" / "system-packages.txt"

# The messages the loader and Python really give (Debian bookworm, open3d-cpu 0.20).
LIBUSB = "libusb-1.0.so.0: cannot open shared object file: No such file or directory"
LIBGL = "libGL.so.1: cannot open shared object file: No such file or directory"
NOT_INSTALLED = ModuleNotFoundError("No module named 'open3d'", name="open3d")


def _list_rows() -> list[list[str]]:
    rows = []
    for line in LIST.read_text().splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            rows.append(line.split())
    return rows


# ------------------------------------------------------------ the one list


def test_open3d_libraries_match_the_nav_group_of_the_list() -> None:
    nav = {r[2]: r[0] for r in _list_rows() if r[1] == "nav" and len(r) > 2}
    assert nav == OPEN3D_SYSTEM_LIBRARIES
    assert {r[1] for r in _list_rows()} == {"nav", "test"}
    assert "chromium" in {r[0] for r in _list_rows() if r[1] == "test"}


def _needed(path: Path) -> list[str]:
    """DT_NEEDED entries of a 64-bit little-endian ELF shared object (what readelf -d shows)."""
    data = path.read_bytes()
    assert data[:4] == b"\x7fELF" and data[4] == 2 and data[5] == 1
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
    out: list[str] = []
    for _name, typ, _f, _a, off, size, link, _i, _al, entsize in sections:
        if typ != 6:  # SHT_DYNAMIC
            continue
        stroff = sections[link][4]
        for k in range(0, size, entsize):
            tag, val = struct.unpack_from("<qQ", data, off + k)
            if tag == 1:  # DT_NEEDED
                end = data.index(b"\0", stroff + val)
                out.append(data[stroff + val:end].decode())
    return out


def test_every_system_library_open3d_links_is_in_the_list() -> None:
    spec = importlib.util.find_spec("open3d")
    if spec is None or not spec.submodule_search_locations:
        pytest.skip("open3d is not installed")
    pkg = Path(next(iter(spec.submodule_search_locations)))
    libs = sorted(pkg.glob("libOpen3D.so*")) + sorted(pkg.glob("pybind*.so"))
    assert libs, f"no libOpen3D.so in {pkg}"
    bundled = {p.name for p in pkg.iterdir()}
    # glibc and the GCC runtime are in every Debian image (python:3.11-slim included)
    base = {"libc.so.6", "libm.so.6", "libpthread.so.0", "libdl.so.2", "librt.so.1",
            "ld-linux-x86-64.so.2", "libstdc++.so.6", "libgcc_s.so.1"}
    needed = {n for lib in libs for n in _needed(lib)} - bundled - base
    assert needed and needed <= set(OPEN3D_SYSTEM_LIBRARIES), needed - set(OPEN3D_SYSTEM_LIBRARIES)


# ------------------------------------------------------------ scripts/system-packages


def _stubs(tmp: Path, *, installed: set[str], uid: int) -> dict[str, str]:
    """PATH with fake dpkg-query / apt-get / id: apt-get logs its arguments."""
    bin_ = tmp / "bin"
    bin_.mkdir()
    log = tmp / "apt.log"
    scripts = {
        "dpkg-query": "#!/bin/sh\nfor p; do :; done\n"
                      f'case " {" ".join(sorted(installed))} " in *" $p "*) echo installed;; '
                      "*) echo not-installed;; esac\n",
        "apt-get": f'#!/bin/sh\necho "$@" >> {log}\n',
        "id": f"#!/bin/sh\necho {uid}\n",
    }
    for name, text in scripts.items():
        (bin_ / name).write_text(text)
        (bin_ / name).chmod(0o755)
    return {**os.environ, "PATH": f"{bin_}:{os.environ['PATH']}"}


def _all_packages() -> set[str]:
    return {r[0] for r in _list_rows()}


def test_installs_only_the_missing_packages_with_apt_when_root(tmp_path: Path) -> None:
    env = _stubs(tmp_path, installed=_all_packages() - {"libusb-1.0-0"}, uid=0)
    r = subprocess.run([str(SCRIPT), "nav", "test"], env=env, capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    calls = (tmp_path / "apt.log").read_text().splitlines()
    assert any(c.endswith("update") for c in calls)
    install = [c for c in calls if " install " in f" {c} "]
    assert len(install) == 1 and install[0].split()[-2:] == ["--no-install-recommends", "libusb-1.0-0"]
    assert "libusb-1.0-0" in r.stderr


def test_nothing_to_do_when_everything_is_installed(tmp_path: Path) -> None:
    env = _stubs(tmp_path, installed=_all_packages(), uid=0)
    r = subprocess.run([str(SCRIPT), "nav", "test"], env=env, capture_output=True, text=True, check=False)
    assert r.returncode == 0 and r.stderr == "" and not (tmp_path / "apt.log").exists()


def test_warns_naming_the_packages_when_not_root(tmp_path: Path) -> None:
    env = _stubs(tmp_path, installed=set(), uid=1000)
    r = subprocess.run([str(SCRIPT), "nav"], env=env, capture_output=True, text=True, check=False)
    assert r.returncode == 0 and not (tmp_path / "apt.log").exists()
    assert "WARNING" in r.stderr and "apt-get install libusb-1.0-0 libgl1" in r.stderr
    assert "chromium" not in r.stderr  # only the groups asked for
    strict = subprocess.run([str(SCRIPT), "--strict", "nav"], env=env, capture_output=True, text=True,
                            check=False)
    assert strict.returncode == 1


def test_list_and_bad_group() -> None:
    r = subprocess.run([str(SCRIPT), "--list", "nav"], capture_output=True, text=True, check=True)
    assert r.stdout.split() == [r[0] for r in _list_rows() if r[1] == "nav"]
    bad = subprocess.run([str(SCRIPT), "gpu"], capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "unknown system package group 'gpu'" in bad.stderr


def test_the_scripts_use_the_list() -> None:
    assert "scripts/system-packages nav test" in (ROOT / "scripts" / "test").read_text()
    assert "scripts/system-packages nav" in (ROOT / "scripts" / "demo").read_text()
    assert "scripts/system-packages --strict nav" in (ROOT / "Dockerfile").read_text()


# ------------------------------------------------------------ glassrecon map without Open3D


def _break_open3d(monkeypatch: pytest.MonkeyPatch, exc: BaseException) -> None:
    real = builtins.__import__

    def fake(name: str, *args: Any, **kwargs: Any) -> Any:
        if name == "open3d" or name.startswith("open3d."):
            raise exc
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake)


@pytest.mark.parametrize(("exc", "expect"), [
    (ImportError(LIBUSB), "the system library libusb-1.0.so.0 is missing; install it with: "
                          "apt-get install libusb-1.0-0"),
    (OSError(LIBGL), "the system library libGL.so.1 is missing; install it with: apt-get install libgl1"),
    (ImportError("libfoo.so.3: cannot open shared object file: No such file or directory"),
     "install the system package that provides libfoo.so.3"),
])
def test_map_names_the_missing_library(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
                                       tmp_path: Path, exc: BaseException, expect: str) -> None:
    _break_open3d(monkeypatch, exc)
    assert main(["map", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("glassrecon map: error: ")
    assert expect in err and "pip install" not in err


def test_map_says_pip_install_when_open3d_is_not_installed(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _break_open3d(monkeypatch, NOT_INSTALLED)
    assert main(["map", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'glassrecon[nav]'" in err and "apt-get" not in err


def test_plan_without_scikit_image_is_one_line(monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """``glassrecon plan`` without the nav extra's scikit-image: no traceback, one line
    naming the package and the extra (before any map is read)."""
    import numpy as np

    from glassrecon_core.nav.mapping import FREE, OccupancyGrid, write_occupancy_map

    _, yml = write_occupancy_map(OccupancyGrid(data=np.full((20, 20), FREE, np.int8), resolution_m=0.1),
                                 tmp_path / "m" / "map.yaml")
    for mod in [m for m in sys.modules if m == "skimage" or m.startswith("skimage.")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setitem(sys.modules, "skimage", None)  # import skimage now raises ImportError
    assert main(["plan", str(yml), "--start", "0.5", "0.5", "--goal", "1.5", "1.5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("glassrecon plan: error: path planning needs scikit-image")
    assert "pip install 'glassrecon[nav]'" in err
    assert not (tmp_path / "m" / "path.png").exists()


def test_load_error_of_another_kind_is_quoted() -> None:
    msg = open3d_load_error(ImportError("/x/libOpen3D.so.0.20: undefined symbol: _ZN5o3d"))
    assert msg == "Open3D is installed but cannot load: /x/libOpen3D.so.0.20: undefined symbol: _ZN5o3d"
    assert missing_system_library(ImportError("/x/libOpen3D.so.0.20: undefined symbol: x")) is None


# ------------------------------------------------------------ tests skip without the libraries


def test_import_or_skip_skips_on_a_missing_library(monkeypatch: pytest.MonkeyPatch) -> None:
    def fake(name: str) -> Any:
        raise ImportError(LIBUSB)

    monkeypatch.setattr(importlib, "import_module", fake)
    with pytest.raises(pytest.skip.Exception,
                       match=r"libusb-1\.0\.so\.0 is missing \(apt-get install libusb-1\.0-0"):
        import_or_skip("open3d")
    monkeypatch.setattr(importlib, "import_module", lambda name: (_ for _ in ()).throw(NOT_INSTALLED))
    with pytest.raises(pytest.skip.Exception, match="the Python module open3d is not installed"):
        import_or_skip("open3d")
    monkeypatch.setattr(importlib, "import_module",
                        lambda name: (_ for _ in ()).throw(ImportError("cannot import name 'x'")))
    with pytest.raises(ImportError, match="cannot import name"):  # a real bug is not hidden
        import_or_skip("open3d")


@pytest.mark.slow
def test_nav_tests_skip_when_open3d_cannot_load(tmp_path: Path) -> None:
    """The nav test modules, collected where ``import open3d`` fails as on a machine without
    libusb (a stand-in open3d package raising the loader's error), skip instead of erroring."""
    fake = tmp_path / "site" / "open3d"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text(f"raise ImportError({LIBUSB!r})\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(fake.parent), str(ROOT)])}
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:randomly", "-p", "no:cacheprovider",
                        "-rs", "tests/app/test_cli_nav.py", "tests/core/test_mapping.py"],
                       cwd=ROOT, env=env, capture_output=True, text=True, check=False, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:]
    assert "error" not in r.stdout.splitlines()[-1]
    # the nav module skipped as a whole, the Open3D tests of test_mapping one by one
    assert r.stdout.count("libusb-1.0.so.0 is missing (apt-get install libusb-1.0-0") >= 2


def test_with_an_install_log_apts_output_goes_there(tmp_path: Path) -> None:
    """scripts/demo sets GLASSRECON_INSTALL_LOG: the new user sees two lines, not apt's 50."""
    env = _stubs(tmp_path, installed=_all_packages() - {"libusb-1.0-0"}, uid=0)
    noisy = tmp_path / "bin" / "apt-get"
    noisy.write_text(f'#!/bin/sh\necho "$@" >> {tmp_path / "apt.log"}\n'
                     'i=0; while [ $i -lt 30 ]; do echo "Get:$i http://deb.debian.org noise"; '
                     'i=$((i+1)); done\n'
                     'echo "Progress: [ 40%] [####......]" >&2\n')
    log = tmp_path / "build" / "install.log"
    r = subprocess.run([str(SCRIPT), "nav"], env={**env, "GLASSRECON_INSTALL_LOG": str(log)},
                       capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and len(r.stderr.splitlines()) == 2, r.stderr
    assert "libusb-1.0-0" in r.stderr and str(log) in r.stderr
    text = log.read_text()
    assert text.count("noise") == 60 and "Progress" in text  # update and install, both kept
    assert "scripts/system-packages nav" in (ROOT / "scripts" / "demo").read_text()
    assert "GLASSRECON_INSTALL_LOG" in (ROOT / "scripts" / "demo").read_text()
