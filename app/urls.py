"""The links the app puts in its answers, built from the routes' names.

A service that links to another resource (a sample's images and endpoints, the compare
answer's PNGs and 3D view, a benchmark's result files, a navigation map's files) takes
the link from here, and this module takes it from the route itself: :func:`path_for` is
Starlette's ``url_path_for`` on the route's name (its endpoint function's name) over the
route table :func:`app.main.create_app` gives it (:func:`use_routes` with
:func:`app.routes.route_table`: the routers of :data:`app.routes.ROUTERS` and the 3D
view's). This module imports no route module: the routes are above the services, which
link through here. So each path is written once, in its route's decorator; a moved route
moves its links, and a renamed one fails ``tests/app/test_urls.py``, which follows every
link of every answer. A service used without an app (a script, a test) calls
``urls.use_routes(app.routes.route_table())`` first.

Paths are relative to the app's root, as the pages fetch them. Path parameters are sample
stems, prior, method and map names, which the services have validated (letters, digits,
``._-``): they need no escaping. Query values are escaped (``quote``, nothing kept).
"""

from __future__ import annotations

import threading
from collections.abc import Iterable
from typing import TYPE_CHECKING, Literal
from urllib.parse import quote

from starlette.routing import BaseRoute, Router

if TYPE_CHECKING:
    from glassrecon_core.alignment.request import AlignRequest

__all__ = [
    "Query",
    "aligned_png",
    "benchmark_result",
    "depth_png",
    "nav_compare",
    "nav_file",
    "nav_frame",
    "path_for",
    "sample_link",
    "use_routes",
    "viewer_link",
]

#: Query parameters: (name, value) pairs, in order, escaped by the builders.
Query = Iterable[tuple[str, str]]
#: The per-sample endpoints of :func:`sample_link`, by route name.
SampleRoute = Literal["sample_detail", "rgb", "mask", "sensor_depth", "get_annotation",
                      "fit", "review", "sample_reviews", "sample_history", "align_sample"]


#: The route table (:func:`use_routes`); None until an app is made.
_table: Router | None = None
_table_lock = threading.Lock()


def use_routes(routes: Iterable[BaseRoute]) -> None:
    """Build links from ``routes`` (``create_app`` gives the app's route table). Every app
    of a process has the same routes, so a second call adds the routes of names not seen
    yet and keeps the others: links never depend on which app was made last."""
    global _table
    with _table_lock:
        have = list(_table.routes) if _table is not None else []
        names = {getattr(r, "name", None) for r in have}
        table = Router()
        table.routes.extend([*have, *(r for r in routes if getattr(r, "name", None) not in names)])
        _table = table


def _routes() -> Router:
    table = _table
    if table is None:
        raise RuntimeError("no route table for the links: app.main.create_app gives it "
                           "(or urls.use_routes(app.routes.route_table()))")
    return table


def _query(query: Query | None) -> str:
    pairs = [f"{quote(k, safe='')}={quote(v, safe='')}" for k, v in query or ()]
    return "?" + "&".join(pairs) if pairs else ""


def path_for(route: str, /, *, query: Query | None = None, **params: str) -> str:
    """The path of the route named ``route`` with path parameters ``params``, plus
    ``query``. starlette's NoMatchFound when no route has that name and parameters."""
    return str(_routes().url_path_for(route, **params)) + _query(query)


def sample_link(route: SampleRoute, stem: str, *, query: Query | None = None) -> str:
    """An endpoint of sample ``stem`` (``/api/samples/STEM/...``), by route name."""
    return path_for(route, stem=stem, query=query)


def depth_png(stem: str, kind: str, *, query: Query | None = None) -> str:
    """The colour-mapped depth image ``kind`` (raw, gt, completed, prior-NAME) of ``stem``."""
    return path_for("depth", stem=stem, kind=kind, query=query)


def aligned_png(stem: str, prior: str, method: str, image: Literal["depth", "error"], *,
                query: Query | None = None) -> str:
    """The aligned-depth or error-map PNG of ``stem``'s prior ``prior`` aligned by ``method``
    (the rest of the request, and the colour range, in ``query``)."""
    route = "aligned_depth_png" if image == "depth" else "error_map_png"
    return path_for(route, stem=stem, prior=prior, method=method, query=query)


def benchmark_result(prior: str, fmt: Literal["json", "csv"]) -> str:
    """The last completed benchmark result of ``prior``, as JSON or CSV."""
    return path_for("benchmark_result" if fmt == "json" else "benchmark_csv", prior=prior)


def nav_file(name: str, file: str) -> str:
    """File ``file`` (map.png, path.json, ...) of navigation map ``name``."""
    return path_for("nav_file", name=name, file=file)


def nav_frame(stem: str, image: str) -> str:
    """Colour map ``image`` (depth.png, uncertainty.png) of frame ``stem`` on the nav page."""
    return path_for("nav_frame", stem=stem, image=image)


def nav_compare() -> str:
    """The side-by-side PNG of the navigation maps."""
    return path_for("nav_compare")


def viewer_link(stem: str, prior: str, request: AlignRequest) -> str:
    """The 3D view of ``stem`` with prior ``prior`` aligned as ``request`` says: the deep
    link ``/viser/?stem=S&prior=P&`` + :meth:`~glassrecon_core.alignment.request.AlignRequest.query_string`
    (which the viewer redirects to its path form and parses back into the same request)."""
    return (f"{path_for('viewer_page')}?stem={quote(stem, safe='')}&prior={quote(prior, safe='')}&"
            f"{request.query_string()}")
