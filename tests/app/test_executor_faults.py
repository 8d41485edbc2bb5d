"""A ``--scheduler`` that is not a Dask scheduler, or one that dies mid-run, is one line and
exit 2, promptly (issue 23, item 8): a plain TCP listener that accepts and says nothing, an
HTTP server, malformed addresses (no ``Client.__del__`` traceback, no 20 s wait), and a real
``dask scheduler`` killed while its worker runs the tasks. Real processes and sockets on
127.0.0.1; every case bounded in time (a hang fails the test instead of stalling it)."""

from __future__ import annotations

import http.server
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from app import executor as ex
from tests import onnx_models as om
from tests.app.test_executor import (
    HEAVY,
    PRIOR,
    cli_env,
    npy_count,
    wait_for,
    write_images,
)

pytest.importorskip("distributed")

TIMEOUT_S = 2  # GLASSRECON_DASK_TIMEOUT of every run here
PROMPT_S = 25  # the whole command: interpreter start and imports (seconds on a busy machine) + timeout


def _run(args: list[str]) -> tuple[int, str, float]:
    """``python -m app ARGS`` with the short Dask timeout; (exit code, stderr, seconds).
    A run that hangs is killed after 90 s and fails the test."""
    t0 = time.monotonic()
    try:
        p = subprocess.run([sys.executable, "-m", "app", *args], capture_output=True, text=True,
                           env={**cli_env(), ex.ENV_TIMEOUT: str(TIMEOUT_S)}, timeout=90)
    except subprocess.TimeoutExpired:
        pytest.fail(f"glassrecon {' '.join(args)} hung for 90 s")
    return p.returncode, p.stderr, time.monotonic() - t0


def _one_error_line(err: str, command: str = "eval") -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err[-3000:]
    assert lines[0].startswith(f"glassrecon {command}: error: "), lines[0]
    assert "Traceback" not in err and "Exception ignored" not in err
    return lines[0]


@pytest.fixture
def silent_listener() -> Iterator[str]:
    """A TCP port on 127.0.0.1 that accepts connections and never says anything."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(16)
    srv.settimeout(0.2)
    held: list[socket.socket] = []
    stop = threading.Event()

    def accept() -> None:
        while not stop.is_set():
            try:
                held.append(srv.accept()[0])
            except OSError:
                continue

    t = threading.Thread(target=accept, daemon=True)
    t.start()
    try:
        yield f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    finally:
        stop.set()
        t.join(5)
        for c in held:
            c.close()
        srv.close()


@pytest.fixture
def http_server() -> Iterator[str]:
    """A plain HTTP server on 127.0.0.1 (it answers garbage with 400 and waits otherwise)."""
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    t = threading.Thread(target=httpd.serve_forever, daemon=True)
    t.start()
    try:
        yield f"tcp://127.0.0.1:{httpd.server_address[1]}"
    finally:
        httpd.shutdown()
        httpd.server_close()


@pytest.mark.parametrize("peer", ["silent_listener", "http_server"])
def test_a_port_that_is_not_a_scheduler_is_one_line_within_the_timeout(
        peer: str, request: pytest.FixtureRequest, dataset_dir: Path) -> None:
    address = request.getfixturevalue(peer)
    rc, err, took = _run(["eval", str(dataset_dir), "--prior", PRIOR, "--scheduler", address])
    line = _one_error_line(err)
    assert rc == 2 and took < PROMPT_S, (rc, took, err)
    assert f"cannot reach the Dask scheduler at {address} within {TIMEOUT_S} s" in line


@pytest.mark.parametrize("address, says", [
    ("http://127.0.0.1:1", "unknown address scheme 'http'"),
    ("tcp://[::1", "invalid address '[::1'"),
])
def test_a_malformed_address_is_one_line_at_once(address: str, says: str, dataset_dir: Path) -> None:
    rc, err, took = _run(["eval", str(dataset_dir), "--prior", PRIOR, "--scheduler", address])
    line = _one_error_line(err)
    assert rc == 2 and took < PROMPT_S, (rc, took, err)
    assert line.startswith(f"glassrecon eval: error: not a Dask scheduler address: {address} ")
    assert says in line


def test_a_worker_address_is_not_a_scheduler(tmp_path: Path) -> None:
    """In process: the probe asks the peer who it is."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, processes=False, protocol="tcp", host="127.0.0.1",
                      dashboard_address=":0") as lc:
        worker = next(iter(lc.scheduler.workers))
        with pytest.raises(ex.ExecutorError, match=r"is a Dask Worker, not a Dask scheduler"):
            ex.check_scheduler(worker, timeout_s=TIMEOUT_S)
        assert ex.check_scheduler(lc.scheduler_address, timeout_s=10) == 1


def _start(argv: list[str], log: Path, cwd: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(argv, env=cli_env(), cwd=cwd, stdout=subprocess.DEVNULL,
                            stderr=log.open("wb"), start_new_session=True)


@pytest.mark.slow  # a real scheduler and worker, killed
def test_a_scheduler_killed_mid_run_is_one_line_and_exit_2(tmp_path: Path) -> None:
    """``prior`` of a model slow enough to kill the scheduler in the middle (SIGKILL, as
    a lost head node): the command stops with one line, no CancelledError tracebacks."""
    model = om.dav2_heavy(tmp_path / "heavy.onnx", HEAVY["size"], layers=HEAVY["layers"],
                          channels=HEAVY["channels"])
    root = tmp_path / "data"
    write_images(root, 40)
    sf = tmp_path / "scheduler.json"
    sched = _start([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
                    "--no-dashboard", "--scheduler-file", str(sf)], tmp_path / "scheduler.log", tmp_path)
    procs = [sched]
    try:
        wait_for(lambda: sf.exists() and sf.stat().st_size > 0 or sched.poll() is not None, 60,
                 "the scheduler")
        address = json.loads(sf.read_text())["address"]
        (tmp_path / "w").mkdir()
        procs.append(_start([sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
                             "--nworkers", "1", "--no-dashboard"], tmp_path / "worker.log", tmp_path / "w"))
        cli = subprocess.Popen([sys.executable, "-m", "app", "prior", str(root), "--model", str(model),
                                "--preset", "dav2", "--name", "h", "--threads", "1", "--scheduler", address],
                               env=cli_env(), stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
        procs.append(cli)  # type: ignore[arg-type]
        wait_for(lambda: npy_count(root / "priors" / "h") >= 1 or cli.poll() is not None, 120,
                 "a first prior")
        assert cli.poll() is None, cli.communicate()
        os.kill(sched.pid, signal.SIGKILL)
        killed = time.monotonic()
        try:
            _out, err = cli.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail("the command hung after its scheduler died")
        took = time.monotonic() - killed
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(10)
    assert npy_count(root / "priors" / "h") < 40, "the run ended before the kill"
    assert cli.returncode == 2, err[-3000:]
    assert "CancelledError" not in err and "Traceback" not in err, err[-3000:]
    errors = [ln for ln in err.splitlines() if ": error: " in ln]
    assert len(errors) == 1 and errors[0].startswith("glassrecon prior: error: "), err[-3000:]
    others = [ln for ln in err.splitlines() if ln.strip() and ln not in errors]
    assert all(ln.startswith("prior h: ") for ln in others), err[-3000:]  # the run's own info lines
    assert took < 20, (took, err[-3000:])
