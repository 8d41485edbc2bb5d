"""Services: the app's use cases over the database and the dataset folder.

Route handlers call one service function each; services raise :mod:`app.errors`
exceptions (or core GlassReconErrors), never HTTP objects. :class:`Services` bundles the
instances one server process shares (built by :func:`app.main.build_services`).

Adding a service is one method in :class:`Services`, decorated with :class:`lazy_service`
(made on first use, once, from the other services and the settings)::

    @lazy_service
    def masks(self) -> MaskService:
        \"\"\"Mask edits (app.services.masks).\"\"\"
        from app.services.masks import MaskService

        return MaskService(self.store, self.db)

Routes then take it as ``services.masks`` (typed); a test may install its own with
``services.masks = MaskService(...)``. A service with background work is also stopped in
:meth:`Services.shutdown`.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Generic, Protocol, TypeVar, overload

if TYPE_CHECKING:
    from app.auth import Authenticator
    from app.db import Database
    from app.services.annotations import AnnotationService
    from app.services.compare import CompareService
    from app.services.images import ImageService
    from app.services.jobs import BenchmarkJobs
    from app.services.masks import MaskService
    from app.services.nav import NavService
    from app.services.probe import ProbeService
    from app.services.samples import SampleIndex, SampleStore
    from app.services.suggest import SuggestService
    from app.settings import Settings

__all__ = ["BackgroundWork", "Services", "lazy_service"]

S = TypeVar("S")


class BackgroundWork(Protocol):
    """Work of the app's that runs beside the requests and stops with it (the 3D view's
    viser server, which :func:`app.main.create_app` builds where it mounts it)."""

    def stop(self) -> None: ...


class lazy_service(Generic[S]):  # noqa: N801 - a decorator, like functools.cached_property
    """A :class:`Services` attribute made by the decorated method on first use: once per
    Services, however many threads ask at the same time (the method runs under the
    Services' lock and may use other services, lazy ones included). Assigning the
    attribute installs an instance of one's own (tests: a thread executor, a fake)."""

    def __init__(self, make: Callable[[Services], S]) -> None:
        self.make = make
        self.name = make.__name__
        self.__doc__ = make.__doc__

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    @overload
    def __get__(self, obj: None, owner: type | None = None) -> lazy_service[S]: ...

    @overload
    def __get__(self, obj: Services, owner: type | None = None) -> S: ...

    def __get__(self, obj: Services | None, owner: type | None = None) -> S | lazy_service[S]:
        if obj is None:
            return self
        made: dict[str, Any] = obj.__dict__
        if self.name not in made:
            with obj._lock:
                if self.name not in made:
                    made[self.name] = self.make(obj)
        value: S = made[self.name]
        return value

    def __set__(self, obj: Services, value: S) -> None:
        with obj._lock:
            obj.__dict__[self.name] = value

    def made(self, obj: Services) -> S | None:
        """The instance of ``obj`` if it was made (or set) already, else None (nothing is made)."""
        value: S | None = obj.__dict__.get(self.name)
        return value


@dataclass
class Services:
    """Everything a request handler may need, one per app (``request.app.state.services``).

    The fields are made by :func:`app.main.build_services` (``viewer`` by
    :func:`app.main.create_app`); the :class:`lazy_service` properties below them on
    first use (see the module docstring to add one).
    """

    settings: Settings
    db: Database
    store: SampleStore
    index: SampleIndex
    annotations: AnnotationService
    images: ImageService
    auth: Authenticator
    #: The 3D view's viser server, when the app mounts one: built and set by
    #: :func:`app.main.create_app` (the services never build the viewer), stopped by
    #: :meth:`shutdown`; None without a 3D view.
    viewer: BackgroundWork | None = None
    _lock: threading.RLock = field(default_factory=threading.RLock, init=False, repr=False,
                                   compare=False)

    @lazy_service
    def compare(self) -> CompareService:
        """Alignments for the compare page (cache under ``DATASET/.glassrecon/align-cache``)."""
        from app.services.compare import CompareService

        return CompareService(self.store, self.settings.cache_dir,
                              png_cache_size=self.settings.image_cache_size)

    @lazy_service
    def jobs(self) -> BenchmarkJobs:
        """Background benchmark jobs (state under ``DATASET/.glassrecon/benchmark``)."""
        from app.services.jobs import BenchmarkJobs, sample_statuses

        st = self.settings
        db = self.db
        return BenchmarkJobs(st.dataset, st.cache_dir, depth_scale=st.depth_scale,
                             default_depth_scale=st.default_depth_scale,
                             executor="dask" if st.dask_scheduler else "process",
                             scheduler=st.dask_scheduler,  # serve --scheduler: docs/scale.md
                             statuses_of=lambda: sample_statuses(db))

    @lazy_service
    def masks(self) -> MaskService:
        """Glass mask edits and Segment Anything proposals (crash copies under
        ``DATASET/.glassrecon/mask-pending``)."""
        from app.services.masks import MaskService

        return MaskService(self)

    @lazy_service
    def nav(self) -> NavService:
        """The served sequence's navigation maps and plans (``DATASET/nav/``)."""
        from app.services.nav import NavService

        return NavService(self.settings.dataset)

    @lazy_service
    def suggest(self) -> SuggestService:
        """Suggested frame points and planes per pane (cache under
        ``DATASET/.glassrecon/suggest-cache``)."""
        from app.services.suggest import SuggestService

        return SuggestService(self.store, self.settings.cache_dir)

    @lazy_service
    def probe(self) -> ProbeService:
        """Values under the compare page's cursor (priors read kept in a small LRU)."""
        from app.services.probe import ProbeService

        return ProbeService(self.compare)

    def shutdown(self) -> None:
        """Stop the background work of the services made so far: running benchmark jobs
        (marked cancelled, waited for) and the 3D view's viser server."""
        jobs = Services.jobs.made(self)
        if jobs is not None:
            jobs.shutdown()
        if self.viewer is not None:
            self.viewer.stop()
