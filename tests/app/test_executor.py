"""The executor layer (app/executor/): flags, ordering, errors, retries, the
shared-storage probe, and the commands on a real LocalCluster of 2 worker processes:
identical outputs to the local run, a worker killed mid-run, Ctrl-C.

The scheduler + worker processes (``dask scheduler``, ``dask worker``) are in
test_executor_cluster.py; both use the helpers here."""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from app import executor as ex
from app.cli import main
from tests import onnx_models as om

pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[2]
PRIOR = "synthetic-depth"
#: A heavy prior model (about 0.1-0.2 s per frame on one core), for runs long enough to
#: kill a worker or press Ctrl-C in the middle.
HEAVY = {"size": 252, "layers": 6, "channels": 48}
N_HEAVY = 16


# ----------------------------------------------------------------------------- helpers


def write_images(root: Path, n: int, *, h: int = 48, w: int = 64) -> list[str]:
    """``n`` deterministic random RGB images under ``root/images``; their stems."""
    rng = np.random.default_rng(7)
    (root / "images").mkdir(parents=True, exist_ok=True)
    stems = [f"img_{i:03d}" for i in range(n)]
    for s in stems:
        cv2.imwrite(str(root / "images" / f"{s}.png"), rng.integers(0, 256, (h, w, 3), np.uint8))
    return stems


def tree_bytes(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (relative path -> bytes)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def eval_report(path: Path) -> dict[str, Any]:
    """An eval --json report without the per-sample timings (the only run-dependent values)."""
    rep = json.loads(path.read_text())
    for s in rep["samples"]:
        for v in s.values():
            if isinstance(v, dict):
                v.pop("seconds", None)
    return rep


def eval_csv(path: Path) -> list[dict[str, str]]:
    rows = list(csv.DictReader(io.StringIO(path.read_text())))
    for r in rows:
        r.pop("seconds")
    return rows


def cli_env(**extra: str) -> dict[str, str]:
    """The environment of a ``python -m app`` subprocess running this tree."""
    env = {k: v for k, v in os.environ.items() if k != ex.ENV_SCHEDULER}
    env.update(PYTHONPATH=str(ROOT), GLASSRECON_DASK_TIMEOUT="30", **extra)
    return env


def start_cli(args: list[str], **env: str) -> subprocess.Popen[str]:
    """The CLI in a child process, with Ctrl-C (SIGINT) at its default whatever this process
    inherited: a suite started as a background job of a non-interactive shell (``cmd &``) runs
    with SIGINT ignored, and an ignored signal stays ignored across exec, so the child would
    never see the test's Ctrl-C. A handler (unlike SIG_IGN) is reset to the default on exec."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen([sys.executable, "-m", "app", *args], env=cli_env(**env), text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def wait_for(check: Callable[[], Any], timeout: float, what: str) -> Any:
    deadline = time.monotonic() + timeout
    while True:
        got = check()
        if got:
            return got
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def spawned_workers(pid: int) -> list[Any]:
    """The worker processes (multiprocessing spawn children) under process ``pid``."""
    import psutil

    out = []
    for child in psutil.Process(pid).children(recursive=True):
        try:
            cmd = " ".join(child.cmdline())
        except psutil.Error:
            continue
        if "spawn_main" in cmd and "resource_tracker" not in cmd:
            out.append(child)
    return out


def npy_count(folder: Path) -> int:
    return sum(1 for p in folder.glob("*.npy")) if folder.is_dir() else 0


def assert_only_complete_priors(folder: Path, reference: dict[str, bytes]) -> int:
    """Every visible file in ``folder`` is byte for byte the reference's (no partial file
    under a final name); returns how many .npy there are."""
    n = 0
    for p in folder.iterdir():
        if p.name.startswith("."):  # an atomic write's temporary file, never a final name
            assert p.name.endswith(".tmp"), p
            continue
        assert p.read_bytes() == reference[p.name], p.name
        n += p.suffix == ".npy"
    return n


@pytest.fixture(scope="session")
def heavy_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return om.dav2_heavy(tmp_path_factory.mktemp("heavy") / "heavy.onnx", HEAVY["size"],
                         layers=HEAVY["layers"], channels=HEAVY["channels"])


@pytest.fixture(scope="session")
def heavy_reference(tmp_path_factory: pytest.TempPathFactory,
                    heavy_model: Path) -> tuple[Path, dict[str, bytes]]:
    """A 16-image dataset and the local run's prior files of the heavy model."""
    root = tmp_path_factory.mktemp("heavy-data") / "data"
    write_images(root, N_HEAVY)
    ref = root.parent / "ref"
    shutil.copytree(root, ref)
    assert main(["prior", str(ref), "--model", str(heavy_model), "--preset", "dav2", "--name", "h",
                 "--threads", "1"]) == 0
    return root, tree_bytes(ref / "priors" / "h")


