"""One executor layer for the batch commands (``prior``, ``eval``, ``groundtruth``,
``correct``; docs/scale.md): per-item tasks run in this process, in local worker
processes, or on a Dask cluster (``dask.distributed``: a LocalCluster, or a scheduler on
SLURM / PBS / Kubernetes). The core never sees any of it.

A command plugs in with a few lines::

    add_executor_arguments(parser)                       # --executor, --scheduler, --workers
    ...
    opts = executor_options(args, shared=(root,), writes=(out,))
    work = functools.partial(_one_sample, root, out, ...)   # picklable, module level
    for stem, result in run_tasks(work, stems, desc="name", options=opts):
        if isinstance(result, TaskError): ...               # the task raised (after retries)

``work(item)`` runs wherever the executor puts it: it reads and writes the dataset there
(so paths must be absolute, and the folders on storage every worker sees), writes files
atomically (:func:`glassrecon_core.io.dataset.atomic_write`) and returns a small picklable
result; results come back in submission order, so the command's reports are the same
for every executor. A heavy object (an ONNX session) is made once per worker process
with :func:`worker_cached`.

- ``local`` with ``--workers 1``: in this process (the default; nothing is pickled).
- ``local`` with ``--workers N``: N spawned processes of this machine.
- ``dask``: the scheduler of ``--scheduler`` or ``GLASSRECON_DASK_SCHEDULER``; without
  one, a LocalCluster of ``--workers`` processes (one thread each) on 127.0.0.1. Tasks
  of a worker that dies are rescheduled by Dask (up to its ``allowed-failures``), and a
  task that raises is retried (``retries``); Ctrl-C cancels what has not run.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import importlib.util
import logging
import multiprocessing
import os
import re
import sys
import threading
import uuid
from collections.abc import Callable, Generator, Hashable, Iterable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeVar

from .probe import PROBE_PREFIX, read_probe
from .progress import progress

__all__ = [
    "DASK_HINT",
    "ENV_SCHEDULER",
    "ENV_TIMEOUT",
    "ExecutorError",
    "ExecutorKind",
    "ExecutorOptions",
    "MALLOC_ENV",
    "TaskError",
    "add_executor_arguments",
    "check_scheduler",
    "connect_timeout_s",
    "dask_pool",
    "executor_options",
    "map_ordered",
    "read_probe",
    "run_tasks",
    "worker_cached",
]

T = TypeVar("T")
R = TypeVar("R")

ExecutorKind = Literal["local", "dask"]
#: Scheduler address used by every command when ``--scheduler`` is not given.
ENV_SCHEDULER = "GLASSRECON_DASK_SCHEDULER"
#: Seconds to wait for the scheduler (and for a first worker); default 10.
ENV_TIMEOUT = "GLASSRECON_DASK_TIMEOUT"
DASK_HINT = "pip install 'glassrecon[dask]'"
_DEFAULT_TIMEOUT_S = 10.0
_CLOSE_TIMEOUT_S = 3.0  # closing a Client or LocalCluster (a dead scheduler is not waited for)

log = logging.getLogger("glassrecon.executor")


class ExecutorError(Exception):
    """The tasks cannot run where they were asked to (a bad option, Dask missing or
    unreachable, a worker that cannot see the dataset): one line for the user. The CLI
    reports it as its other errors (exit code 2); a benchmark job ends with it as its error."""


@dataclass(frozen=True)
class TaskError:
    """A task that raised (after its retries) or whose worker process died.

    kind: the exception's class name; message: its first line."""

    kind: str
    message: str

    @classmethod
    def of(cls, exc: BaseException) -> TaskError:
        text = str(exc).strip().splitlines()
        return cls(type(exc).__name__, text[0] if text else "")

    def __str__(self) -> str:
        return f"{self.kind}: {self.message}" if self.message else self.kind


