"""POST /api/samples/{stem}/align through the whole app (TestClient), 640x480: the
latency of an uncached request (every method computed: a new seed each time) and of a
cached one (the same request again), and how often one request checks the stem and reads
the sample, its GT and the prior (issue 25: parsed once, read once).

    python benchmarks/bench_compare_once.py [--n 30] [--methods global,local,robust]

Prints median and worst case in milliseconds, and the counts of the last uncached request.
Run it in two checkouts to compare two versions (the counts need no baseline).
"""

from __future__ import annotations

import argparse
import re
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient

from app.main import create_app
from app.services.samples import SampleStore
from app.services.users import add_user
from glassrecon_core.io import dataset
from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset


class _Count:
    def __init__(self, real: re.Pattern[str]) -> None:
        self.real, self.n = real, 0

    def fullmatch(self, text: str) -> Any:
        self.n += 1
        return self.real.fullmatch(text)


def _wrap(obj: Any, name: str, counts: dict[str, int]) -> None:
    real = getattr(obj, name)

    def wrapper(*a: Any, **k: Any) -> Any:
        counts[name] += 1
        return real(*a, **k)

    setattr(obj, name, wrapper)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--methods", default="global,local,robust")
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp()) / "ds"
    write_synthetic_dataset(root, count=1, seed=0, config=SceneConfig(width=640, height=480))
    app = create_app(dataset=root, reindex_interval_s=0, viewer_enabled=False)
    _, token = add_user(app.state.services.db, "bench", "annotator")
    headers = {"Authorization": f"Bearer {token}"}
    methods = args.methods.split(",")
    opts = {"local": {"iterations": 8}, "robust": {"iterations": 8}}

    def post(seed: int) -> None:
        r = client.post("/api/samples/synth_0000/align", headers=headers,
                        json={"prior": "synthetic-depth", "methods": methods, "seed": seed,
                              "options": {m: o for m, o in opts.items() if m in methods}})
        assert r.status_code == 200, r.text

    with TestClient(app) as client:
        post(0)
        times: dict[str, list[float]] = {"uncached": [], "cached": []}
        for i in range(args.n):
            for kind, seed in (("uncached", 1000 + i), ("cached", 0)):
                t = time.perf_counter()
                post(seed)
                times[kind].append((time.perf_counter() - t) * 1000)
        counts = {"load": 0, "read_gt": 0, "read_prior": 0}
        pattern = _Count(dataset._STEM_RE)
        dataset._STEM_RE = pattern  # type: ignore[assignment]
        _wrap(SampleStore, "load", counts)
        _wrap(dataset, "read_gt", counts)
        _wrap(dataset, "read_prior", counts)
        post(99_999)
    print(f"POST align, {len(methods)} methods ({args.methods}), 640x480, n={args.n}")  # noqa: T201
    for kind, ms in times.items():
        print(f"  {kind:9s} median {statistics.median(ms):7.1f} ms   worst {max(ms):7.1f} ms")  # noqa: T201
    print(f"  one uncached request: stem checks {pattern.n}, sample loads {counts['load']}, "  # noqa: T201
          f"GT reads {counts['read_gt']}, prior reads {counts['read_prior']}")


if __name__ == "__main__":
    main()