# ----------------------------------------------------------------------------- task functions
# (module level: the worker processes import them by name)


def square(x: int) -> int:
    time.sleep(0.02 * ((x * 7) % 3))  # out-of-order completion
    if x == 3:
        raise ValueError("three is refused\nsecond line")
    return x * x


def fails_first_time(marker: str | int) -> Any:
    """Raises on the first call for ``marker`` (a file path), succeeds on a retry; an int
    goes to :func:`square`; "env": the worker's malloc settings."""
    if isinstance(marker, int):
        return square(marker)
    if marker == "env":
        return {k: os.environ.get(k) for k in ex.MALLOC_ENV}
    p = Path(marker)
    if not p.exists():
        p.write_text("tried")
        raise OSError("transient failure")
    return p.name


def blas_threads(_: int) -> tuple[str | None, ...]:
    return tuple(os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                             "MALLOC_TRIM_THRESHOLD_"))


# ----------------------------------------------------------------------------- options


def test_options_from_flags_and_env(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    parser = __import__("argparse").ArgumentParser()
    ex.add_executor_arguments(parser)
    monkeypatch.delenv(ex.ENV_SCHEDULER, raising=False)
    o = ex.executor_options(parser.parse_args([]), shared=["rel"])
    assert (o.kind, o.workers, o.scheduler, o.in_process) == ("local", 1, None, True)
    assert o.shared == (Path("rel").absolute(),)
    o = ex.executor_options(parser.parse_args(["--workers", "3"]))
    assert (o.kind, o.workers, o.in_process) == ("local", 3, False)
    o = ex.executor_options(parser.parse_args(["--scheduler", "tcp://h:1"]))
    assert (o.kind, o.scheduler) == ("dask", "tcp://h:1")
    o = ex.executor_options(parser.parse_args(["--executor", "dask", "--workers", "2"]))
    assert (o.kind, o.scheduler, o.workers) == ("dask", None, 2)  # a LocalCluster of 2
    monkeypatch.setenv(ex.ENV_SCHEDULER, "tcp://env:8786")
    monkeypatch.setenv(ex.ENV_TIMEOUT, "3.5")
    o = ex.executor_options(parser.parse_args([]))  # the env var alone selects Dask
    assert (o.kind, o.scheduler, o.connect_timeout_s) == ("dask", "tcp://env:8786", 3.5)
    o = ex.executor_options(parser.parse_args(["--executor", "local"]))  # explicit wins
    assert (o.kind, o.scheduler) == ("local", None)
    for argv, match in ((["--executor", "local", "--scheduler", "tcp://h:1"], "--executor dask"),
                        (["--workers", "0"], "--workers must be at least 1")):
        with pytest.raises(ex.ExecutorError, match=match):
            ex.executor_options(parser.parse_args(argv))
    monkeypatch.setenv(ex.ENV_TIMEOUT, "soon")
    with pytest.raises(ex.ExecutorError, match=ex.ENV_TIMEOUT):
        ex.executor_options(parser.parse_args([]))


def test_without_dask_the_error_names_the_extra(dataset_dir: Path, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    real = ex.importlib.util.find_spec
    monkeypatch.setattr(ex.importlib.util, "find_spec",
                        lambda name, *a: None if name == "distributed" else real(name, *a))
    assert main(["eval", str(dataset_dir), "--prior", PRIOR, "--executor", "dask"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "glassrecon eval: error: --executor dask needs Dask: pip install 'glassrecon[dask]'"


def test_worker_cached_makes_once_per_key() -> None:
    made: list[int] = []

    def make(i: int) -> Callable[[], object]:
        return lambda: made.append(i) or object()

    a = ex.worker_cached(("t", 1), make(1))
    assert ex.worker_cached(("t", 1), make(2)) is a and made == [1]
    assert ex.worker_cached(("t", 2), make(3)) is not a and made == [1, 3]


# ----------------------------------------------------------------------------- run_tasks


@pytest.mark.parametrize("workers", [1, pytest.param(2, marks=pytest.mark.slow)])  # 2: processes
def test_local_results_in_order_and_errors_reported(workers: int) -> None:
    opts = ex.ExecutorOptions(workers=workers)
    got = list(ex.run_tasks(square, range(6), desc="t", options=opts))
    assert [item for item, _ in got] == list(range(6))
    assert [r for _, r in got if not isinstance(r, ex.TaskError)] == [0, 1, 4, 16, 25]
    assert got[3][1] == ex.TaskError("ValueError", "three is refused")
    assert str(got[3][1]) == "ValueError: three is refused"
    assert list(ex.run_tasks(square, [], desc="t", options=opts)) == []


@pytest.mark.slow  # starts worker processes
def test_local_processes_get_blas_threads_and_malloc_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")  # the user's choice wins
    opts = ex.ExecutorOptions(workers=2)
    want = str(max(1, (os.cpu_count() or 1) // 2))
    assert opts.threads_per_worker() == int(want)
    got = {r for _, r in ex.run_tasks(blas_threads, range(4), desc="t", options=opts)}
    assert got == {(want, "3", ex.MALLOC_ENV["MALLOC_TRIM_THRESHOLD_"])}
    assert "OMP_NUM_THREADS" not in os.environ  # this process is left as it was
    assert "MALLOC_TRIM_THRESHOLD_" not in os.environ
    assert ex.ExecutorOptions().threads_per_worker() is None
    assert ex.ExecutorOptions(kind="dask", scheduler="tcp://h:1").threads_per_worker() is None


@pytest.mark.slow
def test_local_cluster_retries_orders_and_shows_the_dashboard(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
) -> None:
    for k in ex.MALLOC_ENV:
        monkeypatch.delenv(k, raising=False)
    opts = ex.ExecutorOptions(kind="dask", workers=2, shared=(tmp_path,), writes=(tmp_path,),
                              connect_timeout_s=30)
    markers: list[str | int] = [str(tmp_path / f"m{i}") for i in range(4)]
    got = list(ex.run_tasks(fails_first_time, [*markers, 3, 4, "env"], desc="retry test",
                            options=opts))
    # each marker failed once and was retried; 3 failed every time; all in order
    assert got[:4] == [(m, Path(str(m)).name) for m in markers]
    assert got[4:6] == [(3, ex.TaskError("ValueError", "three is refused")), (4, 16)]
    assert got[6] == ("env", ex.MALLOC_ENV)  # over Dask's own MALLOC_TRIM_THRESHOLD_
    err = capsys.readouterr().err
    assert "retry test: Dask, 2 worker(s) at a LocalCluster of 2 processes" in err
    assert "retry test: Dask dashboard at http://127.0.0.1:" in err
    assert not list(tmp_path.glob(".glassrecon-probe-*"))  # the probe files are removed


class _FakeClient:
    """Stands in for a Client whose second worker mounts another folder at the same path."""

    def __init__(self, elsewhere: Path) -> None:
        self.elsewhere = elsewhere

    def run(self, fn: Callable[..., Any], folders: list[Any], on_error: str) -> dict[str, Any]:
        other = [(str(self.elsewhere), *f[1:]) for f in folders]
        return {"tcp://10.0.0.1:1": fn(folders), "tcp://10.0.0.2:1": fn(other),
                "tcp://10.0.0.3:1": ImportError("No module named 'app'")}


def test_probe_names_the_worker_that_cannot_see_the_dataset(tmp_path: Path) -> None:
    data, empty = tmp_path / "data", tmp_path / "empty"
    data.mkdir()
    empty.mkdir()
    with pytest.raises(ex.ExecutorError) as e, ex._shared_storage(_FakeClient(empty), [data], []):
        pass
    msg = str(e.value)
    assert msg.startswith("worker tcp://10.0.0.2:1: cannot read ")
    assert "(and 1 more)" in msg and "storage every worker sees" in msg and "\n" not in msg
    assert not list(data.iterdir())  # the probe file is gone
    with pytest.raises(ex.ExecutorError, match="cannot run glassrecon's code"), \
            ex._shared_storage(_FakeClient(data), [data], []):
        pass


# ----------------------------------------------------------------------------- the commands


@pytest.mark.slow
def test_commands_on_a_local_cluster_match_the_local_run(
    dataset_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    dask = ["--executor", "dask", "--workers", "2"]
    # eval: the same report (JSON numbers, sample order) and CSV rows
    runs = {}
    for tag, extra in (("local", []), ("pool", ["--workers", "2"]), ("dask", dask)):
        js, cs = tmp_path / f"{tag}.json", tmp_path / f"{tag}.csv"
        assert main(["eval", str(dataset_dir), "--prior", PRIOR, "--json", str(js), "--csv", str(cs),
                     *extra]) == 0
        cap = capsys.readouterr()
        assert ("eval: Dask, 2 worker(s) at a LocalCluster" in cap.err) == (tag == "dask")
        runs[tag] = (eval_report(js), eval_csv(cs), cap.out)
    assert runs["dask"] == runs["local"] and runs["pool"] == runs["local"]

    # prior (tiny ONNX model): the same files, byte for byte
    model = om.dav2_fixed(tmp_path / "tiny.onnx")
    trees = []
    for tag, extra in (("local", []), ("dask", dask)):
        root = tmp_path / f"prior-{tag}"
        write_images(root, 5)
        assert main(["prior", str(root), "--model", str(model), "--preset", "dav2", "--name", "t",
                     "--threads", "1", *extra]) == 0
        assert "5 computed, 0 already present, 0 failed" in capsys.readouterr().out
        trees.append(tree_bytes(root / "priors" / "t"))
    assert trees[0] == trees[1] and len(trees[0]) == 6

    # groundtruth and correct: the same files and reports
    for cmd, extra_args in (("groundtruth", []), ("correct", ["--prior", PRIOR])):
        outs = []
        for tag, extra in (("local", []), ("dask", dask)):
            out = tmp_path / f"{cmd}-{tag}"
            assert main([cmd, str(dataset_dir), *extra_args, "--out", str(out), *extra]) == 0
            outs.append(tree_bytes(out))
        assert outs[0] == outs[1] and len(outs[0]) >= 3, cmd


def prior_survives_a_killed_worker(heavy_reference: tuple[Path, dict[str, bytes]], heavy_model: Path,
                                   tmp_path: Path, executor_args: list[str],
                                   victim: Callable[[subprocess.Popen[str]], int], *,
                                   wait_s: float = 60) -> None:
    """Run ``glassrecon prior`` (the heavy model, ``executor_args``) on a copy of the heavy
    dataset, SIGKILL the worker ``victim(proc)`` names once two priors exist, and check that
    the run still completes with every prior, byte for byte, and no partial file."""
    root = tmp_path / "data"
    shutil.copytree(heavy_reference[0], root)
    out = root / "priors" / "h"
    proc = start_cli(["prior", str(root), "--model", str(heavy_model), "--preset", "dav2",
                      "--name", "h", "--threads", "1", *executor_args])
    try:
        pid = victim(proc)
        wait_for(lambda: npy_count(out) >= 2, wait_s, "the first priors")
        os.kill(pid, signal.SIGKILL)
        killed_at = npy_count(out)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert killed_at < N_HEAVY, "the run ended before the kill: make the model heavier"
    assert proc.returncode == 0, stderr
    assert f"{N_HEAVY} computed, 0 already present, 0 failed" in stdout
    assert assert_only_complete_priors(out, heavy_reference[1]) == N_HEAVY


@pytest.mark.slow
def test_a_worker_killed_mid_run_on_a_local_cluster(
    heavy_reference: tuple[Path, dict[str, bytes]], heavy_model: Path, tmp_path: Path,
) -> None:
    def first_worker(proc: subprocess.Popen[str]) -> int:
        workers = wait_for(lambda: len(spawned_workers(proc.pid)) == 2 and spawned_workers(proc.pid),
                           60, "2 worker processes")
        return int(workers[0].pid)

    prior_survives_a_killed_worker(heavy_reference, heavy_model, tmp_path,
                                   ["--executor", "dask", "--workers", "2"], first_worker)


@pytest.mark.slow
def test_ctrl_c_cancels_and_leaves_only_complete_files(
    heavy_reference: tuple[Path, dict[str, bytes]], heavy_model: Path, tmp_path: Path,
) -> None:
    root = tmp_path / "data"
    shutil.copytree(heavy_reference[0], root)
    out = root / "priors" / "h"
    args = ["prior", str(root), "--model", str(heavy_model), "--preset", "dav2", "--name", "h",
            "--threads", "1", "--executor", "dask", "--workers", "2"]
    proc = start_cli(args)
    try:
        wait_for(lambda: npy_count(out) >= 2, 60, "the first priors")
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, stderr
    assert stderr.strip().endswith("glassrecon prior: interrupted")
    done = assert_only_complete_priors(out, heavy_reference[1])
    assert 2 <= done < N_HEAVY
    # resuming computes only what is missing
    again = subprocess.run([sys.executable, "-m", "app", *args], env=cli_env(), text=True,
                           capture_output=True, timeout=120)
    assert again.returncode == 0, again.stderr
    assert f"{N_HEAVY - done} computed, {done} already present, 0 failed" in again.stdout
    assert assert_only_complete_priors(out, heavy_reference[1]) == N_HEAVY
