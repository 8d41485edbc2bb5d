"""The 3D view: viser inside the app's process, reached through ``/viser`` on the app's
own port (see :mod:`app.viewer.relay` for the flow, :mod:`app.viewer.server` for the
sessions and :mod:`app.viewer.scene` for what is drawn). docs/viewer.md explains it all.

:func:`app.main.create_app` builds the :class:`ViewerServer` over the app's services
(:class:`~app.viewer.backend.ServicesBackend`) and ``mount_viewer(app, viewer)`` adds it to
the app; the services only stop it (``Services.viewer``). Importing this package does not
import viser; the viser server starts on the first connection.
"""

from __future__ import annotations

from .relay import PREFIX, mount_viewer, viewer_of
from .server import ViewerServer

__all__ = ["PREFIX", "ViewerServer", "mount_viewer", "viewer_of"]