@dataclass(frozen=True)
class ExecutorOptions:
    """Where :func:`run_tasks` runs the tasks (see the module docstring).

    kind: ``local`` or ``dask``. workers: local processes, or the LocalCluster's workers
    (ignored with a scheduler). scheduler: a Dask scheduler address (``tcp://host:8786``)
    or None. shared: folders the workers read; writes: folders they write (both probed on
    every Dask worker at start). retries: times Dask reruns a task that raised.
    connect_timeout_s: how long to wait for the scheduler and a first worker."""

    kind: ExecutorKind = "local"
    workers: int = 1
    scheduler: str | None = None
    shared: tuple[Path, ...] = ()
    writes: tuple[Path, ...] = ()
    retries: int = 2
    connect_timeout_s: float = _DEFAULT_TIMEOUT_S

    @property
    def in_process(self) -> bool:
        """The tasks run in this process (local, one worker)."""
        return self.kind == "local" and self.workers == 1

    def threads_per_worker(self) -> int | None:
        """CPU threads a task should use when several worker processes share this
        machine (cores / workers: local processes, a LocalCluster); None otherwise (one
        process here, or a cluster's machines: their own default)."""
        if self.scheduler or self.in_process:
            return None
        return max(1, (os.cpu_count() or 1) // self.workers)


def connect_timeout_s() -> float:
    """``GLASSRECON_DASK_TIMEOUT`` seconds (default 10): how long to wait for a scheduler."""
    raw = os.environ.get(ENV_TIMEOUT, "")
    try:
        value = float(raw) if raw else _DEFAULT_TIMEOUT_S
    except ValueError:
        raise ExecutorError(f"{ENV_TIMEOUT} must be a number of seconds, got {raw!r}") from None
    if not value > 0:
        raise ExecutorError(f"{ENV_TIMEOUT} must be positive, got {raw!r}")
    return value


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--executor``, ``--scheduler`` and ``--workers`` to a command."""
    g = parser.add_argument_group("parallel execution (docs/scale.md)")
    g.add_argument("--executor", choices=("local", "dask"), default=None,
                   help="local: this machine (default); dask: a Dask cluster, the one of "
                   f"--scheduler / ${ENV_SCHEDULER}, else a LocalCluster of --workers processes "
                   "(default: dask when a scheduler is given)")
    g.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help=f"Dask scheduler address, e.g. tcp://host:8786 (default ${ENV_SCHEDULER})")
    g.add_argument("--workers", type=int, default=1,
                   help="worker processes on this machine (local), or of the LocalCluster "
                   "(dask without a scheduler); default 1")


def executor_options(args: argparse.Namespace, *, shared: Iterable[str | Path] = (),
                     writes: Iterable[str | Path] = ()) -> ExecutorOptions:
    """The executor the command's flags (and ``GLASSRECON_DASK_SCHEDULER``) ask for.
    shared / writes: the folders the tasks read / write (made absolute). Raises ExecutorError
    for a bad combination, or when ``dask`` is asked for and not installed."""
    workers = int(getattr(args, "workers", 1))
    if workers < 1:
        raise ExecutorError(f"--workers must be at least 1, got {workers}")
    flag = getattr(args, "scheduler", None) or None
    address = flag or os.environ.get(ENV_SCHEDULER, "").strip() or None
    kind: ExecutorKind = getattr(args, "executor", None) or ("dask" if address else "local")
    if kind == "local":
        if flag:
            raise ExecutorError("--scheduler needs --executor dask")
        address = None
    else:
        _require_dask()
    return ExecutorOptions(
        kind=kind, workers=workers, scheduler=address,
        shared=tuple(Path(p).absolute() for p in shared),
        writes=tuple(Path(p).absolute() for p in writes),
        connect_timeout_s=connect_timeout_s() if kind == "dask" else _DEFAULT_TIMEOUT_S,
    )


def _require_dask() -> None:
    if importlib.util.find_spec("distributed") is None:
        raise ExecutorError(f"--executor dask needs Dask: {DASK_HINT}")


# ----------------------------------------------------------------------------- per worker

_CACHE: dict[Hashable, Any] = {}
_CACHE_LOCK = threading.Lock()
_CACHE_SIZE = 4


def worker_cached(key: Hashable, make: Callable[[], T]) -> T:
    """``make()`` once per process for ``key``, then the same object (a worker keeps its
    ONNX session for every task it runs). Thread-safe; keeps the last few keys."""
    with _CACHE_LOCK:
        if key in _CACHE:
            value: T = _CACHE[key]
            return value
        value = make()
        _CACHE[key] = value
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        return value


# ----------------------------------------------------------------------------- running


def run_tasks(fn: Callable[[T], R], items: Iterable[T], *, desc: str,
              options: ExecutorOptions) -> Generator[tuple[T, R | TaskError], None, None]:
    """Run ``fn(item)`` for every item where ``options`` say; yield ``(item, result)`` in
    submission order (``result`` is a :class:`TaskError` when the task raised or its
    process died), with a progress bar that advances as tasks complete.

    ``fn`` must be picklable unless the tasks run in this process. Closing the iterator
    early (or Ctrl-C) cancels the tasks that have not run; those running finish their
    (atomic) writes. Raises ExecutorError when the Dask cluster cannot be reached or cannot
    see the folders of ``options.shared`` / ``options.writes``."""
    todo = list(items)
    if not todo:
        return
    if options.kind == "dask":
        yield from _run_dask(fn, todo, desc, options)
    elif min(options.workers, len(todo)) == 1:
        for item in progress(todo, desc=desc, total=len(todo)):
            try:
                result: R | TaskError = fn(item)
            except Exception as exc:
                result = TaskError.of(exc)
            yield item, result
    else:
        yield from _run_local_pool(fn, todo, desc, options)


def map_ordered(fn: Callable[[T], R], items: Iterable[T], *, desc: str,
                options: ExecutorOptions) -> Generator[R, None, None]:
    """:func:`run_tasks` as ``map``: the results in order; a failed task raises ExecutorError
    naming its item (for commands whose task function reports its own errors)."""
    for item, result in run_tasks(fn, items, desc=desc, options=options):
        if isinstance(result, TaskError):
            raise ExecutorError(f"{item}: the task failed ({result})")
        yield result


def _in_order(todo: Sequence[T], done: Iterable[int],
              outcome: Callable[[int], Any]) -> Iterator[tuple[T, Any]]:
    """Yield ``(todo[i], outcome(i))`` in index order while ``done`` gives indices in
    completion order."""
    ready: dict[int, Any] = {}
    nxt = 0
    for i in done:
        ready[i] = outcome(i)
        while nxt in ready:
            yield todo[nxt], ready.pop(nxt)
            nxt += 1


#: Thread pools of numpy's BLAS / OpenMP, limited in worker processes (as Dask's nannies do):
#: N processes each starting one thread per core oversubscribe the machine.
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def _child_environ(threads: int) -> Iterator[None]:
    """Processes started inside get ``threads`` BLAS / OpenMP threads and
    :data:`MALLOC_ENV` (each variable only where the user has not set it)."""
    wanted = {**{k: str(threads) for k in _THREAD_VARS}, **MALLOC_ENV}
    added = [k for k in wanted if k not in os.environ]
    for k in added:
        os.environ[k] = wanted[k]
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


def _run_local_pool(fn: Callable[[T], R], todo: list[T], desc: str,
                    options: ExecutorOptions) -> Iterator[tuple[T, Any]]:
    # spawn: forking a process that holds threads (onnxruntime, tqdm) is unsafe
    pool = cf.ProcessPoolExecutor(max_workers=min(options.workers, len(todo)),
                                  mp_context=multiprocessing.get_context("spawn"))
    try:
        with _child_environ(options.threads_per_worker() or 1):  # the processes start here
            futures = [pool.submit(fn, item) for item in todo]
        pos = {id(f): i for i, f in enumerate(futures)}

        def outcome(i: int) -> Any:
            try:
                return futures[i].result()
            except Exception as exc:  # BrokenProcessPool: a worker died (memory, signal)
                return TaskError.of(exc)

        done = (pos[id(f)] for f in progress(cf.as_completed(futures), desc=desc, total=len(todo)))
        yield from _in_order(todo, done, outcome)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_dask(fn: Callable[[T], R], todo: list[T], desc: str,
              options: ExecutorOptions) -> Iterator[tuple[T, Any]]:
    from distributed import as_completed
    from distributed.comm.core import CommClosedError

    with _dask_client(options, desc=desc) as (client, resources):
        slug = re.sub(r"[^A-Za-z0-9_.-]+", "-", desc).strip("-") or "task"
        token = uuid.uuid4().hex[:10]
        futures = client.map(fn, todo, key=[f"glassrecon-{slug}-{token}-{i}" for i in range(len(todo))],
                             retries=options.retries, pure=False, resources=resources or None)
        pos = {f.key: i for i, f in enumerate(futures)}
        where = options.scheduler or "a LocalCluster"

        def outcome(i: int) -> Any:
            try:
                return futures[i].result()
            # CommClosedError: fetching a result when the scheduler went away (a task's own
            # errors come back as what it raised, never as this)
            except (cf.CancelledError, CommClosedError):
                raise ExecutorError(f"the Dask scheduler at {where} cancelled the tasks "
                               f"(it stopped, or another client cancelled them)") from None
            except Exception as exc:  # after its retries, or KilledWorker
                return TaskError.of(exc)

        try:
            done = (pos[f.key] for f in progress(as_completed(futures, loop=client.loop), desc=desc,
                                                      total=len(todo)))
            yield from _in_order(todo, done, outcome)
        finally:
            pending = [f for f in futures if not f.done()]
            # only while connected: a client that lost its scheduler would spend its whole
            # connect timeout dialling a dead address to cancel what is cancelled already
            if pending and client.status == "running":
                try:
                    client.cancel(pending, force=True)
                except Exception:  # pragma: no cover - the scheduler is gone already
                    pass


@contextmanager
def _dask_client(options: ExecutorOptions, *, desc: str) -> Iterator[tuple[Any, dict[str, float]]]:
    """(a connected Client, to ``options.scheduler`` or a new LocalCluster, whose workers
    passed the shared-storage probe; the resources each task asks for, which keep the
    tasks on workers that see the shared folders, also those that join later). Prints
    the dashboard link when one is served."""
    _require_dask()
    with _quiet_client_logs():
        yield from _dask_client_body(options, desc=desc)


#: The loggers of Dask's client side in this process. When the scheduler goes away mid-run
#: they log a traceback per cancelled coroutine (CancelledError in ``_reconnect`` and
#: ``_close``) before the command's own one-line error: a command says it once.
_CLIENT_LOGGERS = ("distributed.client", "distributed.core", "distributed.comm", "distributed.batched",
                   "distributed.utils")


@contextmanager
def _quiet_client_logs() -> Iterator[None]:
    saved = [(lg, lg.level) for lg in map(logging.getLogger, _CLIENT_LOGGERS)]
    for lg, _level in saved:
        lg.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for lg, level in saved:
            lg.setLevel(level)


def _dask_client_body(options: ExecutorOptions, *, desc: str
                      ) -> Generator[tuple[Any, dict[str, float]], None, None]:
    import dask
    from distributed import Client, LocalCluster

    cluster = None
    if options.scheduler:
        client = _connect(options.scheduler, options.connect_timeout_s)
    else:
        with dask.config.set(_local_cluster_environ()):
            cluster = LocalCluster(n_workers=options.workers, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=":0",
                                   silence_logs=logging.CRITICAL)  # task errors: reported by us
        client = Client(cluster, set_as_default=False)
    try:
        n = _wait_for_workers(client, options)
        where = options.scheduler or f"a LocalCluster of {options.workers} processes"
        print(f"{desc}: Dask, {n} worker(s) at {where}", file=sys.stderr)  # noqa: T201
        link = _dashboard_link(client)
        if link:
            print(f"{desc}: Dask dashboard at {link}", file=sys.stderr)  # noqa: T201
        with _shared_storage(client, options.shared, options.writes) as resources:
            yield client, resources
    finally:
        for closing in (client, cluster):
            if closing is not None:
                try:  # bounded: a client whose scheduler died would wait for it to come back
                    closing.close(timeout=_CLOSE_TIMEOUT_S)
                except Exception:  # noqa: BLE001 - already gone, or the close timed out
                    pass


#: glibc malloc settings of the worker processes this module starts (local processes, a
#: LocalCluster), unless set already: arrays up to 32 MiB come from the heap, and up to
#: 1 GiB of freed heap stays mapped. With glibc's defaults (and more so with the
#: MALLOC_TRIM_THRESHOLD_=65536 of Dask's nannies) a fresh process hands every temporary
#: image-sized array back to the system and page-faults it in again for the next sample:
#: eval at 640x480 took 45,000 page faults and 40 % more CPU per sample (docs/scale.md).
MALLOC_ENV = {"MALLOC_MMAP_THRESHOLD_": str(32 * 1024 * 1024),
              "MALLOC_TRIM_THRESHOLD_": str(1024 * 1024 * 1024)}


def _local_cluster_environ() -> dict[str, Any]:
    """Dask config for the LocalCluster's nannies: :data:`MALLOC_ENV` before spawning."""
    key = "distributed.nanny.pre-spawn-environ"
    return {f"{key}.{k}": v for k, v in MALLOC_ENV.items() if k not in os.environ}


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def _check_address(address: str) -> None:
    """ExecutorError (at once, before any connection) when ``address`` is not a Dask address
    this client can dial: an unknown scheme (``http://...``) or a malformed host and port
    (``tcp://[::1``)."""
    from distributed.comm import registry
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, loc = parse_address(address, strict=True)
        registry.get_backend(scheme)
        if scheme in ("tcp", "tls", "ws", "wss"):
            host, port = parse_host_port(loc)
            if not host or port is None:
                raise ValueError(f"{address!r} has no host and port")
    except (ValueError, TypeError) as exc:
        raise ExecutorError(f"not a Dask scheduler address: {address} ({_first_line(exc)}); "
                       "give tcp://HOST:PORT, e.g. tcp://head-node:8786") from None


async def _identity(address: str, timeout_s: float) -> Any:
    """Connect to ``address`` and ask it who it is (the scheduler's ``identity``)."""
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout_s)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def _probe_scheduler(address: str, timeout_s: float) -> None:
    """ExecutorError unless a Dask scheduler answers at ``address`` within ``timeout_s``, the
    whole exchange included. Dask's own ``connect`` bounds only the TCP connection: a peer
    that accepts and then says nothing (any other server) left ``Client(...)`` waiting
    forever for the handshake. Runs on a private event loop in a daemon thread, so nothing
    of it can outlive the deadline."""
    import asyncio

    result: dict[str, Any] = {}

    def run() -> None:
        try:
            result["reply"] = asyncio.run(asyncio.wait_for(_identity(address, timeout_s), timeout_s))
        except BaseException as exc:  # noqa: BLE001 - reported below, in one line
            result["error"] = exc

    thread = threading.Thread(target=run, name="glassrecon-dask-probe", daemon=True)
    thread.start()
    thread.join(timeout_s + 2)
    err = result.get("error")
    if thread.is_alive() or isinstance(err, asyncio.TimeoutError | TimeoutError):
        raise ExecutorError(f"cannot reach the Dask scheduler at {address} within {timeout_s:g} s "
                       "(something accepted the connection but did not answer as a Dask "
                       "scheduler: is that the scheduler's address and port?)")
    if err is not None:
        raise ExecutorError(f"cannot reach the Dask scheduler at {address} within {timeout_s:g} s "
                       f"({_first_line(err)})")
    reply = result.get("reply")
    kind = reply.get("type") if isinstance(reply, dict) else None
    if kind != "Scheduler":
        what = f"a Dask {kind}" if isinstance(kind, str) else "not a Dask scheduler"
        raise ExecutorError(f"{address} is {what}, not a Dask scheduler (give the scheduler's address, "
                       "e.g. tcp://head-node:8786)")


