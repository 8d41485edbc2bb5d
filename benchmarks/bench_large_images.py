"""Time and memory of the per-sample geometry on large images: suggest_sample,
build_ground_truth and a windowed fit_instance (the live fit of the annotate page).

    python benchmarks/bench_large_images.py [--sizes 1280x1024 4000x3000] [--repeats 3]

The scene is a tilted wall at about 3 m (2 mm noise) with three panes, one of them ~30 %
of the image; the sensor has no depth on the glass. Prints the median and worst wall time
of each step over ``--repeats`` runs, and the process's peak RSS after each size (sizes
run from small to large, so each RSS line is the peak up to that size).
"""

from __future__ import annotations

import argparse
import functools
import resource
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from glassrecon_core.camera import Intrinsics, pixel_rays
from glassrecon_core.groundtruth import build_ground_truth, fit_instance
from glassrecon_core.matching import instance_stats
from glassrecon_core.suggest import suggest_sample


def scene(w: int, h: int) -> tuple[np.ndarray, np.ndarray, Intrinsics]:
    """(depth (H, W) float32 m, instance ids (H, W) int32, intrinsics) of the test wall."""
    f = 1.1 * w
    k = Intrinsics(f, f, w / 2 - 0.5, h / 2 - 0.5, w, h)
    n = np.array([0.15, 0.05, -1.0])
    n /= np.linalg.norm(n)
    rng = np.random.default_rng(0)
    depth = (-3.0 / (pixel_rays(k) @ n)).astype(np.float32)
    depth += rng.normal(0, 0.002, (h, w)).astype(np.float32)
    ids = np.zeros((h, w), np.int32)
    ids[int(.1 * h):int(.7 * h), int(.1 * w):int(.6 * w)] = 1
    ids[int(.2 * h):int(.4 * h), int(.7 * w):int(.9 * w)] = 2
    ids[int(.75 * h):int(.9 * h), int(.7 * w):int(.8 * w)] = 5
    depth[ids > 0] = 0
    return depth, ids, k


def timed(fn: Callable[[], Any], repeats: int) -> tuple[float, float]:
    """(median, worst) wall seconds of ``fn`` over ``repeats`` runs."""
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), max(ts)


def run_size(w: int, h: int, repeats: int) -> None:
    """Print the table rows of one image size."""
    depth, ids, k = scene(w, h)
    ann = suggest_sample(depth, ids, k).annotation()
    boxes = {st.mask_id: st.bbox for st in instance_stats(ids)}
    small, big = ann.instances[1], ann.instances[0]
    steps: list[tuple[str, Callable[[], Any]]] = [
        ("suggest_sample", functools.partial(suggest_sample, depth, ids, k)),
        ("build_ground_truth (3 panes)", functools.partial(build_ground_truth, depth, ids, k, ann)),
        ("fit_instance windowed, small pane", functools.partial(
            fit_instance, depth, ids, k, small.points, mask_id=small.mask_id, boxes=boxes)),
        ("fit_instance windowed, big pane", functools.partial(
            fit_instance, depth, ids, k, big.points, mask_id=big.mask_id, boxes=boxes)),
    ]
    for name, fn in steps:
        med, worst = timed(fn, repeats)
        print(f"| {w}x{h} | {name} | {med:.3f} | {worst:.3f} |")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"| {w}x{h} | peak RSS so far | {rss:.0f} MiB | |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", nargs="+", default=["1280x1024", "4000x3000"])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print("| size | step | median s | worst s |")
    print("|---|---|---:|---:|")
    for size in args.sizes:
        w, h = (int(x) for x in size.lower().split("x"))
        run_size(w, h, args.repeats)


if __name__ == "__main__":
    main()
