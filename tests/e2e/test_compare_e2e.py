"""Compare and benchmark pages in headless Chromium, on a 4-sample 320x240 synthetic dataset.

Own server and browser (module scope), so the other browser tests' shared dataset is
untouched and the benchmark runs on a known set of samples. Screenshots go to
``artifacts/screenshots/compare-*.png`` and ``benchmark-*.png``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.e2e.conftest import SCREENSHOTS, VIEWPORT, chromium, require_browser, serve

pytestmark = pytest.mark.e2e

PRIOR = "synthetic-depth"
STEM = "synth_0001"
W, H = 320, 240


class Server:
    def __init__(self, url: str, root: Path, token: str, app: Any) -> None:
        self.url, self.root, self.token, self.app = url, root, token, app


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    require_browser()
    from app.main import create_app
    from app.services.jobs import BenchmarkJobs, sample_statuses
    from app.services.users import add_user
    from app.settings import Settings
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    root = tmp_path_factory.mktemp("compare-e2e") / "dataset"
    write_synthetic_dataset(root, count=4, seed=0, config=SceneConfig(width=W, height=H))
    repo = Path(__file__).resolve().parents[2]
    app = create_app(Settings(dataset=root, static_dir=repo / "static", index_masks_at_startup=False))
    services = app.state.services
    db = services.db
    services.jobs = BenchmarkJobs(root, services.settings.cache_dir, workers=2,
                                  statuses_of=lambda: sample_statuses(db))
    import sqlalchemy as sa

    from app.models import Sample

    with db.write() as s:  # the benchmark evaluates accepted samples (by default)
        s.execute(sa.update(Sample).values(status="accepted"))
    token = add_user(services.db, "carol", "reviewer")[1]
    with serve(app) as url:
        try:
            yield Server(url, root, token, app)
        finally:
            services.jobs.shutdown()


@pytest.fixture(scope="module")
def page(server: Server) -> Iterator[Any]:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    with chromium() as browser:
        ctx = browser.new_context(viewport=VIEWPORT, base_url=server.url,  # type: ignore[arg-type]
                                  device_scale_factor=1)
        ctx.set_default_timeout(20_000)
        assert ctx.request.post(f"{server.url}/api/login", data={"token": server.token}).ok
        pg = ctx.new_page()
        errors: list[str] = []
        pg.on("pageerror", lambda exc: errors.append(f"pageerror: {exc}"))
        # failed API calls count; a failed static file shows up as "Failed to load resource"
        pg.on("response", lambda r: errors.append(f"HTTP {r.status} {r.url}")
              if r.status >= 400 and "/api/" in r.url else None)
        pg.on("console", lambda msg: errors.append(f"console: {msg.text}")
              if msg.type == "error" and "Failed to load resource" not in msg.text else None)
        pg.js_errors = errors  # type: ignore[attr-defined]
        yield pg


def _shot(page: Any, name: str) -> None:
    page.screenshot(path=str(SCREENSHOTS / name), full_page=True)


def test_compare_page_shows_one_error_map_per_method(page: Any, server: Server) -> None:
    page.goto(f"/compare?stem={STEM}&prior={PRIOR}&methods=global,local,robust")
    page.wait_for_selector("body[data-ready='true']")
    for kind in ("aligned", "error"):
        figs = page.locator(f"#{kind}-tiles figure.tile")
        assert figs.count() == 3
        assert [figs.nth(i).get_attribute("data-method") for i in range(3)] == ["global", "local", "robust"]
    maps = page.locator("#error-tiles img[data-loaded='true']")
    assert maps.count() == 3
    sizes = page.evaluate("() => [...document.querySelectorAll('#error-tiles img')]"
                          ".map(i => [i.naturalWidth, i.naturalHeight])")
    assert sizes == [[W, H]] * 3
    assert page.locator("#input-tiles img[data-loaded='true']").count() == 4  # rgb, raw, gt, prior
    # metrics table: one row per method plus the sensor; a best value marked in each column
    assert page.locator("#metrics-rows tr[data-method]").count() == 3
    assert page.locator("#metrics-rows td.best").count() >= 4
    link = page.locator("#metrics-rows tr[data-method='robust'] a.viewer-link")
    assert link.get_attribute("href") == (f"/viser/?stem={STEM}&prior={PRIOR}&method=robust"
                                          "&space=auto&seed=0&use_mask=false")
    assert page.inner_text("#request-info") == "Seed 0 · glass mask not used (blind, as published)"
    # the colour bars are drawn (not blank)
    for bar in ("depth-bar", "error-bar"):
        assert page.evaluate(f"() => document.getElementById('{bar}').width") > 100
    assert "%" in page.inner_text("#error-bar-label")
    _shot(page, "compare-synth.png")
    # a second visit is served from the cache
    page.reload()
    page.wait_for_selector("body[data-ready='true']")
    assert "3 of 3 from the cache" in page.inner_text("#run-info")
    # a method switched off disappears
    page.uncheck("#methods input[value='global']")
    page.click("#run")
    page.wait_for_selector("body[data-ready='true']")
    assert page.locator("#error-tiles img[data-loaded='true']").count() == 2
    # another prior (disparity: its colour bar runs the other way)
    page.evaluate("() => { document.body.dataset.ready = 'false'; }")
    page.select_option("#prior", "synthetic-disparity")
    page.wait_for_selector("body[data-ready='true']")
    assert "disparity" in page.inner_text("#input-tiles figure[data-kind='prior'] figcaption")
    assert page.locator("#error-tiles img[data-loaded='true']").count() == 2
    assert "prior=synthetic-disparity" in page.url
    _shot(page, "compare-disparity.png")
    assert not page.js_errors, page.js_errors


def test_compare_carries_the_whole_request_and_states_the_mask(page: Any, server: Server) -> None:
    page.goto(f"/compare?stem={STEM}&prior={PRIOR}&methods=global,robust&seed=3&opt.robust.iterations=6")
    page.wait_for_selector("body[data-ready='true']")
    assert page.input_value("#seed") == "3" and not page.is_checked("#use-mask")
    blind = page.inner_text("#metrics-rows tr[data-method='global'] td:nth-child(4)")
    page.evaluate("() => { document.body.dataset.ready = 'false'; }")
    page.check("#use-mask")  # switching the mask on aligns again
    page.wait_for_selector("body[data-ready='true']")
    assert page.inner_text("#request-info").startswith("Seed 3 · glass mask used")
    masked = page.inner_text("#metrics-rows tr[data-method='global'] td:nth-child(4)")
    assert masked != blind
    assert "use_mask=true" in page.url and "seed=3" in page.url and "opt.robust.iterations=6" in page.url
    href = page.get_attribute("#metrics-rows tr[data-method='robust'] a.viewer-link", "href")
    assert href == (f"/viser/?stem={STEM}&prior={PRIOR}&method=robust&space=auto&seed=3"
                    "&use_mask=true&opt.iterations=6")
    assert page.get_attribute("#metrics-rows tr[data-method='global'] a.viewer-link", "href").endswith(
        "method=global&space=auto&seed=3&use_mask=true")
    # the annotation page keeps the request, and its 3D link carries it
    ann = page.get_attribute("#annotate-link", "href")
    assert "use_mask=true" in ann and "method=global" in ann and f"prior={PRIOR}" in ann
    page.goto(ann)
    page.wait_for_selector("#viser-link[href^='/viser/']")
    assert page.get_attribute("#viser-link", "href") == (
        f"/viser/?stem={STEM}&prior={PRIOR}&method=global&space=auto&seed=3&use_mask=true")
    _shot(page, "compare-annotate-link.png")
    page.goto(f"/compare?stem={STEM}&prior={PRIOR}&methods=global,robust&seed=3&use_mask=true")
    page.wait_for_selector("body[data-ready='true']")
    _shot(page, "compare-use-mask.png")
    assert not page.js_errors, page.js_errors


def test_compare_offers_planes_and_marks_its_mask_use(page: Any, server: Server) -> None:
    from glassrecon_core.alignment import MASK_NOTE

    page.goto(f"/compare?stem={STEM}&prior={PRIOR}&methods=robust,planes&opt.planes.min_confidence=0.5")
    page.wait_for_selector("body[data-ready='true']")
    assert "planes †" in page.inner_text("#methods")
    row = page.locator("#metrics-rows tr[data-method='planes']")
    assert "†" in row.locator("td").first.inner_text()
    title = row.locator("td").first.get_attribute("title")
    assert title == "planes: † glass mask used by the pane planes (robust fit blind)"
    assert page.inner_text("#request-info") == (
        f"Seed 0 · glass mask not used (blind, as published) · {MASK_NOTE}")
    assert row.locator("a.viewer-link").get_attribute("href") == (
        f"/viser/?stem={STEM}&prior={PRIOR}&method=planes&space=auto&seed=0&use_mask=false"
        "&opt.min_confidence=0.5")
    assert page.locator("#error-tiles img[data-loaded='true']").count() == 2
    assert not page.js_errors, page.js_errors


REQUEST_JS = """async () => {
  const r = await import('/static/js/request.js');
  const req = r.requestFromParams('stem=s&prior=p&method=local&seed=4&use_mask=true'
                                  + '&opt.iterations=20&opt.det_eps=1e-9');
  return { req, pairs: r.requestPairs(req), url: r.viewerUrl('s', 'p', req),
           page: r.viewerUrlFromPage('s', '?prior=p&method=global'), bare: r.viewerUrlFromPage('s', ''),
           opts: r.methodOptions('opt.robust.iterations=3&opt.robust.polish=ls&opt.x=1'),
           params: r.methodOptionParams({ robust: { polish: 'ls', iterations: 3 } }),
           stmt: [r.maskStatement(false), r.maskStatement(true), r.maskStatement(true, false)],
           stmtPlanes: [r.maskStatement(false, null, 'planes'), r.maskStatement(true, null, 'planes'),
                        r.maskStatement(true, false, 'planes'), r.maskStatement(false, null, 'robust')],
           names: r.METHOD_NAMES, maskMethods: r.MASK_METHODS, note: r.MASK_NOTE,
           planes: r.requestFromParams('method=planes&use_mask=true&opt.min_confidence=0.5') };
}"""


def test_request_module_matches_the_core(page: Any) -> None:
    from app.urls import viewer_link
    from glassrecon_core.alignment.common import MASK_METHODS, MASK_NOTE, METHODS
    from glassrecon_core.alignment.request import AlignRequest, mask_statement

    page.goto("/login")
    out = page.evaluate(REQUEST_JS)
    want = AlignRequest("local", seed=4, use_mask=True, options={"iterations": 20, "det_eps": 1e-9})
    assert AlignRequest.from_dict(out["req"]) == want
    assert AlignRequest.from_query([tuple(p) for p in out["pairs"]]) == want
    assert out["url"].replace("det_eps=1e-9", "det_eps=1e-09") == viewer_link("s", "p", want)
    assert out["page"] == viewer_link("s", "p", AlignRequest("global"))
    assert out["bare"] == "/viser/?stem=s"
    assert out["opts"] == {"robust": {"iterations": 3, "polish": "ls"}}
    assert out["params"] == {"opt.robust.iterations": "3", "opt.robust.polish": "ls"}
    assert out["stmt"] == [mask_statement(False), mask_statement(True), mask_statement(True, False)]
    # planes: a method of the request that always uses the glass mask (marked †)
    assert out["stmtPlanes"] == [mask_statement(False, method="planes"),
                                 mask_statement(True, method="planes"),
                                 mask_statement(True, False, method="planes"),
                                 mask_statement(False, method="robust")]
    assert tuple(out["names"]) == METHODS and set(out["maskMethods"]) == set(MASK_METHODS)
    assert out["note"] == MASK_NOTE
    assert AlignRequest.from_dict(out["planes"]) == AlignRequest(
        "planes", use_mask=True, options={"min_confidence": 0.5})


def test_benchmark_runs_and_fills_the_table(page: Any, server: Server) -> None:
    page.goto(f"/benchmark?prior={PRIOR}")
    page.wait_for_selector("body[data-ready='true']")
    assert page.get_attribute("#download-json", "aria-disabled") == "true"
    page.click("#run")
    page.wait_for_selector("body[data-job-status='running'], body[data-job-status='queued']")
    _shot(page, "benchmark-running.png")
    # the job survives a reload: the page picks its progress up again
    page.reload()
    page.wait_for_selector("body[data-ready='true']")
    page.wait_for_selector("body[data-job-status='done']", timeout=90_000)
    page.wait_for_selector("#table-rows tr[data-method='robust']")
    rows = page.locator("#table-rows tr[data-method]")
    assert rows.count() == 3
    cells = rows.nth(0).locator("td")
    assert cells.count() == 1 + 4 * 2
    assert re.fullmatch(r"0\.\d{3}( ★)?", cells.nth(1).inner_text().strip())
    head = page.inner_text("#table-head")
    assert "All (n=4)" in head and "Glass only" in head
    assert page.locator("#table-rows td.best").count() >= 8
    # numbers equal the job's JSON, which equals the CLI's evaluation
    result = json.loads(page.evaluate("async () => JSON.stringify(await (await fetch("
                                      f"'/api/benchmark/{PRIOR}/result.json')).json())"))
    robust_all = result["methods"]["robust"]["all"]["absrel"]
    assert page.locator("#table-rows tr[data-method='robust'] td").nth(1).inner_text().startswith(
        f"{robust_all:.3f}")
    # scatter: one dot per sample, a diagonal, labelled axes
    assert page.locator("#scatter a.dot").count() == 4
    assert page.locator("#scatter line.diagonal").count() == 1
    labels = page.locator("#scatter text.axis-label").all_text_contents()
    assert any("Local RANSAC" in t and "AbsRel" in t for t in labels)
    assert any("Robust" in t for t in labels)
    assert page.get_attribute("#download-json", "aria-disabled") == "false"
    csv = page.evaluate(f"async () => await (await fetch('/api/benchmark/{PRIOR}/result.csv')).text()")
    assert csv.splitlines()[0].startswith("stem,split,sensor_absrel,method,absrel")
    assert len(csv.splitlines()) == 1 + 4 * 3
    _shot(page, "benchmark-done.png")
    # glass-only metric, log axes: still 4 dots
    page.select_option("#plot-metric", "glass_absrel")
    page.check("#plot-log")
    assert page.locator("#scatter a.dot").count() == 4
    _shot(page, "benchmark-glass-log.png")
    # a dot opens its compare page
    stem = page.locator("#scatter a.dot").first.get_attribute("data-stem")
    page.locator("#scatter a.dot").first.click()
    page.wait_for_url(re.compile(rf"/compare\?stem={stem}&prior={PRIOR}"))
    page.wait_for_selector("body[data-ready='true']")
    assert page.locator("#error-tiles img[data-loaded='true']").count() == 3
    assert not page.js_errors, page.js_errors


HELPERS = """async () => {
  const c = await import('/static/js/compare.js');
  const b = await import('/static/js/benchmark.js');
  const cols = [{ key: 'a', get: (r) => r.a, lower: true }, { key: 'd', get: (r) => r.d, lower: false },
                { key: 'one', get: (r) => r.one, lower: true }];
  const best = c.bestValues([{ a: 0.0304, d: 0.9, one: 1 }, { a: 0.0296, d: 0.95, one: null },
                             { a: 0.05, d: null, one: null }], cols);
  const lin = b.axis([0.021, 0.048], { log: false, isDelta: false });
  const log = b.axis([0.012, 0.3], { log: true, isDelta: false });
  const del = b.axis([0.93, 0.999], { log: false, isDelta: true });
  const res = { rows: [
    { stem: 's1', split: 'easy', method: 'local', absrel: 0.1 },
    { stem: 's1', split: 'easy', method: 'robust', absrel: 0.05 },
    { stem: 's2', split: 'hard', method: 'local', absrel: 0.2 },
    { stem: 's2', split: 'hard', method: 'global', absrel: 0.3 } ] };
  return { best: Object.fromEntries(best), lin: [lin.lo, lin.hi, lin.ticks], log: [log.lo, log.hi],
           del: [del.lo, del.hi], pts: b.pointsOf(res, 'local', 'robust', 'absrel'),
           fmt: [c.fmt.rel(0.12345), c.fmt.rel(null), c.fmt.pct(0.5), c.fmt.ms(0.0123)] };
}"""


def test_page_helpers(page: Any) -> None:
    page.goto("/login")
    out = page.evaluate(HELPERS)
    # as printed (3 decimals), like the CLI: 0.0304 -> 0.030 and 0.0296 -> 0.030 tie
    assert out["best"] == {"a": "0.030", "d": "0.950"}  # "one" has a single value: no best
    lo, hi, ticks = out["lin"]
    assert lo == 0 and hi >= 0.048 and ticks[0] == 0 and ticks[-1] == hi and len(ticks) >= 4
    assert out["log"] == [0.01, 1]
    assert 0.9 <= out["del"][0] < 0.93 and out["del"][1] == 1
    assert out["pts"] == [{"stem": "s1", "split": "easy", "x": 0.1, "y": 0.05}]
    assert out["fmt"] == ["0.123", "—", "50.0 %", "12.3 ms"]