def _connect(address: str, timeout_s: float) -> Any:
    """A Client of the scheduler at ``address``: the address checked, then a bounded
    probe (:func:`_probe_scheduler`), then the Client; ExecutorError (one line) otherwise."""
    from distributed import Client

    _check_address(address)
    _probe_scheduler(address, timeout_s)
    try:
        return Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise ExecutorError(f"cannot reach the Dask scheduler at {address} within {timeout_s:g} s "
                       f"({_first_line(exc)})") from None


def _wait_for_workers(client: Any, options: ExecutorOptions) -> int:
    try:
        client.wait_for_workers(1, timeout=options.connect_timeout_s)
    except (TimeoutError, OSError):
        raise ExecutorError(f"no Dask worker joined the scheduler at {options.scheduler} within "
                       f"{options.connect_timeout_s:g} s (start some: dask worker "
                       f"{options.scheduler})") from None
    return len(client.scheduler_info(n_workers=-1).get("workers", {}))


def _has_dashboard() -> bool:
    return importlib.util.find_spec("bokeh") is not None


def _dashboard_link(client: Any) -> str | None:
    """The dashboard's URL when the scheduler serves one that this machine reaches: it
    needs bokeh there, and a scheduler started with ``--no-dashboard`` still serves its
    HTTP routes (so ``services`` names a port) but no dashboard (``/status`` is 404)."""
    import urllib.request

    try:
        if "dashboard" not in client.scheduler_info(n_workers=0).get("services", {}):
            return None
        if not client.run_on_scheduler(_has_dashboard):
            return None
        link = str(client.dashboard_link)
        # bokeh renders the page on the first request: seconds on a busy machine
        with urllib.request.urlopen(link, timeout=15) as reply:  # noqa: S310 - the scheduler's http URL
            return link if reply.status == 200 else None
    except Exception:  # noqa: BLE001 - only a convenience: 404, unreachable, no scheduler
        return None


