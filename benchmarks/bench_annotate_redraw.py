"""Annotate page redraw: the polygon edit + full redraw of test_masks_e2e.py, baseline page
and current page side by side in one process and one Chromium.

Run:  .venv/bin/python benchmarks/bench_annotate_redraw.py --baseline-static /tmp/pristine/static
      [--rounds 6 --iterations 40]

Two servers on two copies of one synthetic dataset (1280x1024, 10 eight-sided panes, as in
``tests/e2e/test_masks_e2e.py::test_polygon_redraw_at_1280x1024_with_10_panes``): one serves
``--baseline-static`` (e.g. the static/ folder of a clone of main), the other this tree's
static/. Each round opens both pages (alternating which goes first) at 1280x800, selects pane
1 with the polygon tool, and times ``--iterations`` vertex edits each followed by a full
redraw forced to rasterise (one pixel read back), and the drawing of a real 30-step vertex
drag. Reported per side: the median over all iterations, the median of the rounds' medians,
the 90th percentile and the worst iteration. The machine's other load hits both sides alike.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from contextlib import ExitStack
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

LOOP = """([n]) => {
  const g = window.glassrecon, m = g.masks.model, v = g.view; const out = [];
  for (let i = 0; i < n; i++) {
    const t = performance.now();
    const e = m.get(1); const verts = e.polygons[0].slice();
    verts[3] = [verts[3][0] + (i % 2 ? -1 : 1), verts[3][1]];
    m.setPolygonLive(1, 0, verts); v.render(); v.ctx.getImageData(0, 0, 1, 1);
    out.push(performance.now() - t);
  }
  return out;
}"""

TIME_RENDER = """() => {
  const v = window.glassrecon.view; const orig = v.render.bind(v);
  window.__redraws = [];
  v.render = () => { const t = performance.now(); orig(); window.__redraws.push(performance.now() - t); };
}"""


def _dataset(root: Path) -> None:
    import cv2

    from glassrecon_core.io import dataset
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    write_synthetic_dataset(root, count=1, seed=1, config=SceneConfig(width=640, height=512), unmasked=1)
    stem = "synth_0000"
    p = dataset.sample_paths(root, stem)
    for path in (p.rgb, p.sensor_depth):
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        cv2.imwrite(str(path), cv2.resize(img, (1280, 1024), interpolation=cv2.INTER_NEAREST))
    intr = json.loads(p.intrinsics.read_text())
    intr.update(fx=intr["fx"] * 2, fy=intr["fy"] * 2, cx=intr["cx"] * 2 + 0.5, cy=intr["cy"] * 2 + 0.5,
                width=1280, height=1024)
    p.intrinsics.write_text(json.dumps(intr))


def _panes() -> list[dict[str, Any]]:
    shape = [(0, 0), (100, -10), (200, 0), (210, 200), (200, 400), (100, 410), (0, 400), (-10, 200)]
    panes = []
    for k in range(10):
        x0, y0 = 40 + (k % 5) * 245, 60 + (k // 5) * 470
        panes.append({"id": k + 1, "polygons": [[[x0 + dx, y0 + dy] for dx, dy in shape]]})
    return panes


def _api(url: str, token: str, method: str, path: str, body: Any = None) -> Any:
    import urllib.request

    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url + path, data=data, method=method, headers={
        "Authorization": f"Bearer {token}", "Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=60) as resp:
        return json.loads(resp.read() or b"null")


def _server(stack: ExitStack, root: Path, static: Path) -> tuple[str, str]:
    from app.main import create_app
    from app.services.users import add_user
    from app.settings import Settings
    from tests.e2e.conftest import serve

    app = create_app(Settings(dataset=root, static_dir=static, index_masks_at_startup=False,
                              max_body_bytes=8 * 1_048_576))
    db = app.state.services.db
    stack.callback(db.dispose)
    token = add_user(db, "ann", "annotator")[1]
    url = stack.enter_context(serve(app))
    ann = _api(url, token, "GET", "/api/samples/synth_0000/annotation")
    _api(url, token, "PUT", "/api/samples/synth_0000/mask",
         {"version": ann["version"], "instances": _panes()})
    return url, token


def _measure(browser: Any, url: str, token: str, iterations: int) -> tuple[list[float], list[float]]:
    ctx = browser.new_context(viewport={"width": 1280, "height": 800}, base_url=url, device_scale_factor=1)
    try:
        assert ctx.request.post(f"{url}/api/login", data={"token": token}).ok
        page = ctx.new_page()
        page.goto("/annotate/synth_0000")
        page.wait_for_selector("body[data-ready='true']", timeout=60_000)
        page.keyboard.press("1")
        page.keyboard.press("g")
        page.evaluate(TIME_RENDER)
        x0, y0 = page.evaluate("() => window.glassrecon.masks.model.get(1).polygons[0][2]")
        a = page.evaluate("([u, v]) => window.glassrecon.view.clientPoint(u, v)", [x0, y0])
        b = page.evaluate("([u, v]) => window.glassrecon.view.clientPoint(u, v)", [x0 + 60, y0 + 40])
        page.mouse.move(a["x"], a["y"])
        page.mouse.down()
        page.mouse.move(b["x"], b["y"], steps=30)
        page.mouse.up()
        drag = list(page.evaluate("() => window.__redraws"))
        page.keyboard.press("Control+z")
        loop = list(page.evaluate(LOOP, [iterations]))
        return loop, drag
    finally:
        ctx.close()


def _summary(loops: list[list[float]], drags: list[list[float]]) -> dict[str, float]:
    flat = sorted(x for r in loops for x in r)
    dflat = [x for r in drags for x in r]
    return {"median_ms": statistics.median(flat),
            "median_of_round_medians_ms": statistics.median(statistics.median(r) for r in loops),
            "p90_ms": flat[int(0.9 * len(flat))], "worst_ms": flat[-1],
            "drag_median_ms": statistics.median(dflat), "drag_worst_ms": max(dflat)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline-static", type=Path, required=True, help="static/ folder of the baseline page")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--iterations", type=int, default=40)
    args = ap.parse_args()
    from tests.e2e.conftest import chromium, require_browser

    require_browser()
    sides = {"baseline": args.baseline_static.resolve(), "current": REPO / "static"}
    loops: dict[str, list[list[float]]] = {k: [] for k in sides}
    drags: dict[str, list[list[float]]] = {k: [] for k in sides}
    with tempfile.TemporaryDirectory() as tmp, ExitStack() as stack:
        servers = {}
        for name, static in sides.items():
            root = Path(tmp) / name
            _dataset(root)
            servers[name] = _server(stack, root, static)
        browser = stack.enter_context(chromium())
        for r in range(args.rounds):
            order = list(sides) if r % 2 == 0 else list(reversed(sides))
            for name in order:
                loop, drag = _measure(browser, *servers[name], args.iterations)
                loops[name].append(loop)
                drags[name].append(drag)
    out = {name: _summary(loops[name], drags[name]) for name in sides}
    print(f"annotate polygon edit + rasterised redraw, 1280x1024, 10 panes, {args.rounds} rounds x "  # noqa: T201
          f"{args.iterations} iterations each side")
    head = ["median", "med/round", "p90", "worst", "drag med", "drag worst"]
    print(f"{'':10s} " + " ".join(f"{h:>10s}" for h in head))  # noqa: T201
    for name, s in out.items():
        cols = [s["median_ms"], s["median_of_round_medians_ms"], s["p90_ms"], s["worst_ms"],
                s["drag_median_ms"], s["drag_worst_ms"]]
        print(f"{name:10s} " + " ".join(f"{c:10.2f}" for c in cols))  # noqa: T201
    print(json.dumps(out))  # noqa: T201
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
