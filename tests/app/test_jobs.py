"""Benchmark jobs: start, progress, one at a time, result, CSV, restart of the server."""

from __future__ import annotations

import csv
import functools
import io
import json
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from app.services.jobs import BenchmarkJobs, sample_statuses
from glassrecon_core.evaluation import pipeline as jobs_mod  # the jobs' per-sample task
from glassrecon_core.evaluation.pipeline import evaluate_sample
from glassrecon_core.evaluation.table import summarize
from tests.app.conftest import STEMS, Env

PRIOR = "synthetic-depth"
BASE = f"/api/benchmark/{PRIOR}"


def accept_all(env: Env, status: str = "accepted") -> None:
    """Give every sample ``status`` (a benchmark evaluates accepted samples by default)."""
    import sqlalchemy as sa

    from app.models import Sample

    with env.services.db.write() as s:
        s.execute(sa.update(Sample).values(status=status))


def _jobs(env: Env, **kwargs: Any) -> BenchmarkJobs:
    db = env.services.db
    return BenchmarkJobs(env.root, env.services.settings.cache_dir,
                         statuses_of=lambda: sample_statuses(db), **kwargs)


def _wait_done(env: Env, prior: str = PRIOR, timeout: float = 60) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while True:
        st = env.client.get(f"/api/benchmark/{prior}", headers=env.h("annotator")).json()
        if st["job"] and st["job"]["status"] not in ("queued", "running"):
            return st
        assert time.monotonic() < deadline, st
        time.sleep(0.1)


class Gate:
    """Stands in for evaluate_sample_safe (thread executor): each sample waits until
    released, then runs the real evaluation."""

    def __init__(self) -> None:
        self.started = threading.Semaphore(0)
        self.release = threading.Semaphore(0)
        self.real = jobs_mod.evaluate_sample_safe

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        self.started.release()
        assert self.release.acquire(timeout=30), "the test never released the sample"
        return self.real(*args, **kwargs)


@pytest.fixture
def gated(env: Env, monkeypatch: pytest.MonkeyPatch) -> Iterator[Gate]:
    gate = Gate()
    monkeypatch.setattr(jobs_mod, "evaluate_sample_safe", gate)
    accept_all(env)
    env.services.jobs = _jobs(env, executor="thread", heartbeat_s=0.05)
    yield gate
    for _ in range(10):
        gate.release.release()
    env.services.jobs.shutdown()


def test_job_runs_in_worker_processes_and_matches_eval(env: Env) -> None:
    accept_all(env)
    r = env.client.post(BASE, json={"methods": ["global", "local", "robust"]}, headers=env.h("annotator"))
    assert r.status_code == 202, r.text
    job = r.json()["job"]
    assert job["status"] in ("queued", "running") and job["total"] == len(STEMS)
    assert job["user"] == "annotator" and job["done"] == 0
    st = _wait_done(env)
    assert st["job"]["status"] == "done", st
    assert st["job"]["done"] == len(STEMS) and st["job"]["fraction"] == 1.0
    assert st["result"]["job_id"] == job["id"]
    res = env.client.get(f"{BASE}/result.json", headers=env.h("reviewer")).json()
    # the same numbers as glassrecon eval (the core's evaluation, in this process)
    ref = [evaluate_sample(env.root, PRIOR, s, methods=["global", "local", "robust"], space="depth")
           for s in STEMS]
    summary = summarize(ref, ["global", "local", "robust"])
    for m in ("global", "local", "robust"):
        for g in ("all", "easy", "hard", "glass"):
            want = summary.methods[m][g].to_json()
            assert res["methods"][m][g] == want, (m, g)
    assert res["counts"]["all"] == len(STEMS)
    assert res["counts"]["easy"] + res["counts"]["hard"] == len(STEMS)
    assert [s["stem"] for s in res["samples"]] == STEMS
    assert len(res["rows"]) == 3 * len(STEMS) and "| robust |" in res["table_markdown"]
    r = env.client.get(f"{BASE}/result.csv", headers=env.h("annotator"))
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert "attachment" in r.headers["content-disposition"]
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert len(rows) == 3 * len(STEMS)
    assert {(row["stem"], row["method"]) for row in rows} == {(s, m) for s in STEMS
                                                              for m in ("global", "local", "robust")}
    got = next(row for row in rows if row["stem"] == STEMS[0] and row["method"] == "local")
    assert float(got["absrel"]) == ref[0].methods["local"].all_m.absrel
    dl = env.client.get(f"{BASE}/result.json?download=1", headers=env.h("annotator"))
    assert "attachment" in dl.headers["content-disposition"] and json.loads(dl.content) == res