def check_scheduler(address: str, timeout_s: float | None = None) -> int:
    """Connect to the scheduler at ``address`` and return its number of workers;
    ExecutorError (one line) when Dask is missing or it cannot be reached in time."""
    _require_dask()
    client = _connect(address, connect_timeout_s() if timeout_s is None else timeout_s)
    try:
        return len(client.scheduler_info(n_workers=-1).get("workers", {}))
    finally:
        client.close()


# ----------------------------------------------------------------------------- shared storage


def _write_probes(shared: Sequence[Path], writes: Sequence[Path]
                  ) -> tuple[list[tuple[str, str, str, bool]], list[Path]]:
    """Write one probe file (a random token) in each folder: ([(folder, name, token,
    writable)] the workers are to read, [files written]). A read-only shared folder is
    left out (the tasks themselves say what they miss); ExecutorError when a ``writes``
    folder cannot be written."""
    token = uuid.uuid4().hex
    name = f"{PROBE_PREFIX}{token[:12]}"
    folders: list[tuple[str, str, str, bool]] = []
    written: list[Path] = []
    try:
        for folder, writable in [*((p, False) for p in shared), *((p, True) for p in writes)]:
            if writable:
                folder.mkdir(parents=True, exist_ok=True)
            probe = folder / name
            try:
                probe.write_text(token, encoding="utf-8")
            except OSError as exc:
                if writable:
                    raise ExecutorError(f"cannot write in {folder} ({exc.strerror})") from None
                continue
            written.append(probe)
            folders.append((str(folder), name, token, writable))
    except BaseException:
        for probe in written:
            probe.unlink(missing_ok=True)
        raise
    return folders, written


