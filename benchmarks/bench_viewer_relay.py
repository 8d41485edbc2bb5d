"""3D view benchmark: what the /viser relay costs on large messages, and scene build time.

Run:  .venv/bin/python benchmarks/bench_viewer_relay.py            (~20 s, 2 cores)
      .venv/bin/python benchmarks/bench_viewer_relay.py --points 1000000 --repeats 9

1. Relay overhead, side by side in one process: a ``--points`` float32 point cloud (one
   viser message of 15 bytes per point) is added to a client's scene and timed until the
   scripted client (app.viewer.testing.ViserProbe) has decoded it, once connected straight
   to viser (127.0.0.1, with a ticket) and once through the app's ``/viser`` relay (uvicorn,
   auth middleware, cookie). Median over ``--repeats``; the ratio relay / direct.
2. Scene build (``build_sample_scene``: GT planes, three clouds, robust prior alignment)
   of a synthetic 640x480 sample, median over ``--repeats``.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from app.main import create_app
from app.services.users import add_user
from app.viewer import viewer_of
from app.viewer.scene import CAMERA_NODE, PriorInput, build_sample_scene
from app.viewer.testing import ViserProbe, serve_in_thread
from glassrecon_core.io import dataset
from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset


def _time_cloud(probe: ViserProbe, session: object, pts: np.ndarray, cols: np.ndarray, k: int) -> float:
    name = f"/bench/{k}"
    t0 = time.perf_counter()
    session.client.scene.add_point_cloud(name, pts, cols, precision="float32")  # type: ignore[attr-defined]
    assert probe.pump(lambda q: q.node(name) is not None, timeout_s=60)
    dt = time.perf_counter() - t0
    session.client.scene.remove_by_name(name)  # type: ignore[attr-defined]
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=500_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp()) / "ds"
    write_synthetic_dataset(tmp, count=1, seed=0, config=SceneConfig(width=640, height=480))
    app = create_app(dataset=tmp, reindex_interval_s=0)
    viewer = viewer_of(app)  # create_app built and mounted it
    user, token = add_user(app.state.services.db, "bench", "reviewer")
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(args.points, 3)).astype(np.float32)
    cols = rng.integers(0, 256, (args.points, 3), dtype=np.uint8)
    cookie = {"Cookie": f"{app.state.services.settings.cookie_name}={token}"}

    with serve_in_thread(app) as base:
        relay_url = base.replace("http://", "ws://") + "/viser"
        times: dict[str, list[float]] = {"direct": [], "relay": []}
        for r in range(args.repeats):
            for how in ("direct", "relay"):
                url = viewer.upstream_url(viewer.issue_ticket(user, None)) if how == "direct" else relay_url
                with ViserProbe(url, headers=None if how == "direct" else cookie) as probe:
                    probe.hello()
                    assert probe.pump(lambda q: q.node(CAMERA_NODE) is not None)
                    session = next(s for s in viewer.sessions().values() if s.scene is not None
                                   and s.client.client_id == max(viewer.sessions()))
                    probe.pump(quiet_s=0.3, timeout_s=3)
                    times[how].append(_time_cloud(probe, session, pts, cols, r))
    mb = args.points * 15 / 1e6
    d, rl = statistics.median(times["direct"]), statistics.median(times["relay"])
    print(f"{args.points:,}-point cloud ({mb:.1f} MB), median of {args.repeats}:")
    print(f"  direct to viser : {d * 1000:7.1f} ms")
    print(f"  through /viser  : {rl * 1000:7.1f} ms   (relay / direct = {rl / d:.2f})")

    sample = dataset.load_sample(tmp, dataset.list_stems(tmp)[0])
    info = dataset.read_prior_info(tmp, "synthetic-depth")
    prior = PriorInput("synthetic-depth", dataset.read_prior(tmp, "synthetic-depth", sample.stem), info.space)
    build = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        build_sample_scene(sample, prior=prior)
        build.append(time.perf_counter() - t0)
    ms = statistics.median(build) * 1000
    print(f"scene build 640x480 (GT planes, 3 clouds, robust prior): {ms:.1f} ms")


if __name__ == "__main__":
    main()
