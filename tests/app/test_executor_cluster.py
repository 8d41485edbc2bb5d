"""The executor on a cluster of separate processes on 127.0.0.1, as on a real cluster:
``dask scheduler`` plus two ``dask worker`` processes (each in another working folder).
Identical outputs to the local run, a worker killed mid-run, the benchmark page's jobs,
an unreachable scheduler, and a worker that cannot see the dataset."""

from __future__ import annotations

import json
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from app import executor as ex
from app.cli import main
from tests import onnx_models as om
from tests.app.test_executor import (
    PRIOR,
    cli_env,
    eval_csv,
    eval_report,
    heavy_model,  # noqa: F401 - fixtures
    heavy_reference,  # noqa: F401
    prior_survives_a_killed_worker,
    spawned_workers,
    tree_bytes,
    wait_for,
    write_images,
)

distributed = pytest.importorskip("distributed")


@dataclass
class Cluster:
    address: str
    scheduler: subprocess.Popen[bytes]
    workers: list[subprocess.Popen[bytes]]
    folder: Path


def _start_scheduler(folder: Path) -> tuple[str, subprocess.Popen[bytes]]:
    sf = folder / "scheduler.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
         "--no-dashboard", "--scheduler-file", str(sf)],
        env=cli_env(), cwd=folder, stdout=subprocess.DEVNULL, stderr=(folder / "scheduler.log").open("wb"))
    wait_for(lambda: sf.exists() and sf.stat().st_size > 0 or proc.poll() is not None, 60, "the scheduler")
    assert proc.poll() is None, (folder / "scheduler.log").read_text()
    time.sleep(0.1)  # the file is written in one go, but be safe
    return str(json.loads(sf.read_text())["address"]), proc


def _worker_argv(address: str, folder: Path) -> list[str]:
    return [sys.executable, "-m", "dask", "worker", address, "--nthreads", "1", "--nworkers", "1",
            "--no-dashboard", "--host", "127.0.0.1", "--local-directory", str(folder)]


def _start_worker(address: str, folder: Path, name: str) -> subprocess.Popen[bytes]:
    d = folder / name
    d.mkdir()
    return subprocess.Popen(_worker_argv(address, d), env=cli_env(), cwd=d,
                            stdout=subprocess.DEVNULL, stderr=(d / "worker.log").open("wb"))


def _wait_workers(address: str, n: int, timeout: float = 60) -> None:
    with distributed.Client(address, timeout=30, set_as_default=False) as c:
        c.wait_for_workers(n, timeout=timeout)


def _stop(*procs: subprocess.Popen[bytes]) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=5)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    folder = tmp_path_factory.mktemp("dask-cluster")
    address, sched = _start_scheduler(folder)
    workers = [_start_worker(address, folder, f"w{i}") for i in range(2)]
    try:
        _wait_workers(address, 2)
        yield Cluster(address, sched, workers, folder)
    finally:
        _stop(*workers, sched)


def read_after_gate(item: tuple[str, str]) -> str:
    """A task (module level: the workers import it): mark that a task started, wait for
    the gate file, note which worker runs it, then read the item's file from the dataset."""
    from distributed import get_worker

    gate, path = (Path(p) for p in item)
    gate.with_name("started").touch()
    deadline = time.monotonic() + 60
    while not gate.exists():
        assert time.monotonic() < deadline, "the test never opened the gate"
        time.sleep(0.05)
    with gate.with_name("attempts").open("a") as f:  # which worker ran it (one line, appended)
        f.write(f"{get_worker().address}\n")
    return path.read_text()


def _unshare(folder: Path) -> str:
    """unshare(1), when this machine lets a process mount (on ``folder``, for the try) in
    a private namespace; else the test skips."""
    unshare = shutil.which("unshare")
    if unshare is None or subprocess.run(
            [unshare, "-m", "--propagation", "private", "mount", "-t", "tmpfs", "none", str(folder)],
            capture_output=True).returncode != 0:
        pytest.skip("needs unshare and mount (a private mount namespace)")
    return unshare


def _start_blind_worker(address: str, folder: Path, hidden: Path, unshare: str
                        ) -> tuple[subprocess.Popen[bytes], Path]:
    """A worker on "another machine": ``hidden`` is an empty mount there. (process, its log)"""
    (folder / "blind").mkdir()
    log = folder / "blind" / "worker.log"
    inner = " ".join(f"'{a}'" for a in _worker_argv(address, folder / "blind"))
    proc = subprocess.Popen(
        [unshare, "-m", "--propagation", "private", "sh", "-c",
         f"mount -t tmpfs none '{hidden}' && exec {inner}"],
        env=cli_env(), stdout=subprocess.DEVNULL, stderr=log.open("wb"))
    return proc, log


