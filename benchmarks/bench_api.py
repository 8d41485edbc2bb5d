"""Latency of the annotation server's API: POST /fit (target p95 < 30 ms at 640x480),
PUT /annotation, the image endpoints (rendered and 304), and the sample list.

    python benchmarks/bench_api.py [--n 200] [--size 640x480] [--server]

Default: in-process (FastAPI TestClient: the whole ASGI stack, auth and JSON included,
no sockets). ``--server``: the real ``glassrecon serve`` process over HTTP on 127.0.0.1.
Prints p50/p95/max per endpoint, in milliseconds.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any


def _percentiles(ms: list[float]) -> tuple[float, float, float]:
    ms = sorted(ms)
    p95 = ms[min(len(ms) - 1, int(round(0.95 * (len(ms) - 1))))]
    return statistics.median(ms), p95, ms[-1]


def _time(fn: Callable[[], Any], n: int, warmup: int = 5) -> list[float]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t) * 1000.0)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="requests per endpoint")
    ap.add_argument("--size", default="640x480", help="image size WxH of the synthetic samples")
    ap.add_argument("--server", action="store_true", help="measure the real server over HTTP")
    args = ap.parse_args()
    w, h = (int(x) for x in args.size.lower().split("x"))
    warnings.simplefilter("ignore")

    from app.db import open_database
    from app.services.users import add_user
    from app.settings import default_db_url
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    tmp = Path(tempfile.mkdtemp(prefix="bench_api_"))
    root = tmp / "dataset"
    stems = write_synthetic_dataset(root, count=6, seed=1, config=SceneConfig(width=w, height=h))
    db = open_database(default_db_url(root))
    token = add_user(db, "bench", "admin")[1]
    db.dispose()
    headers = {"Authorization": f"Bearer {token}"}

    proc = None
    if args.server:
        import httpx

        env = {**os.environ, "GLASSRECON_IMAGE_CACHE_SIZE": "0"}  # render every PNG
        proc = subprocess.Popen([sys.executable, "-m", "app", "serve", str(root), "--port", "0",
                                 "--log-level", "warning"], stdout=subprocess.PIPE, text=True,
                                env=env)
        assert proc.stdout is not None
        m = re.search(r"at (http://[^ ]+/)", proc.stdout.readline())
        assert m, "server did not start"
        client: Any = httpx.Client(base_url=m.group(1), headers=headers, timeout=30)
        for _ in range(100):
            try:
                client.get("/api/me")
                break
            except httpx.HTTPError:
                time.sleep(0.1)
        mode = "real server over HTTP (uvicorn, 127.0.0.1, image cache off)"
    else:
        from fastapi.testclient import TestClient

        from app.main import create_app

        client = TestClient(create_app(dataset=root, image_cache_size=0), headers=headers)
        mode = "in-process (TestClient, image cache off: every PNG rendered)"

    anns = {s: client.get(f"/api/samples/{s}/annotation").json() for s in stems}
    stem = max(stems, key=lambda s: (len(anns[s]["instances"]), s))  # the most panes
    base = f"/api/samples/{stem}"
    ann = anns[stem]
    items = [{"mask_id": i["mask_id"], "points": i["points"]} for i in ann["instances"]]
    npts = sum(len(i["points"]) for i in items)
    state = {"version": ann["version"]}

    def put() -> None:
        r = client.put(f"{base}/annotation", json={"version": state["version"], "instances": items})
        assert r.status_code == 200, r.text
        state["version"] = r.json()["version"]

    def get(path: str, **kw: Any) -> Callable[[], None]:
        def fn() -> None:
            r = client.get(path, **kw)
            assert r.status_code in (200, 304), (path, r.status_code, r.text[:200])
        return fn

    etag = client.get(f"{base}/depth/raw.png").headers["etag"]
    cases: list[tuple[str, Callable[[], None], int]] = [
        (f"POST /fit ({len(items)} instances, {npts} points)",
         lambda: client.post(f"{base}/fit", json={"instances": items}).raise_for_status(), args.n),
        ("PUT /annotation (fit + GT + fsync)", put, max(20, args.n // 5)),
        ("GET /rgb.png", get(f"{base}/rgb.png"), args.n),
        ("GET /mask.png", get(f"{base}/mask.png"), args.n),
        ("GET /depth/raw.png (rendered)", get(f"{base}/depth/raw.png"), args.n),
        ("GET /depth/gt.png (rendered)", get(f"{base}/depth/gt.png"), args.n),
        ("GET /depth/prior-synthetic-disparity.png", get(f"{base}/depth/prior-synthetic-disparity.png"),
         args.n),
        ("GET /depth/raw.png (If-None-Match: 304)",
         get(f"{base}/depth/raw.png", headers={"If-None-Match": etag}), args.n),
        ("GET /api/samples", get("/api/samples"), args.n),
    ]
    print(f"bench_api: {w}x{h}, {mode}, n={args.n}")
    print(f"{'endpoint':58s} {'p50 ms':>8s} {'p95 ms':>8s} {'max ms':>8s}")
    results = {}
    for name, fn, n in cases:
        p50, p95, mx = _percentiles(_time(fn, n))
        results[name] = p95
        print(f"{name:58s} {p50:8.2f} {p95:8.2f} {mx:8.2f}")
    fit_p95 = next(v for k, v in results.items() if k.startswith("POST /fit"))
    print(f"POST /fit p95 {fit_p95:.1f} ms: {'meets' if fit_p95 < 30 else 'MISSES'} the 30 ms target")
    if proc is not None:
        client.close()
        proc.terminate()
        proc.wait(10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