def _poll(env: Env, check: Callable[[dict[str, Any]], bool], timeout: float = 10) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while True:
        job = env.client.get(BASE, headers=env.h("annotator")).json()["job"]
        if check(job):
            return job
        assert time.monotonic() < deadline, job
        time.sleep(0.02)


def test_progress_and_one_job_at_a_time(env: Env, gated: Gate) -> None:
    h = env.h("annotator")
    assert env.client.post(BASE, json={"methods": ["global"]}, headers=h).status_code == 202
    assert gated.started.acquire(timeout=10)  # the first sample is in flight
    job = _poll(env, lambda j: j["current"] == [STEMS[0]])
    assert job["status"] == "running" and job["done"] == 0 and job["fraction"] == 0.0
    r = env.client.post(BASE, json={"methods": ["local"]}, headers=h)
    assert r.status_code == 409, r.text
    assert "already running" in r.json()["detail"] and r.json()["job"]["status"] == "running"
    for k in range(1, len(STEMS) + 1):  # one sample at a time
        gated.release.release()
        job = _poll(env, functools.partial(lambda j, n: j["done"] == n, n=k))
        assert job["fraction"] == pytest.approx(k / len(STEMS), abs=1e-4)
        if k < len(STEMS):
            assert job["status"] == "running" and job["eta_s"] is not None
            assert gated.started.acquire(timeout=10)
    assert _wait_done(env)["job"]["status"] == "done"
    # finished: a new job may start; and a job of another prior may run beside it
    assert env.client.post(BASE, json={"methods": ["global"]}, headers=h).status_code == 202
    assert gated.started.acquire(timeout=10)
    other = env.client.post("/api/benchmark/synthetic-disparity", json={"methods": ["global"]}, headers=h)
    assert other.status_code == 202
    for _ in range(2 * len(STEMS)):
        gated.release.release()
    assert _wait_done(env)["job"]["status"] == "done"
    assert _wait_done(env, "synthetic-disparity")["job"]["status"] == "done"


def test_cancel(env: Env, gated: Gate) -> None:
    h = env.h("reviewer")
    assert env.client.post(f"{BASE}/cancel", headers=h).status_code == 409  # nothing runs
    env.client.post(BASE, json={"methods": ["global"]}, headers=h)
    assert gated.started.acquire(timeout=10)
    r = env.client.post(f"{BASE}/cancel", headers=h)
    assert r.status_code == 200
    gated.release.release()
    st = _wait_done(env)
    assert st["job"]["status"] == "cancelled" and st["job"]["done"] == 1
    assert st["result"] is None  # nothing completed
    assert env.client.get(f"{BASE}/result.json", headers=h).status_code == 404


def test_result_survives_a_new_app_instance(env_factory: Callable[..., Env], tmp_path: Path) -> None:
    e1 = env_factory()
    accept_all(e1)
    assert e1.client.post(BASE, json={"methods": ["global"]}, headers=e1.h("admin")).status_code == 202
    done = _wait_done(e1)
    e2 = env_factory(f"sqlite:///{tmp_path / 'other.db'}")  # the server restarted
    st = e2.client.get(BASE, headers=e2.h("annotator")).json()
    assert st["job"]["status"] == "done" and st["job"]["id"] == done["job"]["id"]
    assert st["result"]["job_id"] == done["job"]["id"]
    res = e2.client.get(f"{BASE}/result.json", headers=e2.h("annotator")).json()
    assert res["job"]["methods"] == ["global"] and len(res["samples"]) == len(STEMS)
    assert st["space"] == "depth" and st["metric"] is False
    other = e2.client.get("/api/benchmark/synthetic-disparity", headers=e2.h("annotator")).json()
    assert other["job"] is None and other["result"] is None and other["space"] == "disparity"


def test_a_job_killed_with_its_server_reads_interrupted(env: Env) -> None:
    state_dir = env.root / ".glassrecon" / "benchmark" / PRIOR
    state_dir.mkdir(parents=True)
    (state_dir / "job.json").write_text(json.dumps({
        "id": "dead", "prior": PRIOR, "methods": ["global"], "status": "running", "total": 3,
        "done": 1, "skipped": 0, "heartbeat": time.time() - 3600, "pid": 1}))
    st = env.client.get(BASE, headers=env.h("annotator")).json()
    assert st["job"]["status"] == "interrupted" and st["job"]["done"] == 1
    assert "heartbeat" not in st["job"]
    assert json.loads((state_dir / "job.json").read_text())["status"] == "interrupted"
    # a fresh heartbeat: another live server runs it, so this one refuses a second job
    (state_dir / "job.json").write_text(json.dumps({
        "id": "alive", "prior": PRIOR, "methods": ["global"], "status": "running", "total": 3,
        "done": 1, "skipped": 0, "heartbeat": time.time(), "pid": 1}))
    accept_all(env)
    assert env.client.post(BASE, headers=env.h("annotator")).status_code == 409


