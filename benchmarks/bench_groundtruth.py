"""Ground-truth accuracy and speed: planes fitted from a synthetic scene's own frame clicks
against the scene's exact glass depth.

    python benchmarks/bench_groundtruth.py [--samples 20] [--width 640 --height 480]

Prints, per glass coverage setting, the AbsRel of the GT on glass pixels against the true
pane depth (median / max over samples), the plane RMS (mm), and the median time of
build_ground_truth per sample.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from glassrecon_core.groundtruth import build_ground_truth
from glassrecon_core.synthetic import SceneConfig, generate_sample


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=20)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    args = ap.parse_args()
    print(f"| coverage | samples | panes | GT AbsRel on glass, median | max | plane RMS mm, median | "
          f"build_ground_truth ms, median ({args.width}x{args.height}) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for coverage in ("small", "medium", "large"):
        cfg = SceneConfig(width=args.width, height=args.height, coverage=coverage)
        absrels, rms, times, panes = [], [], [], 0
        for seed in range(args.samples):
            syn = generate_sample(seed, config=cfg)
            s = syn.sample
            assert s.annotation is not None
            t0 = time.perf_counter()
            gt = build_ground_truth(s.depth_m, s.mask, s.intrinsics, s.annotation)
            times.append((time.perf_counter() - t0) * 1000)
            glass = s.mask > 0
            true = syn.true_depth_m[glass]
            absrels.append(float(np.mean(np.abs(gt.gt_depth_m[glass] - true) / true)))
            rms += [f.rms_m * 1000 for f in gt.instances if f.rms_m is not None]
            panes += len(gt.instances)
        print(f"| {coverage} | {args.samples} | {panes} | {statistics.median(absrels):.5f} | "
              f"{max(absrels):.5f} | {statistics.median(rms):.2f} | {statistics.median(times):.1f} |")


if __name__ == "__main__":
    main()
