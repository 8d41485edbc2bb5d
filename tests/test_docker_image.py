"""The Docker image without a Docker engine: the Dockerfile's layer order (system packages,
then dependencies from the lock file alone, then the source), its base (a named Debian
release), its HEALTHCHECK, and its start command run against a temporary folder with pip
and the package registries out of reach (the HEALTHCHECK's command asked against it)."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCKERFILE = ROOT / "Dockerfile"
SOURCE = ("glassrecon_core", "app", "static", "README.md")


def _instructions() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) of the Dockerfile, continuation lines joined."""
    text = re.sub(r"\\\n", " ", DOCKERFILE.read_text())
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), " ".join(rest.split())))
    return out


def _index(pred: Callable[[tuple[str, str]], bool]) -> int:
    for i, ins in enumerate(_instructions()):
        if pred(ins):
            return i
    raise AssertionError(f"no instruction matches in {DOCKERFILE}")


def _cmd() -> list[str]:
    (args,) = [a for w, a in _instructions() if w == "CMD"]
    argv = json.loads(args)  # exec form: no shell at start
    assert isinstance(argv, list) and all(isinstance(a, str) for a in argv)
    return argv


def test_layers_system_packages_then_dependencies_then_source() -> None:
    ins = _instructions()
    # the Debian release named, not whatever `python:3.11-slim` points at today (item 16)
    assert ins[0] == ("FROM", "python:3.11-slim-trixie")
    copies = [(i, a) for i, (w, a) in enumerate(ins) if w == "COPY"]
    system = _index(lambda x: x[0] == "RUN" and "scripts/system-packages --strict nav" in x[1])
    deps = _index(lambda x: x[0] == "RUN" and "--require-hashes -r requirements/demo.lock" in x[1])
    pkg = _index(lambda x: x[0] == "RUN" and "pip install --no-deps ." in x[1])
    first_source = min(i for i, a in copies if a.split()[0] in SOURCE)
    # before the dependency layer only the package list, its installer and the lock arrive
    for i, a in copies:
        if i < deps:
            assert set(a.split()[:-1]) <= {"scripts/system-packages", "scripts/system-packages.txt",
                                            "requirements/demo.lock"}, a
    assert system < deps < first_source < pkg
    assert ins[deps][1] == "pip install --require-hashes -r requirements/demo.lock"  # the lock alone
    assert (ROOT / "requirements" / "demo.lock").is_file()
    assert "rm -rf /var/lib/apt/lists/*" in ins[system][1]
    # every file the package is built from is copied before it is installed
    copied = {src for i, a in copies if i < pkg for src in a.split()[:-1]}
    assert set(SOURCE) | {"pyproject.toml"} <= copied
    assert not any(w == "COPY" and a.split()[0] == "." for w, a in ins), "COPY . . defeats the layers"
    env = " ".join(a for w, a in ins if w == "ENV")
    assert "PIP_NO_CACHE_DIR=1" in env


def test_start_command_installs_nothing() -> None:
    argv = _cmd()
    assert argv[:2] == ["glassrecon", "demo"]
    assert not [w for w, _ in _instructions() if w == "ENTRYPOINT"]
    joined = " ".join(argv)
    for word in ("pip", "venv", "scripts/", "apt", "install"):
        assert word not in joined


def _healthcheck() -> tuple[str, list[str]]:
    """(the HEALTHCHECK's options, its exec-form command)."""
    (args,) = [a for w, a in _instructions() if w == "HEALTHCHECK"]
    opts, sep, cmd = args.partition(" CMD ")
    assert sep, "HEALTHCHECK needs a CMD"
    argv = json.loads(cmd)
    assert isinstance(argv, list) and all(isinstance(a, str) for a in argv)
    return opts, argv


def test_healthcheck_asks_healthz_with_what_the_image_has() -> None:
    """python:3.11-slim has no curl or wget: the probe is Python's urllib, on the port the
    CMD serves, and it fails on anything but 200 (a 503 raises)."""
    opts, argv = _healthcheck()
    assert argv[:2] == ["python", "-c"] and len(argv) == 3
    port = _cmd()[_cmd().index("--port") + 1]
    assert f"'http://127.0.0.1:{port}/healthz'" in argv[2]
    assert "ProxyHandler({})" in argv[2] and "r.status == 200" in argv[2]
    for word in ("curl", "wget"):
        assert word not in argv[2]
    assert "--start-period=" in opts and "--timeout=" in opts


def test_demo_script_and_image_install_the_same_extras() -> None:
    demo = (ROOT / "scripts" / "demo").read_text()
    (extras,) = re.findall(r'^DEMO_EXTRAS="([^"]+)"', demo, re.M)
    arg = [a for w, a in _instructions() if w == "ARG" and a.startswith("EXTRAS=")]
    assert arg == [f"EXTRAS={extras}"] and "nav" in extras.split(",")
    assert 'glassrecon demo "$DATA"' in demo  # scripts/demo = install + the image's command