@pytest.mark.slow
def test_a_worker_that_joins_later_without_the_dataset_takes_no_task(tmp_path: Path) -> None:
    """The probe is kept for the run: a worker that joins mid-run and cannot see the dataset
    gets none of its tasks (they stay on the worker that sees it), and says so in its log."""
    unshare = _unshare(tmp_path)
    data = tmp_path / "data"
    data.mkdir()
    items = []
    for i in range(6):
        (data / f"{i}.txt").write_text(f"item {i}")
        items.append((str(tmp_path / "gate"), str(data / f"{i}.txt")))
    address, sched = _start_scheduler(tmp_path)
    procs = [_start_worker(address, tmp_path, "good")]
    try:
        _wait_workers(address, 1)
        opts = ex.ExecutorOptions(kind="dask", scheduler=address, shared=(data,), connect_timeout_s=30)
        results: list[Any] = []
        run = threading.Thread(target=lambda: results.extend(
            ex.run_tasks(read_after_gate, items, desc="late join", options=opts)))
        run.start()
        wait_for(lambda: (tmp_path / "started").exists(), 60, "the first task")  # it waits at the gate
        blind, log = _start_blind_worker(address, tmp_path, data, unshare)
        procs.append(blind)
        _wait_workers(address, 2)
        wait_for(lambda: "Registered to" in log.read_text(errors="replace"), 30, "the late worker")
        time.sleep(1.0)  # time for the scheduler to hand the waiting tasks to the idle newcomer
        (tmp_path / "gate").touch()
        run.join(120)
        assert not run.is_alive()
        assert results == [(item, f"item {i}") for i, item in enumerate(items)], results
        ran_on = set((tmp_path / "attempts").read_text().split())
        assert len(ran_on) == 1, f"tasks ran on {sorted(ran_on)}: the late worker took some"
        text = log.read_text(errors="replace")
        assert "glassrecon: this worker takes no task of this run: cannot read " in text, text
        assert not list(data.glob(".glassrecon-probe-*"))  # removed at the end of the run
    finally:
        _stop(*procs, sched)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.slow