def test_errors(env: Env) -> None:
    h = env.h("annotator")
    assert env.client.post("/api/benchmark/nope", headers=h).status_code == 404
    assert env.client.get("/api/benchmark/nope", headers=h).status_code == 404
    assert env.client.get("/api/benchmark/..", headers=h).status_code in (404, 405)
    r = env.client.post(BASE, json={"methods": ["magic"]}, headers=h)
    assert r.status_code == 422 and r.json()["field"] == "methods[0]"
    r = env.client.post(BASE, json={"methods": ["none"]}, headers=h)
    assert r.status_code == 409 and "metric" in r.json()["detail"]  # the prior's state
    assert env.client.get(BASE, headers=h).json()["job"] is None
    assert env.client.get(f"{BASE}/result.json", headers=h).status_code == 404
    assert env.client.get(f"{BASE}/result.csv", headers=h).status_code == 404
    accept_all(env)
    for p in (env.root / "evaluation_depths" / "depths_npy").glob("*.npy"):
        p.unlink()
    r = env.client.post(BASE, headers=h)
    assert r.status_code == 422 and "ground truth" in r.json()["detail"]
    for path in (BASE, f"{BASE}/result.json", f"{BASE}/result.csv"):
        assert env.client.get(path).status_code == 401
    assert env.client.post(BASE).status_code == 401


def test_a_broken_sample_is_skipped(env: Env) -> None:
    accept_all(env)
    env.services.jobs = _jobs(env, executor="thread")
    (env.root / "priors" / PRIOR / f"{STEMS[2]}.npy").write_bytes(b"garbage")
    env.client.post(BASE, json={"methods": ["global"]}, headers=env.h("annotator"))
    st = _wait_done(env)
    assert st["job"]["status"] == "done" and st["job"]["skipped"] == 1
    res = env.client.get(f"{BASE}/result.json", headers=env.h("annotator")).json()
    assert [s["stem"] for s in res["skipped"]] == [STEMS[2]] and "unreadable" in res["skipped"][0]["reason"]
    assert res["counts"]["all"] == len(STEMS) - 1


def test_job_runs_the_requests_and_states_the_mask(env: Env) -> None:
    from glassrecon_core.alignment.request import AlignRequest

    accept_all(env)
    body = {"methods": ["global", "robust"], "seed": 2, "use_mask": True,
            "options": {"robust": {"iterations": 4}}}
    r = env.client.post(BASE, json=body, headers=env.h("annotator"))
    assert r.status_code == 202, r.text
    job = r.json()["job"]
    want = [AlignRequest("global", space="depth", seed=2, use_mask=True),
            AlignRequest("robust", space="depth", seed=2, use_mask=True, options={"iterations": 4})]
    assert [AlignRequest.from_dict(d) for d in job["requests"]] == want
    assert job["mask_statement"].startswith("glass mask used")
    assert _wait_done(env)["job"]["status"] == "done"
    res = env.client.get(f"{BASE}/result.json", headers=env.h("annotator")).json()
    assert res["job"]["mask_statement"].startswith("glass mask used")
    assert {m: AlignRequest.from_dict(d) for m, d in res["requests"].items()} == {
        r.method: r for r in want}
    ref = evaluate_sample(env.root, PRIOR, STEMS[0], space="depth", requests=want)
    row = next(s for s in res["samples"] if s["stem"] == STEMS[0])
    assert row["robust"]["absrel"] == ref.methods["robust"].all_m.absrel
    assert row["robust"]["mask_used"] is True
    bad = env.client.post("/api/benchmark/synthetic-disparity", headers=env.h("annotator"),
                          json={"methods": ["global"], "options": {"global": {"iterations": 3}}})
    assert bad.status_code == 422 and bad.json()["field"] == "options.global"  # takes no options


