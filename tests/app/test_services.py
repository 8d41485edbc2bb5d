"""The app's services: typed attributes of one :class:`~app.services.Services`, the lazy
ones made by one mechanism (``lazy_service``): once, on first use, from any thread;
replaceable by a test; stopped by ``Services.shutdown`` only when they were made."""

from __future__ import annotations

import threading
import time
from typing import Any

import pytest

from app.services import Services, lazy_service
from app.services.compare import CompareService
from app.services.jobs import BenchmarkJobs
from app.services.masks import MaskService
from app.services.nav import NavService
from app.services.probe import ProbeService
from app.services.suggest import SuggestService
from app.viewer.server import ViewerServer

from .conftest import STEMS, Env

LAZY = {"compare": CompareService, "jobs": BenchmarkJobs, "masks": MaskService, "nav": NavService,
        "probe": ProbeService, "suggest": SuggestService}


def test_every_service_is_a_typed_attribute(env: Env) -> None:
    services = env.services
    assert isinstance(services, Services)
    assert not hasattr(services, "extra")  # no service locator keyed by strings
    declared = {n for n, v in vars(Services).items() if isinstance(v, lazy_service)}
    assert declared == set(LAZY)
    for name, cls in LAZY.items():
        svc = getattr(services, name)
        assert isinstance(svc, cls), name
        assert getattr(services, name) is svc, f"{name} is made once"
    # the 3D view is built where it is mounted (create_app), not by the services (issue 25)
    assert isinstance(services.viewer, ViewerServer)


def test_lazy_services_are_made_on_first_use_only(dataset_dir: Any) -> None:
    from app.main import build_services
    from app.settings import Settings

    services = build_services(Settings(dataset=dataset_dir))
    try:
        assert all(getattr(Services, n).made(services) is None for n in LAZY)
        services.shutdown()  # stops nothing, makes nothing
        assert all(getattr(Services, n).made(services) is None for n in LAZY)
        compare = services.compare
        assert Services.compare.made(services) is compare
        assert compare.store is services.store
        assert compare.cache_root == services.settings.cache_dir
    finally:
        services.db.dispose()


def test_a_lazy_service_is_made_once_under_concurrent_first_use(
        env: Env, monkeypatch: pytest.MonkeyPatch) -> None:
    import app.services.compare as compare_mod

    made: list[object] = []

    class Slow(CompareService):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            time.sleep(0.05)  # wide window for a second thread to build another
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(compare_mod, "CompareService", Slow)
    start = threading.Barrier(8)
    got: list[object] = []

    def use() -> None:
        start.wait()
        got.append(env.services.compare)

    threads = [threading.Thread(target=use) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(made) == 1 and all(g is made[0] for g in got)


def test_a_test_installs_its_own_service_and_the_routes_use_it(env: Env) -> None:
    # every sample accepted (a benchmark evaluates accepted samples by default)
    mine = BenchmarkJobs(env.root, env.services.settings.cache_dir, executor="thread",
                         statuses_of=lambda: dict.fromkeys(STEMS, "accepted"))
    env.services.jobs = mine
    assert env.services.jobs is mine and Services.jobs.made(env.services) is mine
    r = env.client.post("/api/benchmark/synthetic-depth", json={"methods": ["global"]},
                        headers=env.h("annotator"))
    assert r.status_code == 202, r.text
    assert mine.wait("synthetic-depth", timeout=60).job.status == "done"  # type: ignore[union-attr]


def test_shutdown_stops_the_services_that_were_made(env: Env,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    stopped: list[str] = []
    monkeypatch.setattr(BenchmarkJobs, "shutdown", lambda self, timeout=10.0: stopped.append("jobs"))
    monkeypatch.setattr(ViewerServer, "stop", lambda self: stopped.append("viewer"))
    assert env.services.jobs is not None and env.services.viewer is not None
    env.services.shutdown()
    assert stopped == ["jobs", "viewer"]


def test_the_viewer_is_the_services_viewer(env: Env) -> None:
    from app.viewer import viewer_of

    viewer = viewer_of(env.app)
    assert viewer is env.services.viewer
    assert viewer.budget == env.services.settings.viewer_point_budget
    assert viewer.backend.services is env.services  # type: ignore[attr-defined]
