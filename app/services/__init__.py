"""Services: the app's use cases over the database and the dataset folder.

Route handlers call one service function each; services raise :mod:`app.errors`
exceptions (or core GlassReconErrors), never HTTP objects. :class:`Services` bundles the
instances one server process shares (built by :func:`app.main.create_app`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from app.auth import Authenticator
    from app.db import Database
    from app.services.annotations import AnnotationService
    from app.services.images import ImageService
    from app.services.samples import SampleIndex, SampleStore
    from app.settings import Settings

__all__ = ["Services"]


@dataclass
class Services:
    """Everything a request handler may need, one per app (``request.app.state.services``).

    Later features (the 3D view, the compare page) add their own service objects to
    ``extra`` under a name of their choice.
    """

    settings: Settings
    db: Database
    store: SampleStore
    index: SampleIndex
    annotations: AnnotationService
    images: ImageService
    auth: Authenticator
    extra: dict[str, Any] = field(default_factory=dict)
