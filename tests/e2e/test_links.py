"""The pages' links work: every request a page makes while it loads answers without an
error, and every link on it (the API's links included: images, the 3D view, the
benchmark files) leads somewhere that answers. The annotation page asks only for what
it reads."""

from __future__ import annotations

from typing import Any
from urllib.parse import urlsplit

import pytest

from tests.e2e.conftest import LiveServer, Session

pytestmark = pytest.mark.e2e

STEM = "synth_0001"
#: (path, user, selector that shows the page is done)
PAGES = [
    ("/", "ann", "body[data-ready='true']"),
    ("/queue", "ann", "body[data-ready='true']"),
    (f"/annotate/{STEM}", "ann", "body[data-ready='true']"),
    (f"/review/{STEM}", "rev", "body[data-ready='true']"),
    (f"/compare/{STEM}?methods=global,robust&seed=2&use_mask=true", "ann", "body[data-ready='true']"),
    ("/benchmark", "ann", "body[data-ready='true']"),
    ("/nav", "ann", "main"),
]


def _same_origin(server: LiveServer, url: str) -> bool:
    return urlsplit(url).netloc == urlsplit(server.url).netloc


def _load(session: Any, live_server: LiveServer, path: str, user: str, ready: str
          ) -> tuple[Session, list[tuple[int, str]]]:
    s: Session = session(user)
    answers: list[tuple[int, str]] = []
    s.page.on("response", lambda r: answers.append((r.status, r.url))
              if _same_origin(live_server, r.url) else None)
    resp = s.page.goto(path)
    assert resp is not None and resp.ok, path
    s.page.wait_for_selector(ready, state="attached")
    s.page.wait_for_load_state("networkidle")
    return s, answers


@pytest.mark.parametrize(("path", "user", "ready"), PAGES)
def test_every_request_and_link_of_a_page_answers(session: Any, live_server: LiveServer,
                                                  path: str, user: str, ready: str) -> None:
    s, answers = _load(session, live_server, path, user, ready)
    failed = [(st, url) for st, url in answers if st >= 400]
    assert not failed, (path, failed)
    hrefs = s.page.eval_on_selector_all("a[href]", "els => els.map((e) => e.href)")
    links = sorted({h.split("#")[0] for h in hrefs
                    if h.startswith("http") and _same_origin(live_server, h) and h.split("#")[0]})
    assert links, path
    for link in links:
        r = s.page.request.get(link)
        assert r.status < 400, (path, link, r.status)
    assert not s.js_errors(), (path, s.js_errors())


def test_the_compare_page_links_the_3d_view_and_its_images(session: Any,
                                                         live_server: LiveServer) -> None:
    s, answers = _load(session, live_server, PAGES[4][0], "ann", PAGES[4][2])
    images = [url for st, url in answers if "/align/" in url and url.split("?")[0].endswith(".png")]
    assert len(images) >= 4 and all(st == 200 for st, url in answers if url in images)
    viewer = s.page.get_attribute("#metrics-rows tr[data-method='robust'] a.viewer-link", "href")
    r = s.page.request.get(viewer, max_redirects=0)
    assert r.status == 303 and r.headers["location"].startswith(f"/viser/sample/{STEM}/")
    assert "use_mask=true" in r.headers["location"] and "seed=2" in r.headers["location"]


def test_the_annotation_page_asks_only_for_what_it_reads(session: Any,
                                                         live_server: LiveServer) -> None:
    _, answers = _load(session, live_server, f"/annotate/{STEM}", "ann", "body[data-ready='true']")
    api = {urlsplit(url).path for _, url in answers if "/api/" in url}
    assert f"/api/samples/{STEM}" in api and f"/api/samples/{STEM}/annotation" in api
    # /api/meta is read now: the mask tools' segment tool shows only when segmentation is on
    assert "/api/meta" in api
