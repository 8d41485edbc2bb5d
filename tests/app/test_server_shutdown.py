"""Nothing outlives the server (issue 23, item 9): a real ``glassrecon serve`` on 127.0.0.1,
a benchmark job started through the API (spawned worker processes and multiprocessing's
resource tracker), cancelled, then SIGTERM: the server exits and every process it started
is gone within a few seconds."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset
from tests.app.test_executor import cli_env, wait_for

psutil = pytest.importorskip("psutil")

STATUSES = ["unlabeled", "in_progress", "labeled", "accepted", "rejected"]


def _api(base: str, token: str, method: str, path: str, body: Any = None) -> tuple[int, Any]:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(f"{base}{path}", data=data, method=method,
                                 headers={"Authorization": f"Bearer {token}",
                                          "Content-Type": "application/json"})
    opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))
    try:
        with opener.open(req, timeout=10) as r:
            return r.status, json.loads(r.read() or b"null")
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read() or b"null")


def _descendants(pid: int) -> list[Any]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _alive(procs: list[Any]) -> list[str]:
    out = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                out.append(f"{p.pid} (ppid {p.ppid()}): {' '.join(p.cmdline())[:120]}")
        except psutil.NoSuchProcess:
            continue
    return out


def _serve_with_a_job(tmp_path: Path) -> tuple[subprocess.Popen[str], str, str, dict[int, Any], Path]:
    """A real server with a benchmark job whose spawned workers are running: (server,
    base URL, admin token, every descendant seen so far by pid, the server's log)."""
    root = tmp_path / "data"
    write_synthetic_dataset(root, count=16, seed=0, config=SceneConfig(width=160, height=120))
    env = {**cli_env(), "GLASSRECON_NO_PROGRESS": "1", "GLASSRECON_INDEX_MASKS_AT_STARTUP": "false"}
    add = subprocess.run([sys.executable, "-m", "app", "users", "add", "root", "--role", "admin",
                          "--dataset", str(root)], env=env, capture_output=True, text=True, timeout=120)
    assert add.returncode == 0, add.stderr
    token = add.stdout.strip().splitlines()[-1]
    log = tmp_path / "serve.log"
    with log.open("w") as fh:
        server = subprocess.Popen([sys.executable, "-m", "app", "serve", str(root), "--host", "127.0.0.1",
                                   "--port", "0"], env=env, stdout=fh, stderr=subprocess.STDOUT, text=True)
    seen: dict[int, Any] = {}
    try:
        url = wait_for(lambda: re.search(r"http://127\.0\.0\.1:\d+", log.read_text())
                       or server.poll() is not None, 120, "the server's address")
        assert server.poll() is None, log.read_text()[-3000:]
        base = url.group(0)
        wait_for(lambda: _api(base, token, "GET", "/api/me")[0] == 200, 60, "the server")
        code, body = _api(base, token, "POST", "/api/benchmark/synthetic-depth",
                          {"statuses": STATUSES, "methods": ["global", "robust"]})
        assert code == 202, body
        wait_for(lambda: _workers(server.pid, seen), 60, "the benchmark's worker processes")
    except BaseException:
        _cleanup(server, seen)
        raise
    return server, base, token, seen, log


def _workers(pid: int, seen: dict[int, Any]) -> list[Any]:
    kids = _descendants(pid)
    seen.update({p.pid: p for p in kids})
    return [p for p in kids if "spawn_main" in " ".join(p.cmdline())]


def _cleanup(server: subprocess.Popen[str], seen: dict[int, Any]) -> None:
    for p in [*seen.values()]:
        try:
            p.kill()
        except psutil.NoSuchProcess:
            pass
    if server.poll() is None:
        server.kill()
        server.wait(10)


def _none_left(seen: dict[int, Any], since: float, within_s: float = 5) -> None:
    deadline = time.monotonic() + within_s
    while _alive(list(seen.values())) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = _alive(list(seen.values()))
    assert not left, f"alive {time.monotonic() - since:.1f} s after the server ended:\n" + "\n".join(left)


@pytest.mark.slow
def test_sigterm_after_a_cancelled_benchmark_leaves_no_process(tmp_path: Path) -> None:
    server, base, token, seen, log = _serve_with_a_job(tmp_path)
    try:
        code, body = _api(base, token, "POST", "/api/benchmark/synthetic-depth/cancel")
        assert code in (200, 409), body  # 409: it finished just before
        _workers(server.pid, seen)
        t0 = time.monotonic()
        server.send_signal(signal.SIGTERM)
        try:
            server.wait(timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail(f"the server did not exit within 60 s of SIGTERM:\n{log.read_text()[-3000:]}")
        exit_s = time.monotonic() - t0
        _none_left(seen, t0)
        assert exit_s < 30, exit_s
    finally:
        _cleanup(server, seen)


@pytest.mark.slow
def test_a_killed_server_leaves_no_worker(tmp_path: Path) -> None:
    """SIGKILL (the OOM killer, ``docker kill``): the server cannot clean up, so its worker
    processes notice by themselves that it is gone, and the resource tracker follows."""
    server, _base, _token, seen, _log = _serve_with_a_job(tmp_path)
    try:
        assert any("resource_tracker" in " ".join(p.cmdline()) for p in seen.values()), seen
        t0 = time.monotonic()
        server.kill()
        server.wait(10)
        _none_left(seen, t0)
    finally:
        _cleanup(server, seen)