def test_only_accepted_samples_by_default_and_the_filter_is_stated(env: Env) -> None:
    """The paper evaluates inspected, accepted ground truth: a labeled or rejected sample
    (whose GT nobody accepted) is left out unless asked for, and the job says so."""
    import sqlalchemy as sa

    from app.models import Sample

    h = env.h("annotator")
    # nothing is accepted yet: refused, saying what there is
    st = env.client.get(BASE, headers=h).json()
    assert st["eligible"]["accepted"] == 0 and st["eligible"]["labeled"] == len(STEMS)
    r = env.client.post(BASE, json={"methods": ["global"]}, headers=h)
    assert r.status_code == 409 and r.json()["field"] == "statuses", r.text
    assert "no accepted sample" in r.json()["detail"] and "3 labeled" in r.json()["detail"]
    with env.services.db.write() as s:
        s.execute(sa.update(Sample).where(Sample.stem == STEMS[0]).values(status="accepted"))
        s.execute(sa.update(Sample).where(Sample.stem == STEMS[1]).values(status="rejected"))
    r = env.client.post(BASE, json={"methods": ["global"]}, headers=h)
    assert r.status_code == 202, r.text
    job = r.json()["job"]
    assert job["total"] == 1 and job["statuses"] == ["accepted"]
    assert job["left_out"] == {"labeled": 1, "rejected": 1}
    st = _wait_done(env)
    assert st["eligible"] == {"unlabeled": 0, "in_progress": 0, "labeled": 1, "accepted": 1,
                              "rejected": 1}
    res = env.client.get(f"{BASE}/result.json", headers=h).json()
    assert [s["stem"] for s in res["samples"]] == [STEMS[0]]
    assert res["job"]["statuses"] == ["accepted"] and "accepted: 1 sample (" in res["title"]
    # other statuses on request
    r = env.client.post(BASE, json={"methods": ["global"], "statuses": ["accepted", "labeled"]},
                        headers=h)
    assert r.status_code == 202 and r.json()["job"]["total"] == 2
    assert _wait_done(env)["job"]["status"] == "done"
    r = env.client.post(BASE, json={"statuses": ["magic"]}, headers=h)
    assert r.status_code == 422 and r.json()["field"].startswith("statuses")


def test_a_cancel_in_progress_is_reported(env: Env, gated: Gate) -> None:
    h = env.h("annotator")
    assert env.client.post(BASE, json={"methods": ["global"]}, headers=h).status_code == 202
    assert gated.started.acquire(timeout=10)
    assert env.client.get(BASE, headers=h).json()["job"]["cancel_requested"] is False
    r = env.client.post(f"{BASE}/cancel", headers=h)
    assert r.status_code == 200 and r.json()["job"]["cancel_requested"] is True
    assert r.json()["job"]["status"] == "running"  # the sample in flight finishes first
    gated.release.release()
    st = _wait_done(env)
    assert st["job"]["status"] == "cancelled" and st["job"]["cancel_requested"] is False


def test_an_ended_job_never_shows_a_pending_cancel(env: Env, gated: Gate,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """A poll between the final state's write and the end of the run (CI caught one)
    still reads a settled job: status cancelled, no cancel pending."""
    jobs = env.services.jobs
    seen: list[tuple[str, bool]] = []
    real_write = jobs._write_state

    def write_and_poll(state: Any) -> None:
        real_write(state)
        if state.status not in ("queued", "running"):  # the run is still registered here
            job = jobs._status_of(PRIOR, jobs._read_state(PRIOR)).job
            seen.append((job.status, job.cancel_requested))

    monkeypatch.setattr(jobs, "_write_state", write_and_poll)
    h = env.h("annotator")
    assert env.client.post(BASE, json={"methods": ["global"]}, headers=h).status_code == 202
    assert gated.started.acquire(timeout=10)
    assert env.client.post(f"{BASE}/cancel", headers=h).status_code == 200
    gated.release.release()
    assert _wait_done(env)["job"]["status"] == "cancelled"
    assert seen and all(s == ("cancelled", False) for s in seen), seen


def test_benchmark_marks_planes_against_clicked_gt_and_says_the_split_pixels(env: Env) -> None:
    # issue 22: the GT rebuilt from the annotators' clicks (as `glassrecon groundtruth` does)
    # makes `planes` agreement: marked in result.json and its table, never bold
    from glassrecon_core.groundtruth import build_ground_truth, write_ground_truth
    from glassrecon_core.io.dataset import load_sample

    for stem in STEMS:
        s = load_sample(env.root, stem)
        assert s.annotation is not None
        write_ground_truth(env.root, stem, build_ground_truth(s.depth_m, s.mask, s.intrinsics, s.annotation))
    accept_all(env)
    r = env.client.post(BASE, json={"methods": ["robust", "planes"]}, headers=env.h("annotator"))
    assert r.status_code == 202, r.text
    assert _wait_done(env)["job"]["status"] == "done"
    res = env.client.get(f"{BASE}/result.json", headers=env.h("reviewer")).json()
    assert res["agreement"] == ["planes"]
    assert res["agreement_note"].startswith("‡ agrees with the annotators' planes")
    assert all(smp["planes"]["independent"] is False and smp["robust"]["independent"] is True
               and smp["gt_source"] == "clicks" and smp["sensor_pixels"] > 0 for smp in res["samples"])
    row = next(line for line in res["table_markdown"].splitlines() if line.startswith("| planes"))
    assert "‡" in row and "**" not in row
    assert 0 < res["split_pixels"]["min"] <= res["split_pixels"]["median"]
    assert {r["independent"] for r in res["rows"] if r["method"] == "planes"} == {False}
