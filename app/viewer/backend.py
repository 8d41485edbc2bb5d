"""What the 3D view needs from the rest of the app, as one small interface.

:class:`ViewerBackend` is all the viewer server calls: the samples and their status,
decoded samples, priors, the current role of a user and the review use case.
:class:`ServicesBackend` implements it over the annotation server's
:class:`~app.services.Services` (its sample store, database and review service), so the
3D view and the REST API see the same data and enforce the same rules.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol

from app.auth import REVIEW
from app.services import Services
from app.services.users import UserInfo
from glassrecon_core.errors import DatasetError
from glassrecon_core.io import dataset

from .scene import PriorInput

__all__ = ["REVIEW_ROLES", "SampleInfo", "ServicesBackend", "ViewerBackend"]

#: Roles that may accept or reject a sample (the REST API's own rule, app.auth.REVIEW).
REVIEW_ROLES: tuple[str, ...] = REVIEW


@dataclass(frozen=True)
class SampleInfo:
    """A sample as listed: its stem, workflow status and annotation version."""

    stem: str
    status: str
    version: int


class ViewerBackend(Protocol):
    """The calls the viewer server makes (see the module docstring)."""

    def samples(self) -> list[SampleInfo]: ...

    def sample_info(self, stem: str) -> SampleInfo | None: ...

    def load(self, stem: str) -> dataset.Sample: ...

    def priors(self) -> list[str]: ...

    def load_prior(self, stem: str, name: str) -> PriorInput | None: ...

    def current_user(self, user: UserInfo) -> UserInfo | None: ...

    def review(
        self,
        stem: str,
        *,
        decision: Literal["accept", "reject"],
        reason: str | None,
        comment: str | None,
        version: int | None,
        user: UserInfo,
    ) -> dict[str, Any]: ...


class ServicesBackend:
    """:class:`ViewerBackend` over the app's services (thread-safe as they are)."""

    #: At most this many samples are offered in the sample selector.
    max_listed = 2000

    def __init__(self, services: Services) -> None:
        self.services = services
        self.root: Path = services.settings.dataset

    def samples(self) -> list[SampleInfo]:
        from app.services.catalog import list_samples

        self.services.index.maybe_refresh()
        page = list_samples(self.services.db, limit=self.max_listed)
        return [SampleInfo(i["stem"], i["status"], int(i["version"])) for i in page["items"]]

    def sample_info(self, stem: str) -> SampleInfo | None:
        from app.errors import AppError
        from app.services.samples import get_sample_row

        try:
            with self.services.db.read() as s:
                row = get_sample_row(s, stem)
                return SampleInfo(row.stem, row.status, int(row.version))
        except AppError:
            return None

    def load(self, stem: str) -> dataset.Sample:
        return self.services.store.load(stem).sample

    def priors(self) -> list[str]:
        return dataset.list_priors(self.root)

    def load_prior(self, stem: str, name: str) -> PriorInput | None:
        try:
            info = dataset.read_prior_info(self.root, name)
            values = dataset.read_prior(self.root, name, stem)
        except DatasetError:
            return None
        return PriorInput(name=name, values=values, space=info.space, metric=info.metric)

    def current_user(self, user: UserInfo) -> UserInfo | None:
        """The user as the database has them now (role changes and disabling count at
        once), or None when gone or disabled."""
        from app.errors import AppError
        from app.services.users import get_user

        try:
            now = get_user(self.services.db, user.name)
        except AppError:
            return None
        return now if now.active and now.id == user.id else None

    def review(
        self,
        stem: str,
        *,
        decision: Literal["accept", "reject"],
        reason: str | None,
        comment: str | None,
        version: int | None,
        user: UserInfo,
    ) -> dict[str, Any]:
        from app.services.reviews import review

        return review(self.services.db, stem, decision=decision, reason=reason, comment=comment,
                      version=version, user=user)