def _check_probes(client: Any, folders: list[tuple[str, str, str, bool]]) -> None:
    """Every worker of ``client`` must read each probe file (and write beside it where
    writable), or ExecutorError names the first worker that cannot."""
    try:
        answers = client.run(read_probe, folders, on_error="return")
    except Exception as exc:
        raise ExecutorError(f"the Dask workers cannot run glassrecon's code ({TaskError.of(exc)}); "
                       "install the same glassrecon on every worker") from None
    bad: list[str] = []
    for worker, answer in sorted(answers.items()):
        if isinstance(answer, BaseException):
            bad.append(f"worker {worker} cannot run glassrecon's code ({TaskError.of(answer)}); "
                       "install the same glassrecon on every worker")
        elif answer:
            bad.append(f"worker {worker}: {answer[0]}")
    if bad:
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        raise ExecutorError(f"{bad[0]}{more}; the dataset must be on storage every worker sees, "
                       "at the same path (docs/scale.md)")


@contextmanager
def _shared_storage(client: Any, shared: Sequence[Path], writes: Sequence[Path]
                    ) -> Iterator[dict[str, float]]:
    """Write a probe file in each folder (:func:`_write_probes`); every worker must read
    it (and write beside it in ``writes``), or ExecutorError names the first worker that cannot
    (:func:`_check_probes`). The files stay for the whole run: yields the resources
    each task of the run asks for (``{}`` when no folder could be probed). Workers that
    join later get the run's resource only if they read the probe files too
    (:class:`app.executor.dask_storage.SharedStorageGate`), so no task goes to a worker that
    cannot see the dataset. On exit the gate is unregistered and the files removed."""
    folders, written = _write_probes(shared, writes)
    plugin = None
    try:
        if not folders:
            yield {}
            return
        _check_probes(client, folders)
        from .dask_storage import SharedStorageGate

        resource = f"glassrecon-storage-{folders[0][2][:12]}"
        client.register_plugin(SharedStorageGate(folders, resource), name=resource)
        plugin = resource
        yield {resource: 1.0}
    finally:
        # only while connected (as the cancel in _run_dask): without a scheduler this
        # would wait the whole connect timeout
        if plugin is not None and client.status == "running":
            try:
                client.unregister_worker_plugin(plugin)
            except Exception:  # pragma: no cover - the scheduler is gone already
                pass
        for probe in written:
            probe.unlink(missing_ok=True)