def test_eval_prior_groundtruth_correct_match_the_local_run(
    cluster: Cluster, dataset_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    on_cluster = ["--scheduler", cluster.address]
    runs = []
    for extra in ([], on_cluster):
        js, cs = tmp_path / "e.json", tmp_path / "e.csv"
        assert main(["eval", str(dataset_dir), "--prior", PRIOR, "--methods", "global,robust",
                     "--json", str(js), "--csv", str(cs), *extra]) == 0
        cap = capsys.readouterr()
        runs.append((eval_report(js), eval_csv(cs), cap.out))
    assert f"eval: Dask, 2 worker(s) at {cluster.address}" in cap.err
    assert runs[0] == runs[1]

    model = om.dav2_dynamic(tmp_path / "tiny.onnx")
    trees = []
    for tag in ("local", "cluster"):
        root = tmp_path / f"prior-{tag}"
        write_images(root, 6)
        if tag == "cluster":  # the environment variable alone sends it to the cluster
            monkeypatch.setenv(ex.ENV_SCHEDULER, cluster.address)
        assert main(["prior", str(root), "--model", str(model), "--preset", "dav2", "--name", "t",
                     "--threads", "1", "--input-size", "56"]) == 0
        cap = capsys.readouterr()
        assert "6 computed, 0 already present, 0 failed" in cap.out
        assert ("Dask, 2 worker(s)" in cap.err) == (tag == "cluster")
        trees.append(tree_bytes(root / "priors" / "t"))
    assert trees[0] == trees[1] and len(trees[0]) == 7

    for cmd, args in (("groundtruth", []), ("correct", ["--prior", PRIOR, "--method", "local"])):
        outs = []
        for tag, extra in (("local", ["--executor", "local"]), ("cluster", [])):  # env: cluster
            out = tmp_path / f"{cmd}-{tag}"
            assert main([cmd, str(dataset_dir), *args, "--out", str(out), *extra]) == 0
            outs.append(tree_bytes(out))
        assert outs[0] == outs[1] and len(outs[0]) >= 3, cmd


@pytest.mark.slow
def test_a_worker_killed_mid_run_is_replaced_and_the_run_completes(
    cluster: Cluster, heavy_reference: tuple[Path, dict[str, bytes]], heavy_model: Path,  # noqa: F811
    tmp_path: Path,
) -> None:
    victim = spawned_workers(cluster.workers[0].pid)
    assert len(victim) == 1  # the worker process under its nanny
    prior_survives_a_killed_worker(heavy_reference, heavy_model, tmp_path,
                                   ["--scheduler", cluster.address], lambda _proc: int(victim[0].pid),
                                   wait_s=90)
    _wait_workers(cluster.address, 2)  # the nanny restarted it, for the next tests
    assert spawned_workers(cluster.workers[0].pid)[0].pid != victim[0].pid


@pytest.mark.slow  # the module's real scheduler and workers (the only quick test that started them)
def test_benchmark_jobs_run_on_the_scheduler(cluster: Cluster, dataset_dir: Path) -> None:
    from app import urls
    from app.main import build_services
    from app.routes import route_table
    from app.services.jobs import BenchmarkJobs
    from app.settings import Settings

    urls.use_routes(route_table())  # the result's links, without an app (create_app gives them)
    results = []
    for kind, scheduler in (("thread", None), ("dask", cluster.address)):
        jobs = BenchmarkJobs(dataset_dir, dataset_dir / ".glassrecon" / kind, workers=1,
                             executor=kind, scheduler=scheduler, heartbeat_s=0.05)  # type: ignore[arg-type]
        jobs.start(PRIOR, methods=["global", "local"], statuses=None)  # every sample
        st = jobs.wait(PRIOR, timeout=120)
        assert st.job is not None and st.job.status == "done", st
        res = jobs.result(PRIOR).model_dump(mode="json")
        results.append({k: res[k] for k in ("methods", "counts", "table_markdown")})
    assert results[0] == results[1]
    # the server's settings choose it (serve --scheduler, or GLASSRECON_DASK_SCHEDULER)
    for address, want in ((cluster.address, "dask"), (None, "process")):
        services = build_services(Settings(dataset=dataset_dir, dask_scheduler=address))
        try:
            assert (services.jobs.executor, services.jobs.scheduler) == (want, address)
        finally:
            services.db.dispose()


@pytest.mark.slow
@pytest.mark.parametrize("command", ["eval", "serve"])
def test_an_unreachable_scheduler_is_one_line_within_the_timeout(
    command: str, dataset_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
) -> None:
    address = f"tcp://127.0.0.1:{_free_port()}"
    monkeypatch.setenv(ex.ENV_TIMEOUT, "2")
    argv = {"eval": ["eval", str(dataset_dir), "--prior", PRIOR, "--scheduler", address],
            "serve": ["serve", str(dataset_dir), "--port", "0", "--scheduler", address]}[command]
    t0 = time.monotonic()
    assert main(argv) == 2
    assert time.monotonic() - t0 < 10
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"glassrecon {command}: error: cannot reach the Dask scheduler at "
                          f"{address} within 2 s")


@pytest.mark.slow
def test_a_scheduler_without_workers_and_a_worker_without_the_dataset(
    dataset_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    address, sched = _start_scheduler(tmp_path)
    worker = None
    try:
        monkeypatch.setenv(ex.ENV_TIMEOUT, "2")
        argv = ["eval", str(dataset_dir), "--prior", PRIOR, "--scheduler", address]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err == (f"glassrecon eval: error: no Dask worker joined the scheduler at {address} "
                       f"within 2 s (start some: dask worker {address})")
        # a worker on "another machine": the dataset's folder is an empty mount there
        worker, _log = _start_blind_worker(address, tmp_path, dataset_dir, _unshare(tmp_path))
        _wait_workers(address, 1)
        monkeypatch.setenv(ex.ENV_TIMEOUT, "30")
        assert main(argv) == 2
        info, err = capsys.readouterr().err.strip().splitlines()
        assert info == f"eval: Dask, 1 worker(s) at {address}"
        assert err.startswith("glassrecon eval: error: worker tcp://127.0.0.1:")
        assert f"cannot read {dataset_dir}/.glassrecon-probe-" in err
        assert err.endswith("the dataset must be on storage every worker sees, at the same path "
                            "(docs/scale.md)")
        assert not list(dataset_dir.glob(".glassrecon-probe-*"))
    finally:
        _stop(*([worker] if worker else []), sched)