def test_requirements_are_pyprojects() -> None:
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "requirements"), "postgres,nav"],
                         capture_output=True, text=True, check=True).stdout.split()
    assert "numpy>=1.26" in out and "open3d-cpu>=0.20" in out and "psycopg[binary]>=3.1" in out
    bad = subprocess.run([sys.executable, str(ROOT / "scripts" / "requirements"), "gpu"],
                         capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "unknown extra(s) gpu" in bad.stderr


def test_dockerignore_keeps_the_context_small() -> None:
    ignored = {ln.strip() for ln in (ROOT / ".dockerignore").read_text().splitlines()
               if ln.strip() and not ln.startswith("#")}
    assert {".git", ".venv", "demo_data", "**/__pycache__", ".pytest_cache", ".mypy_cache",
            ".ruff_cache", ".hypothesis"} <= ignored
    copied = {src for w, a in _instructions() if w == "COPY" for src in a.split()[:-1]}
    assert not copied & ignored


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _status(url: str, token: str | None = None) -> int:
    req = urllib.request.Request(url, headers={"Authorization": f"Bearer {token}"} if token else {})
    opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))
    try:
        with opener.open(req, timeout=5) as r:
            return int(r.status)
    except urllib.error.HTTPError as exc:
        return int(exc.code)


@pytest.mark.slow
def test_start_command_serves_without_pip_or_registry(tmp_path: Path) -> None:
    """The CMD, with the dataset in a temp folder, a free port and loopback: on a PATH with
    only ``glassrecon`` (no pip, no apt) and pip's index off, it makes the dataset, prints the
    links and serves (401 without a token, 200 with); a second start reuses the dataset."""
    exe = Path(sys.executable).parent / "glassrecon"
    if not exe.exists():
        pytest.skip(f"no glassrecon console script next to {sys.executable}")
    bin_ = tmp_path / "bin"
    bin_.mkdir()
    (bin_ / "glassrecon").symlink_to(exe)
    port = _free_port()
    data = tmp_path / "data"
    data.mkdir()  # as in the image: /data exists, empty
    argv = [{"/data": str(data), "0.0.0.0": "127.0.0.1", "8000": str(port)}.get(a, a) for a in _cmd()]
    assert str(data) in argv and str(port) in argv
    env = {"PATH": str(bin_), "HOME": str(tmp_path), "PYTHONPATH": str(ROOT), "PIP_NO_INDEX": "1",
           "PIP_CONFIG_FILE": os.devnull, "http_proxy": "http://127.0.0.1:9", "https_proxy":
           "http://127.0.0.1:9", "HTTP_PROXY": "http://127.0.0.1:9", "HTTPS_PROXY": "http://127.0.0.1:9",
           "GLASSRECON_INDEX_MASKS_AT_STARTUP": "false"}
    log = tmp_path / "demo.log"
    with log.open("w") as fh:
        proc = subprocess.Popen([*argv, "--count", "3"], env=env, stdout=fh, stderr=subprocess.STDOUT,
                                cwd=tmp_path, start_new_session=True)
    try:
        base = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            assert proc.poll() is None, log.read_text()[-3000:]
            if "glassrecon serve:" in log.read_text():
                try:
                    if _status(f"{base}/api/samples") == 401:
                        break
                except OSError:
                    pass
            time.sleep(0.3)
        else:
            raise AssertionError(f"no server within 120 s:\n{log.read_text()[-3000:]}")
        text = log.read_text()
        tokens = dict(re.findall(r"^  (annotator|reviewer|admin): \S+/login\?token=(\S+)", text, re.M))
        assert set(tokens) == {"annotator", "reviewer", "admin"}, text[-3000:]
        assert _status(f"{base}/api/samples", tokens["annotator"]) == 200
        assert _status(f"{base}/api/samples", "grt_not-a-token") == 401
        # the image's HEALTHCHECK command, as it is, against this server
        probe = _healthcheck()[1]
        code = probe[2].replace("127.0.0.1:8000/", f"127.0.0.1:{port}/")
        healthy = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                 timeout=30, env={"PATH": str(bin_)})
        assert healthy.returncode == 0, healthy.stderr
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)
    assert "GlassRecon demo (new dataset" in log.read_text() and "  dataset:    3 samples:" in log.read_text()
    again = subprocess.run([*argv, "--no-serve"], env=env, capture_output=True, text=True,
                           timeout=120, check=False, cwd=tmp_path)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "existing dataset" in again.stdout and "sign in with one of these links" in again.stdout
    # the same links as the first start: the demo keeps its users and tokens
    links = r"^  (annotator|reviewer|admin): \S+/login\?token=(\S+)"
    assert dict(re.findall(links, again.stdout, re.M)) == tokens
