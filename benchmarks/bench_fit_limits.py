"""Worst-case cost of one POST /fit within the server's work bounds (max_instances,
max_points_per_instance, max_points_total; see GET /api/meta), and of six at once.

    python benchmarks/bench_fit_limits.py [--size 640x480] [--n 5]

In-process (FastAPI TestClient: auth, JSON, validation and the fit). The most expensive
requests are hull-matched instances (``mask_id`` null) whose points spread over the
whole image: each fits on a window as large as the image. Prints CPU and wall time per
request shape (max over ``--n`` runs), then the wall time of six worst-case requests
sent at once from six threads, and what the old bounds (255 instances x 512 points)
allowed.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np


def _items(n: int, points: int, w: int, h: int, *, spread: bool, seed: int) -> list[dict[str, Any]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        if spread:
            pts = np.c_[rng.uniform(0, w - 1, points), rng.uniform(0, h - 1, points)]
        else:
            cu, cv = rng.uniform(0.2 * w, 0.8 * w), rng.uniform(0.2 * h, 0.8 * h)
            pts = np.c_[cu + rng.uniform(-0.05 * w, 0.05 * w, points),
                        cv + rng.uniform(-0.05 * h, 0.05 * h, points)]
        out.append({"mask_id": None, "points": np.round(pts, 1).tolist()})
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="640x480", help="image size WxH of the synthetic samples")
    ap.add_argument("--n", type=int, default=5, help="runs per request shape (max reported)")
    args = ap.parse_args()
    w, h = (int(x) for x in args.size.lower().split("x"))
    warnings.simplefilter("ignore")

    from fastapi.testclient import TestClient

    from app.db import open_database
    from app.main import create_app
    from app.services.users import add_user
    from app.settings import default_db_url
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    root = Path(tempfile.mkdtemp(prefix="bench_fit_limits_")) / "dataset"
    stems = write_synthetic_dataset(root, count=4, seed=3, config=SceneConfig(width=w, height=h))
    db = open_database(default_db_url(root))
    token = add_user(db, "bench", "admin")[1]
    db.dispose()
    client = TestClient(create_app(dataset=root, index_masks_at_startup=False),
                        headers={"Authorization": f"Bearer {token}"})
    limits = client.get("/api/meta").json()["limits"]
    n_max, p_max, total = (limits["max_instances"], limits["max_points_per_instance"],
                           limits["max_points_total"])
    counts = {s: len(client.get(f"/api/samples/{s}").json()["instances"]) for s in stems}
    stem = max(stems, key=lambda s: (counts[s], s))
    url = f"/api/samples/{stem}/fit"

    def fit(items: list[dict[str, Any]]) -> tuple[float, float]:
        c0, t0 = time.process_time(), time.perf_counter()
        r = client.post(url, json={"instances": items})
        assert r.status_code == 200, r.text[:300]
        return time.process_time() - c0, time.perf_counter() - t0

    shapes = [
        ("typical: 4 panes x 6 points, local", 4, 6, False),
        (f"{n_max} instances x {total // n_max} points, local", n_max, total // n_max, False),
        (f"{n_max} instances x {total // n_max} points, spread", n_max, total // n_max, True),
        (f"{total // p_max} instances x {p_max} points, spread", total // p_max, p_max, True),
        (f"{n_max} instances x 3 points, spread", n_max, 3, True),
    ]
    print(f"bench_fit_limits: {w}x{h}, sample {stem} ({counts[stem]} panes), limits "
          f"{n_max} instances, {p_max} points each, {total} in all; max of {args.n} runs")
    print(f"{'request':48s} {'cpu ms':>8s} {'wall ms':>8s}")
    worst: tuple[float, list[dict[str, Any]]] = (0.0, [])
    fit(_items(2, 4, w, h, spread=False, seed=0))  # warm the sample cache
    for name, n, p, spread in shapes:
        runs = [fit(_items(n, p, w, h, spread=spread, seed=k)) for k in range(args.n)]
        cpu, wall = max(r[0] for r in runs), max(r[1] for r in runs)
        print(f"{name:48s} {cpu * 1000:8.0f} {wall * 1000:8.0f}")
        if cpu > worst[0]:
            worst = (cpu, _items(n, p, w, h, spread=spread, seed=0))
    t0 = time.perf_counter()
    with ThreadPoolExecutor(6) as pool:
        list(pool.map(lambda _k: fit(worst[1]), range(6)))
    print(f"six worst-case requests at once: {(time.perf_counter() - t0) * 1000:.0f} ms wall")
    old = _items(120, 512, w, h, spread=True, seed=0)
    r = client.post(url, json={"instances": old})
    print(f"120 instances x 512 points, now: {r.status_code} {r.json().get('detail', '')}")
    client.close()
    # the same request where the old bounds (255 instances, 512 points each) still hold
    client = TestClient(create_app(dataset=root, index_masks_at_startup=False, max_instances=255,
                                   max_points_per_instance=512, max_points_total=65536),
                        headers={"Authorization": f"Bearer {token}"})
    fit(_items(2, 4, w, h, spread=False, seed=0))
    cpu, wall = fit(old)
    print(f"120 instances x 512 points under the old bounds: {cpu * 1000:.0f} ms cpu, "
          f"{wall * 1000:.0f} ms wall")
    client.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
