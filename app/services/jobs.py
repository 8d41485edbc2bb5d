"""Background benchmark jobs: ``glassrecon eval`` over the dataset, one job per prior.

A job evaluates every sample that has ground truth and the prior with one
:class:`~glassrecon_core.alignment.request.AlignRequest` per method (the requests the compare page
and the 3D view take) through the one evaluation pipeline ``glassrecon eval`` runs,
:mod:`glassrecon_core.evaluation.pipeline` (:func:`~glassrecon_core.evaluation.pipeline.plan_eval`,
its per-sample task in worker processes as the CLI's ``--workers``, then its
:class:`~glassrecon_core.evaluation.pipeline.EvalRun`): the same numbers as
``glassrecon eval DATASET --prior NAME``.

State lives on disk under ``DATASET/.glassrecon/benchmark/<prior>/``:

``job.json``
    the current or last job: id, parameters, status (``queued``, ``running``, ``done``,
    ``failed``, ``cancelled``, ``interrupted``), total / done / skipped samples, times, a
    heartbeat. Rewritten (atomically) as the job advances, so a page reload or another
    app instance sees the progress. A ``running`` job whose heartbeat is older than
    ``stale_after_s`` (its server died) reads as ``interrupted``.
``result.json`` / ``result.csv``
    the last completed job's report and per-sample rows; kept until a newer job
    completes, so a restarted server shows the last result at once.

Only samples of the chosen workflow statuses are evaluated (default: ``accepted``, the
inspected ground truth the paper evaluates; ``statuses``); the job and its result name them
and how many samples with ground truth they left out.

One job per prior at a time (409 otherwise); jobs of different priors run side by side.
At most ``workers`` samples are in flight per job, so cancelling (or stopping the server)
waits for at most that many samples.

Typed throughout: the state is a :class:`JobState` (``job.json``; a file that does not
parse as one is ignored, logged), the answers :class:`BenchmarkStatus` (its ``job`` a
:class:`JobOut`: the state less heartbeat and pid, plus ``fraction``) and
:class:`BenchmarkReport` (``result.json``), the response models of :mod:`app.routes.compare`.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import multiprocessing
import os
import threading
import time
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import (
    FIRST_COMPLETED,
    BrokenExecutor,
    Executor,
    Future,
    ProcessPoolExecutor,
    ThreadPoolExecutor,
    wait,
)
from pathlib import Path
from typing import Any, Literal

import sqlalchemy as sa
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from app import urls
from app.errors import Conflict, InvalidInput, NotFound
from app.models import STATUSES, Sample
from app.services.compare import MetricsOut, RequestOut, check_methods, check_prior, make_requests
from glassrecon_core.alignment.common import MASK_NOTE, uses_glass_mask
from glassrecon_core.alignment.request import AlignRequest, mask_statement
from glassrecon_core.conventions import finite_or_none
from glassrecon_core.errors import GlassReconError
from glassrecon_core.evaluation.pipeline import EvalPlan, EvalRun, eligible_stems, plan_eval, resolve_space
from glassrecon_core.evaluation.table import CSV_FIELDS, GROUPS, SampleResult, SkippedSample
from glassrecon_core.io import dataset
from glassrecon_core.io.dataset import DEFAULT_DEPTH_SCALE

__all__ = [
    "ACTIVE",
    "BENCHMARK_SUBDIR",
    "DEFAULT_STATUSES",
    "BenchmarkJobs",
    "BenchmarkReport",
    "BenchmarkStatus",
    "JobOut",
    "JobState",
    "JobStatus",
    "ResultInfo",
    "csv_text",
    "sample_statuses",
]

log = logging.getLogger("glassrecon.app")

JobStatus = Literal["queued", "running", "done", "failed", "cancelled", "interrupted"]
ACTIVE: tuple[JobStatus, ...] = ("queued", "running")
#: Folder under ``DATASET/.glassrecon`` holding the jobs' state and results.
BENCHMARK_SUBDIR = "benchmark"
_STATE_WRITE_INTERVAL_S = 0.25
#: The statuses a benchmark evaluates unless told otherwise: inspected, accepted ground truth.
DEFAULT_STATUSES: tuple[str, ...] = ("accepted",)


def sample_statuses(db: Any) -> dict[str, str]:
    """stem -> workflow status of every sample present in the dataset (``db``: an
    :class:`app.db.Database`)."""
    with db.read() as s:
        rows = s.execute(sa.select(Sample.stem, Sample.status).where(Sample.present.is_(True)))
        return {str(stem): str(status) for stem, status in rows}


def _n(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _status_words(statuses: Sequence[str]) -> str:
    return " or ".join(s.replace("_", " ") for s in statuses)


# ---------------------------------------------------------------------- models


class _Job(BaseModel):
    """The fields of a job that its state file and its answers share."""

    id: str
    prior: str
    methods: list[str] = Field(default_factory=list)
    space: str | None = Field(default=None, description="fitting space: depth or disparity")
    metric: bool = False
    seed: int = 0
    use_mask: bool = False
    mask_statement: str | None = None
    requests: list[RequestOut] = Field(default_factory=list, description="one per method")
    status: JobStatus
    total: int = Field(default=0, description="samples with GT and the prior")
    done: int = Field(default=0, description="samples evaluated or skipped")
    skipped: int = 0
    lacking: int = Field(default=0, description="samples without GT or the prior")
    current: list[str] | None = Field(default=None, description="samples in flight")
    user: str = ""
    statuses: list[str] | None = Field(default=None, description="the workflow statuses of the "
                                       "samples evaluated (null: every status)")
    left_out: dict[str, int] = Field(default_factory=dict, description="samples with GT and the "
                                     "prior left out, per status")
    started_at: str | None = None
    finished_at: str | None = None
    updated_at: str | None = None
    elapsed_s: float = 0.0
    eta_s: float | None = None
    error: str | None = None
    message: str | None = None


class JobOut(_Job):
    """A job as the API shows it (``fraction``: done / total; ``cancel_requested``: this
    server's running job was asked to stop and finishes the samples in flight)."""

    fraction: float
    cancel_requested: bool = False


class JobState(_Job):
    """A job as ``job.json`` holds it: :class:`JobOut`'s fields less ``fraction``, plus the
    runner's ``heartbeat`` (Unix time) and ``pid``. Older files lacking a field get its default."""

    heartbeat: float | None = None
    pid: int | None = None

    def public(self) -> JobOut:
        """The job as the API shows it (a copy)."""
        fraction = round(self.done / self.total, 4) if self.total else 0.0
        return JobOut(**self.model_dump(exclude={"heartbeat", "pid"}), fraction=fraction)


class ResultInfo(BaseModel):
    """The last completed result of a prior: its job, time, methods, sample count and
    the URLs of its JSON and CSV (``urls.json``, ``urls.csv``)."""

    job_id: str | None
    finished_at: str | None
    methods: list[str] | None
    samples: int | None
    urls: dict[str, str]


class BenchmarkStatus(BaseModel):
    """``GET /api/benchmark/{prior}``: the prior's space (null when its prior.json is
    broken), the current or last job (null when none ever ran) and the last result
    (null when none)."""

    prior: str
    space: str | None
    metric: bool
    job: JobOut | None
    result: ResultInfo | None
    eligible: dict[str, int] | None = Field(
        default=None, description="samples with GT and the prior per workflow status (null "
        "while a job runs, or when this server cannot tell statuses)")


class ReportJob(BaseModel):
    """The job a result came from."""

    id: str
    prior: str
    methods: list[str]
    space: str
    metric: bool
    seed: int
    use_mask: bool
    mask_statement: str
    total: int
    done: int
    skipped: int
    lacking: int
    user: str
    statuses: list[str] | None = None
    left_out: dict[str, int] = Field(default_factory=dict)
    started_at: str | None
    finished_at: str
    seconds: float


class SampleMethodOut(BaseModel):
    """One method on one sample (NaN is null)."""

    absrel: float | None
    delta1: float | None
    scale: float | None
    shift: float | None
    seconds: float | None
    mask_used: bool
    independent: bool = Field(default=True, description="false: scored against GT from the "
                              "same sensor planes (planes vs clicked GT): agreement, not accuracy")


class ReportSample(BaseModel):
    """One sample: its stem, split and one :class:`SampleMethodOut` per method, under the
    method's name."""

    model_config = ConfigDict(extra="allow")
    __pydantic_extra__: dict[str, SampleMethodOut] = Field(init=False)

    stem: str
    split: str | None
    gt_source: str = Field(default="unknown", description="clicks, exact, dataset or unknown "
                           "(evaluation/provenance.py)")
    sensor_absrel: float | None = None
    sensor_pixels: int = Field(default=0, description="pixels the easy / hard split was decided on")
    sensor_coverage: float | None = Field(default=None, description="share of GT pixels with a "
                                          "sensor reading")
    sensor_glass_coverage: float | None = Field(default=None, description="the same on the glass")


class SplitPixelsOut(BaseModel):
    min: int
    median: int


class SkippedOut(BaseModel):
    stem: str
    reason: str


CsvValue = str | int | float | bool | None


class BenchmarkReport(BaseModel):
    """``result.json``: Table I per method and group (``methods[M][all|easy|hard|glass]``),
    the counts, per-sample values (``samples``) and CSV rows (``rows``, the columns of
    ``glassrecon eval --csv``), skipped samples, the requests and the table as Markdown."""

    job: ReportJob
    title: str
    groups: list[str]
    counts: dict[str, int]
    methods: dict[str, dict[str, MetricsOut]]
    samples: list[ReportSample]
    skipped: list[SkippedOut]
    requests: dict[str, RequestOut] | None = None
    rows: list[dict[str, CsvValue]]
    table_markdown: str
    agreement: list[str] = Field(default_factory=list, description="methods scored against GT "
                                 "from their own sensor planes: marked ‡, never starred")
    agreement_note: str | None = None
    split_pixels: SplitPixelsOut | None = None
    sensor_glass_coverage: float | None = None


def csv_text(rows: list[dict[str, Any]]) -> str:
    """The per-sample rows (:func:`~glassrecon_core.evaluation.table.csv_rows`) as CSV text,
    columns :data:`~glassrecon_core.evaluation.table.CSV_FIELDS` (as ``glassrecon eval --csv``)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(CSV_FIELDS), lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow({k: ("" if v is None else v) for k, v in row.items()})
    return buf.getvalue()


def _now_iso() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


class _Run:
    """A job running in this process: its stop flag, thread and current pool."""

    def __init__(self, job_id: str) -> None:
        self.job_id = job_id
        self.stop = threading.Event()
        self.thread: threading.Thread | None = None
        self.pool: Executor | None = None


#: How often a benchmark worker process checks that the server is still its parent.
PARENT_CHECK_S = 0.5


def _exit_with_parent(parent: int) -> None:
    """Initializer of each spawned worker process: a daemon thread ends the process (at
    once, ``os._exit``) when its parent ``parent`` is gone. A worker waiting for work holds
    both ends of its pipes, so it would never see the server die (SIGKILL, OOM, a shutdown
    that did not reach the pool), and it and multiprocessing's resource tracker would stay
    behind with PPID 1."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_CHECK_S)
        os._exit(0)

    threading.Thread(target=watch, name="glassrecon-parent-watch", daemon=True).start()


def _kill_workers(pool: Executor | None) -> None:
    """Kill the worker processes of a process pool (its private ``_processes``; a no-op
    for other executors): the last step of a shutdown whose job did not stop in time."""
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        try:
            proc.kill()
        except (OSError, ValueError, AttributeError):  # already gone or closed
            pass


class BenchmarkJobs:
    """Benchmark jobs of one dataset (see module docstring). Thread-safe.

    root: the dataset. state_root: ``DATASET/.glassrecon``. workers: samples evaluated
    at once per job. executor: ``"process"`` (spawned worker processes; the server stays
    responsive), ``"thread"`` (in this process; tests) or ``"dask"`` (the Dask scheduler
    at ``scheduler``; as many samples in flight as its workers have threads; docs/scale.md).
    depth_scale: as the server's
    (None: per-sample JSON, else ``DEFAULT_DEPTH_SCALE``). heartbeat_s: how often a running job touches its
    state; stale_after_s: a running job silent for longer is ``interrupted``.
    statuses_of: () -> {stem: status} (e.g. :func:`sample_statuses` of the app's database);
    without it a status filter is refused.
    """

    def __init__(
        self,
        root: Path,
        state_root: Path,
        *,
        workers: int = 1,
        executor: Literal["process", "thread", "dask"] = "process",
        scheduler: str | None = None,
        depth_scale: float | None = None,
        default_depth_scale: float = DEFAULT_DEPTH_SCALE,
        heartbeat_s: float = 1.0,
        stale_after_s: float = 15.0,
        statuses_of: Callable[[], Mapping[str, str]] | None = None,
    ) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        if (executor == "dask") != bool(scheduler):
            raise ValueError("a scheduler address goes with executor 'dask', and only with it")
        self.root = Path(root)
        self.state_root = Path(state_root) / BENCHMARK_SUBDIR
        self.workers = workers
        self.executor = executor
        self.scheduler = scheduler
        self.depth_scale = depth_scale
        self.default_depth_scale = default_depth_scale
        self.heartbeat_s = heartbeat_s
        self.stale_after_s = stale_after_s
        self.statuses_of = statuses_of
        self._lock = threading.Lock()
        self._runs: dict[str, _Run] = {}
        self._closed = False

    # ------------------------------------------------------------------ files

    def _dir(self, prior: str) -> Path:
        return self.state_root / prior

    def _read_state(self, prior: str) -> JobState | None:
        p = self._dir(prior) / "job.json"
        try:
            return JobState.model_validate_json(p.read_bytes())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:  # ValidationError is a ValueError
            log.warning("ignoring unreadable benchmark state %s: %s", p, exc)
            return None

    def _write_state(self, state: JobState) -> None:
        state.updated_at = _now_iso()
        dataset.write_json(self._dir(state.prior) / "job.json", state.model_dump(mode="json"))

    def _check_prior(self, prior: str) -> None:
        check_prior(self.root, prior)

    # ------------------------------------------------------------------ status

    def _live(self, prior: str, state: JobState | None) -> JobState | None:
        """``state`` with a dead job (no runner here, stale heartbeat) marked interrupted."""
        if state is None or state.status not in ACTIVE:
            return state
        run = self._runs.get(prior)
        if run is not None and run.job_id == state.id:
            return state
        beat = state.heartbeat
        if beat is not None and time.time() - beat <= self.stale_after_s:
            return state  # another process is running it
        state = state.model_copy(update={
            "status": "interrupted",
            "message": "the server stopped while this job was running; start it again"})
        try:
            self._write_state(state)
        except OSError:  # pragma: no cover - read-only dataset
            pass
        return state

    def status(self, prior: str) -> BenchmarkStatus:
        """The current or last job of ``prior`` (``job``: null when none ever ran) and
        the last completed result's job id and time (``result``: null when none)."""
        self._check_prior(prior)
        with self._lock:
            state = self._live(prior, self._read_state(prior))
        return self._status_of(prior, state)

    def _status_of(self, prior: str, state: JobState | None) -> BenchmarkStatus:
        space: str | None
        try:
            space, metric = resolve_space(self.root, prior, "auto")
        except GlassReconError:  # a broken prior.json: say so in the page, not as a 500
            space, metric = None, False
        job = None if state is None else state.public()
        run = self._runs.get(prior)
        if (job is not None and job.status in ACTIVE and run is not None
                and run.job_id == job.id):  # an ended job has no request pending
            job.cancel_requested = run.stop.is_set()
        eligible = None
        if job is None or job.status not in ACTIVE:  # not on every poll of a run
            eligible = self._eligible_counts(prior)
        return BenchmarkStatus(prior=prior, space=space, metric=metric, job=job,
                               result=self._result_info(prior), eligible=eligible)

    def _eligible_counts(self, prior: str) -> dict[str, int] | None:
        """{status: samples with ground truth and the prior}, or None without statuses."""
        if self.statuses_of is None:
            return None
        stems, _ = eligible_stems(self.root, prior)
        of = self.statuses_of()
        counts: dict[str, int] = dict.fromkeys(STATUSES, 0)
        for stem in stems:
            st = of.get(stem, "unlabeled")
            counts[st] = counts.get(st, 0) + 1
        return counts

    def _select(self, prior: str, stems: list[str], statuses: Sequence[str] | None
                ) -> tuple[list[str], dict[str, int]]:
        """(the stems of ``statuses``, {other status: count left out}); all without a filter."""
        if statuses is None:
            return stems, {}
        bad = [s for s in statuses if s not in STATUSES]
        if bad or not statuses:
            raise InvalidInput("statuses", f"unknown status {bad[0]!r}: use {', '.join(STATUSES)}"
                               if bad else "give at least one status")
        if self.statuses_of is None:
            raise InvalidInput("statuses", "this server cannot filter samples by status")
        of = self.statuses_of()
        keep: list[str] = []
        left_out: dict[str, int] = {}
        for stem in stems:
            st = of.get(stem, "unlabeled")
            if st in statuses:
                keep.append(stem)
            else:
                left_out[st] = left_out.get(st, 0) + 1
        if not keep:
            others = ", ".join(f"{n} {k.replace('_', ' ')}" for k, n in sorted(left_out.items()))
            # 409: the request is valid, the dataset's state has nothing to evaluate yet
            raise Conflict(f"statuses: no {_status_words(statuses)} sample has ground truth "
                           f"and prior {prior!r} yet" + (f" ({others})" if others else "")
                           + "; accept samples on the review page, or choose other statuses",
                           field="statuses")
        return keep, left_out

    def _result_info(self, prior: str) -> ResultInfo | None:
        p = self._dir(prior) / "result.json"
        if not p.is_file():
            return None
        try:
            job = json.loads(p.read_text(encoding="utf-8")).get("job", {})
            return ResultInfo(job_id=job.get("id"), finished_at=job.get("finished_at"),
                              methods=job.get("methods"), samples=job.get("done"),
                              urls={"json": urls.benchmark_result(prior, "json"),
                                    "csv": urls.benchmark_result(prior, "csv")})
        except (OSError, ValueError, AttributeError):  # ValidationError is a ValueError
            return None

    # ------------------------------------------------------------------ start / cancel

    def start(
        self,
        prior: str,
        *,
        methods: list[str] | None = None,
        seed: int = 0,
        use_mask: bool = False,
        options: dict[str, dict[str, Any]] | None = None,
        user: str = "",
        statuses: Sequence[str] | None = DEFAULT_STATUSES,
    ) -> BenchmarkStatus:
        """Start a job for ``prior``: one alignment request per method (default methods:
        global, local, robust, plus none for a metric prior) sharing seed and use_mask,
        ``options`` per method, over the samples with GT and the prior whose status is
        one of ``statuses`` (default accepted; None: every status). Conflict (409) while
        one runs; NotFound for an unknown prior; InvalidInput for a bad method or option,
        or when no such sample exists (the message says which statuses there are)."""
        self._check_prior(prior)
        plan = plan_eval(self.root, prior)  # the one pipeline, as glassrecon eval
        space, metric, lacking = plan.space, plan.metric, plan.lacking
        chosen = check_methods(methods, metric=metric)
        requests = make_requests(chosen, seed=seed, use_mask=use_mask, options=options)
        stems = list(plan.stems)
        if not stems:
            raise InvalidInput("prior", f"no sample has both ground truth and prior {prior!r}")
        stems, left_out = self._select(prior, stems, statuses)
        with self._lock:
            if self._closed:
                raise Conflict("the server is shutting down")
            current = self._live(prior, self._read_state(prior))
            if current is not None and current.status in ACTIVE:
                raise Conflict(
                    f"a benchmark of prior {prior!r} is already running "
                    f"({current.done} of {current.total} samples)",
                    job=current.public().model_dump(mode="json"))
            state = JobState(
                id=uuid.uuid4().hex[:12], prior=prior, methods=list(chosen), space=space,
                metric=metric, seed=seed, use_mask=use_mask,
                mask_statement=_mask_text(use_mask, chosen),
                requests=[RequestOut.of(r.with_space(space)) for r in requests],
                status="queued", total=len(stems), lacking=len(lacking), user=user,
                statuses=None if statuses is None else list(statuses), left_out=left_out,
                started_at=_now_iso(), heartbeat=time.time(), pid=os.getpid(),
            )
            self._write_state(state)
            run = _Run(state.id)
            self._runs[prior] = run
            run.thread = threading.Thread(target=self._run, args=(state, plan, stems, run),
                                          name=f"glassrecon-benchmark-{prior}", daemon=True)
            run.thread.start()
        return self._status_of(prior, state)

    def cancel(self, prior: str) -> BenchmarkStatus:
        """Ask the running job of ``prior`` to stop (the samples in flight finish first).
        Conflict when none runs in this server."""
        self._check_prior(prior)
        with self._lock:
            run = self._runs.get(prior)
            state = self._live(prior, self._read_state(prior))
            if run is None or state is None or state.status not in ACTIVE:
                raise Conflict(f"no benchmark of prior {prior!r} is running")
            run.stop.set()
        return self.status(prior)

    def wait(self, prior: str, timeout: float | None = None) -> BenchmarkStatus:
        """Block until this server's job of ``prior`` ends (or ``timeout`` s); its status."""
        run = self._runs.get(prior)
        if run is not None and run.thread is not None:
            run.thread.join(timeout)
        return self.status(prior)

    def shutdown(self, timeout: float = 10.0) -> None:
        """Stop every running job (state ``cancelled``) and wait for them, ``timeout`` s
        in all; then kill the worker processes of any job still running (a sample that
        takes longer), so no process outlives the server."""
        with self._lock:
            self._closed = True
            runs = list(self._runs.values())
        for run in runs:
            run.stop.set()
        deadline = time.monotonic() + timeout
        for run in runs:
            if run.thread is not None:
                run.thread.join(max(0.0, deadline - time.monotonic()))
        for run in runs:
            if run.thread is not None and run.thread.is_alive():
                log.warning("benchmark job %s did not stop within %g s; killing its workers",
                            run.job_id, timeout)
                _kill_workers(run.pool)
                run.thread.join(2.0)

    # ------------------------------------------------------------------ results

    def result(self, prior: str) -> BenchmarkReport:
        """The last completed job's report (``result.json``); NotFound when none."""
        self._check_prior(prior)
        p = self._dir(prior) / "result.json"
        try:
            return BenchmarkReport.model_validate_json(p.read_bytes())
        except FileNotFoundError:
            raise NotFound(f"no benchmark result for prior {prior!r} yet: start one") from None
        except ValidationError as exc:
            why = f"{exc.error_count()} invalid value(s), the first at {_loc(exc)}"
            raise NotFound(f"the benchmark result of prior {prior!r} is unreadable ({why}): "
                           "start one again") from None
        except OSError as exc:
            raise NotFound(f"the benchmark result of prior {prior!r} is unreadable ({exc})") from None

    def result_csv(self, prior: str) -> str:
        """The last completed job's per-sample rows as CSV; NotFound when none."""
        self._check_prior(prior)
        p = self._dir(prior) / "result.csv"
        try:
            return p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise NotFound(f"no benchmark result for prior {prior!r} yet: start one") from None

    # ------------------------------------------------------------------ the runner

    def _executor(self, n: int) -> Executor:
        if self.executor == "thread":
            return ThreadPoolExecutor(max_workers=n, thread_name_prefix="glassrecon-eval")
        if self.executor == "dask":
            from app.executor import dask_pool

            assert self.scheduler is not None
            return dask_pool(self.scheduler, shared=(self.root,))
        # spawn: forking a multi-threaded server is unsafe. Each worker watches the server
        # (_exit_with_parent): nothing outlives it, even when it is killed.
        return ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_exit_with_parent, initargs=(os.getpid(),))

    def _run(self, state: JobState, plan: EvalPlan, stems: list[str], run: _Run) -> None:
        prior = state.prior
        t0 = time.monotonic()
        results: list[SampleResult] = []
        skipped: list[SkippedSample] = []
        last_write = 0.0

        def save(force: bool = False) -> None:
            nonlocal last_write
            now = time.monotonic()
            if not force and now - last_write < _STATE_WRITE_INTERVAL_S:
                return
            done = len(results) + len(skipped)
            state.done, state.skipped = done, len(skipped)
            state.elapsed_s = round(now - t0, 3)
            state.eta_s = round((now - t0) / done * (state.total - done), 1) if done else None
            state.heartbeat = time.time()
            try:
                self._write_state(state)
            except OSError as exc:  # pragma: no cover - disk full
                log.warning("cannot write benchmark state of %s: %s", prior, exc)
            last_write = now

        work = plan.task(_requests(state), depth_scale=self.depth_scale,
                         default_depth_scale=self.default_depth_scale)
        try:
            state.status = "running"
            save(force=True)
            self._evaluate_all(stems, work, run, state, results, skipped, save)
            state.current = None
            if run.stop.is_set():
                state.status, state.finished_at = "cancelled", _now_iso()
                state.message = (f"cancelled after {len(results) + len(skipped)} of "
                                 f"{_n(state.total, 'sample')}")
            else:
                self._write_result(state, plan.finish(_requests(state), [*results, *skipped]),
                                   time.monotonic() - t0)
                state.status, state.finished_at = "done", _now_iso()
                state.message = None if results else "every sample was skipped"
        except Exception as exc:  # the job must end with a status, never hang "running"
            log.exception("benchmark of prior %s failed", prior)
            state.status, state.finished_at, state.current = "failed", _now_iso(), None
            state.error = f"{type(exc).__name__}: {exc}".splitlines()[0]
        finally:
            with self._lock:  # the final state and the end of the run, seen together
                save(force=True)
                if self._runs.get(prior) is run:
                    del self._runs[prior]

    def _evaluate_all(self, stems: list[str], work: Callable[[str], Any], run: _Run,
                      state: JobState, results: list[SampleResult],
                      skipped: list[SkippedSample], save: Callable[..., None]) -> None:
        """Evaluate ``stems`` with at most ``workers`` in flight until done or stopped.
        A worker process that dies (memory, signal) skips its samples and the pool is
        made anew; three deaths in a row without a result fail the job."""
        n = min(self.workers, len(stems))
        todo = stems[::-1]
        pending: dict[Future[Any], str] = {}
        breaks = 0
        pool = run.pool = self._executor(n)
        n = min(getattr(pool, "slots", n), len(stems))  # Dask: as many as its workers' threads
        try:
            while todo or pending:
                broken = False
                while todo and len(pending) < n and not run.stop.is_set():
                    try:
                        fut = pool.submit(work, todo[-1])
                    except BrokenExecutor:
                        broken = True
                        break
                    pending[fut] = todo.pop()
                if not pending and not broken:
                    break
                state.current = sorted(pending.values())
                finished, _ = wait(list(pending), timeout=self.heartbeat_s,
                                   return_when=FIRST_COMPLETED)
                for fut in finished:
                    stem = pending.pop(fut)
                    try:
                        r = fut.result()
                    except BrokenExecutor as exc:
                        broken = True
                        r = SkippedSample(stem, f"worker process died ({exc})")
                    except Exception as exc:  # the work itself never raises; be safe
                        r = SkippedSample(stem, f"worker failed: {type(exc).__name__}: {exc}")
                    else:
                        breaks = 0
                    (skipped if isinstance(r, SkippedSample) else results).append(r)
                if broken:
                    for stem in pending.values():
                        skipped.append(SkippedSample(stem, "worker process died"))
                    pending.clear()
                    pool.shutdown(wait=False, cancel_futures=True)
                    breaks += 1
                    if breaks >= 3:
                        raise RuntimeError("the evaluation worker processes keep dying "
                                           "(out of memory?)")
                    log.warning("a benchmark worker died; starting a new pool")
                    pool = run.pool = self._executor(n)
                save(force=not pending and not todo)
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    def _write_result(self, state: JobState, done: EvalRun, seconds: float) -> None:
        results, skipped = done.results, done.skipped
        which = f"{', '.join(state.statuses)}: " if state.statuses else ""
        title = done.title(which=which)
        rows = done.rows()
        report = done.report()
        job = ReportJob(
            **state.model_dump(include={"id", "prior", "methods", "space", "metric", "seed",
                                        "use_mask", "total", "lacking", "user", "started_at",
                                        "statuses", "left_out"}),
            mask_statement=_mask_text(state.use_mask, state.methods), done=len(results) + len(skipped),
            skipped=len(skipped), finished_at=_now_iso(), seconds=round(seconds, 3))
        out = BenchmarkReport.model_validate({
            "job": job.model_dump(),
            "title": title,
            "groups": list(GROUPS),
            "counts": {"all": done.summary.n_samples, "easy": done.summary.n_easy,
                       "hard": done.summary.n_hard,
                       "glass": max((g["glass"].n for g in done.summary.methods.values()), default=0),
                       "skipped": len(skipped), "lacking": state.lacking},
            **report,
            "rows": [{k: _clean(v) for k, v in row.items()} for row in rows],
            "table_markdown": done.table(title),
        })
        d = self._dir(state.prior)
        dataset.write_json(d / "result.json", out.model_dump(mode="json"))
        with dataset.atomic_write(d / "result.csv", "w") as f:
            f.write(csv_text(rows))


def _mask_text(use_mask: bool, methods: Iterable[str]) -> str:
    """The job's mask statement, plus the note when a method always uses the glass mask
    (``planes``, marked † in the table)."""
    note = f"; {MASK_NOTE}" if any(uses_glass_mask(m) for m in methods) else ""
    return mask_statement(use_mask) + note


def _requests(state: JobState) -> list[AlignRequest]:
    """The job's requests (older job files without them: from methods, seed, use_mask)."""
    if state.requests:
        return [AlignRequest.from_dict(r.model_dump()) for r in state.requests]
    return list(make_requests(state.methods, seed=state.seed, use_mask=state.use_mask))


def _clean(v: Any) -> Any:
    """A CSV row's value for JSON: floats through :func:`finite_or_none`, the rest as is."""
    return finite_or_none(v) if isinstance(v, float) else v


def _loc(exc: ValidationError) -> str:
    first = exc.errors()[0]["loc"]
    return ".".join(str(p) for p in first) or "the top"