# ----------------------------------------------------------------------------- the server's jobs


class _DaskPool(cf.Executor):
    """A :class:`concurrent.futures.Executor` over a Dask client (the benchmark jobs'
    pool); ``slots``: the cluster's threads, the useful number of tasks in flight."""

    def __init__(self, client: Any, *, retries: int, storage: ExitStack | None = None,
                 resources: dict[str, float] | None = None) -> None:
        self._client = client
        self._storage = storage
        self._executor = client.get_executor(retries=retries, pure=False, resources=resources or None)
        workers = client.scheduler_info(n_workers=-1).get("workers", {})
        self.slots = max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()))

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
        future: cf.Future[Any] = self._executor.submit(fn, *args, **kwargs)
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        try:
            self._executor.shutdown(wait=wait and not cancel_futures)
        finally:
            try:
                if self._storage is not None:
                    self._storage.close()  # the gate and the probe files
            finally:
                self._client.close()


def dask_pool(address: str, *, shared: Iterable[str | Path] = (), retries: int = 2,
              timeout_s: float | None = None) -> cf.Executor:
    """A concurrent.futures Executor whose tasks run on the Dask scheduler at ``address``
    (after the shared-storage probe of ``shared``). ExecutorError when it cannot be used."""
    _require_dask()
    t = connect_timeout_s() if timeout_s is None else timeout_s
    client = _connect(address, t)
    try:
        _wait_for_workers(client, ExecutorOptions(kind="dask", scheduler=address, connect_timeout_s=t))
        storage = ExitStack()
        try:
            resources = storage.enter_context(
                _shared_storage(client, [Path(p).absolute() for p in shared], []))
        except BaseException:
            storage.close()
            raise
        return _DaskPool(client, retries=retries, storage=storage, resources=resources)
    except BaseException:
        client.close()
        raise
