"""Throughput of ``glassrecon eval`` and ``glassrecon prior`` per executor: 1 vs 2 workers,
local processes vs Dask (a LocalCluster of that many worker processes), on the same data,
side by side in one process; then where the overhead goes.

- eval: a synthetic dataset (``--samples`` samples, ``--width`` x ``--height``), methods
  global, local, robust.
- prior: the same images through a Depth Anything V2-shaped ONNX model whose compute
  dominates (tests/onnx_models.dav2_heavy: ``--model-size`` input, 6 layers of 3x3
  convolutions of 48 channels), onnxruntime with 1 thread per worker.

Each configuration runs the whole command (as ``glassrecon ...`` would, starting and
stopping its workers) ``--repeats`` times (the prior with --overwrite); medians of the wall
time and of the CPU time of every process involved (this one and its children: workers,
LocalCluster). Speed-ups are against local x1 (in this process, nothing pickled).

On a shared machine the wall time says little: Linux shares the CPU between sessions
(autogroups), not processes, so extra worker processes of one session do not get extra
cores while other sessions are busy. Hence the second table: the CPU each task takes,
measured inside it (the command's own task function, wrapped: its process's CPU while it
runs), and the steady throughput that allows on idle cores, ``workers / task CPU``. The
last table times the engines' parts alone (start, first task, a warm no-op round trip, the
probe, stop).

Run: python benchmarks/bench_executor.py  (about 10 minutes on 2 cores)
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import contextlib
import functools
import io
import logging
import multiprocessing
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from app import executor as ex  # noqa: E402
from app.cli import main  # noqa: E402
from glassrecon_core.io.dataset import list_stems  # noqa: E402
from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset  # noqa: E402
from tests import onnx_models as om  # noqa: E402

CONFIGS = [("local", 1), ("local", 2), ("dask", 1), ("dask", 2)]


def _cpu() -> float:
    """CPU seconds of this process and its finished children (user + system)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _quiet(fn: Callable[[], int]) -> tuple[float, float]:
    """(wall s, CPU s of every process) of ``fn``, its output swallowed; raises if it fails."""
    out, err = io.StringIO(), io.StringIO()
    c0, t0 = _cpu(), time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = fn()
    dt, dc = time.perf_counter() - t0, _cpu() - c0
    if rc != 0:
        raise RuntimeError(f"exit {rc}: {err.getvalue()[-500:]}")
    return dt, dc


def _medians(runs: list[tuple[float, float]]) -> tuple[float, float]:
    return statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)


def noop(x: int) -> int:
    return x


def cpu_of(fn: Callable[[str], object], item: str) -> float:
    """CPU seconds of the process running ``fn(item)`` while it runs (where the executor
    puts it): the task, its BLAS threads, and whatever else that process does meanwhile
    (a Dask worker's event loop and profiler)."""
    t0 = time.process_time()
    fn(item)
    return time.process_time() - t0


def import_task(_: int) -> float:
    """A worker's first task: import what the commands' tasks import; seconds it took."""
    t0 = time.perf_counter()
    import app.cli.alignment  # noqa: F401
    import app.cli.prior  # noqa: F401

    return time.perf_counter() - t0


def open_model(model: str) -> float:
    """Seconds to open the model (each worker pays it once)."""
    from glassrecon_core.priors import OnnxDepthPrior

    t0 = time.perf_counter()
    OnnxDepthPrior(model, preset="dav2", threads=1)
    return time.perf_counter() - t0


def _timed(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def engine_parts(root: Path, model: Path, n_tasks: int) -> list[tuple[str, float]]:
    """The executors' parts, timed alone: start, first task (imports), a warm no-op task's
    round trip, the probe, stop."""
    rows: list[tuple[str, float]] = []
    pool: cf.ProcessPoolExecutor | None = None

    def start_pool() -> None:
        nonlocal pool
        pool = cf.ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn"))

    rows.append(("local x2: create the process pool", _timed(start_pool)))
    assert pool is not None
    p = pool
    rows.append(("local x2: first tasks (spawn 2 processes, import the commands)",
                 _timed(lambda: list(p.map(import_task, [0, 1])))))
    rows.append((f"local x2: a warm no-op task, round trip ({n_tasks} tasks, per task)",
                 _timed(lambda: list(p.map(noop, range(n_tasks)))) / n_tasks))
    rows.append(("local x2: stop", _timed(lambda: p.shutdown(wait=True))))

    from distributed import Client, LocalCluster

    box: dict[str, object] = {}

    def start_cluster() -> None:
        box["cluster"] = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                      host="127.0.0.1", dashboard_address=":0",
                                      silence_logs=logging.CRITICAL)
        box["client"] = Client(box["cluster"], set_as_default=False)

    rows.append(("dask x2: start a LocalCluster (scheduler, 2 nannies + workers) and connect",
                 _timed(start_cluster)))
    client = box["client"]
    rows.append(("dask x2: first tasks (import the commands in the workers)",
                 _timed(lambda: client.gather(client.map(import_task, [0, 1], pure=False)))))  # type: ignore[attr-defined]
    rows.append(("dask x2: shared-storage probe (write, every worker reads, remove)",
                 _timed(lambda: ex._probe_workers(client, [root], []))))
    rows.append((f"dask x2: a warm no-op task, round trip ({n_tasks} tasks, per task)",
                 _timed(lambda: client.gather(client.map(noop, range(n_tasks), pure=False)))  # type: ignore[attr-defined]
                 / n_tasks))

    def stop() -> None:
        client.close()  # type: ignore[attr-defined]
        box["cluster"].close()  # type: ignore[attr-defined]

    rows.append(("dask x2: stop", _timed(stop)))
    rows.append(("open the ONNX model (once per worker process)", open_model(str(model))))
    return rows


def bench(args: argparse.Namespace) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        full = d / "full"
        write_synthetic_dataset(full, count=args.samples, seed=0,
                                config=SceneConfig(width=args.width, height=args.height))
        stems = list_stems(full)
        half_n = len(stems) // 2
        half = d / "half"  # the prior's half: a dataset with only the first images
        (half / "images").mkdir(parents=True)
        for p in sorted((full / "images").iterdir())[:half_n]:
            shutil.copy(p, half / "images" / p.name)
        model = om.dav2_heavy(d / "heavy.onnx", args.model_size, layers=6, channels=48)

        def run_eval(kind: str, w: int, n: int) -> int:
            return main(["eval", str(full), "--prior", "synthetic-depth", "--executor", kind,
                         "--workers", str(w), "--stems", *stems[:n]])

        def run_prior(kind: str, w: int, n: int) -> int:
            return main(["prior", str(full if n == len(stems) else half), "--model", str(model),
                         "--preset", "dav2", "--name", "heavy", "--threads", "1", "--overwrite",
                         "--executor", kind, "--workers", str(w)])

        n = len(stems)
        print(f"{n} samples {args.width}x{args.height}; prior model input {args.model_size}^2, "
              f"1 onnxruntime thread per worker; {os.cpu_count()} CPUs (load average "
              f"{os.getloadavg()[0]:.1f} at start); medians of {args.repeats} runs\n")
        print("| command | executor | workers | wall s | samples/s | speed-up (wall) | CPU s, all "
              "processes | CPU vs local x1 |")
        print("|---|---|---:|---:|---:|---:|---:|---:|")
        for name, job in (("eval", run_eval), ("prior", run_prior)):
            base: tuple[float, float] | None = None
            for kind, w in CONFIGS:
                wall, cpu = _medians([_quiet(lambda j=job, k=kind, w=w: j(k, w, n))
                                      for _ in range(args.repeats)])
                base = base or (wall, cpu)
                print(f"| {name} | {kind} | {w} | {wall:.2f} | {n / wall:.2f} | {base[0] / wall:.2f}x "
                      f"| {cpu:.2f} | {cpu / base[1]:.2f}x |", flush=True)

        from app.cli.prior import _ModelSpec, _prior_one
        from glassrecon_core.evaluation.pipeline import evaluate_sample_safe
        from glassrecon_core.priors import model_sha256

        tasks = {
            "eval": functools.partial(evaluate_sample_safe, full, "synthetic-depth",
                                      methods=("global", "local", "robust"), space="depth", seed=0),
            "prior": functools.partial(_prior_one, _ModelSpec(str(model), "dav2", False, 1, None, None,
                                                              None, model_sha256(model)),
                                       full, "heavy", True),
        }
        print("\nCPU of one task, measured inside it (median over the samples, the first one per "
              "worker left out):\n")
        print("| command | executor | workers | task CPU s | vs local x1 | steady samples/s on idle "
              "cores | steady speed-up |")
        print("|---|---|---:|---:|---:|---:|---:|")
        for name, task in tasks.items():
            base_cpu: float | None = None
            for kind, w in CONFIGS:
                opts = ex.ExecutorOptions(kind=kind, workers=w, connect_timeout_s=60)  # type: ignore[arg-type]
                with contextlib.redirect_stderr(io.StringIO()):
                    got = [r for _, r in ex.run_tasks(functools.partial(cpu_of, task), stems,
                                                      desc=name, options=opts)]
                t = statistics.median(got[w:])
                base_cpu = base_cpu or t
                print(f"| {name} | {kind} | {w} | {t:.3f} | {t / base_cpu:.2f}x | {w / t:.2f} | "
                      f"{(w / t) / (1 / base_cpu):.2f}x |", flush=True)
        print("\nwhere the overhead goes (the engines' parts alone, seconds):\n")
        print("| part | s |")
        print("|---|---:|")
        for label, s in engine_parts(full, model, args.noop_tasks):
            print(f"| {label} | {s:.4f} |", flush=True)
        print(f"\nload average at the end: {os.getloadavg()[0]:.1f}")


def cli() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=24)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--model-size", type=int, default=252, help="model input side (multiple of 14)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--noop-tasks", type=int, default=200)
    bench(ap.parse_args())
    return 0


if __name__ == "__main__":
    sys.exit(cli())
