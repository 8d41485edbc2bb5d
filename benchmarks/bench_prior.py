"""Pre- plus post-processing overhead of the ONNX prior runners, 640x480 image.

Builds tiny ONNX models (a 1x1 convolution: the network itself costs almost nothing) for
each preset signature, then times, side by side in one process:

- preprocess: resize + normalise + HWC -> NCHW (glassrecon_core.priors.preprocess)
- postprocess: output selection + bilinear resize back to 640x480 (postprocess)
- predict: the whole OnnxDepthPrior.predict (pre + tiny network + post)
- session.run alone on the same input, for reference

Target: preprocess + postprocess < 10 ms per image. Run: python benchmarks/bench_prior.py
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from glassrecon_core.priors import OnnxDepthPrior, Preset, postprocess, preprocess  # noqa: E402
from tests import onnx_models as om  # noqa: E402

TARGET_MS = 10.0


def median_ms(fn: Callable[[], Any], repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--threads", type=int, default=1, help="onnxruntime threads")
    args = ap.parse_args()

    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    image_hw = (480, 640)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        cases: list[tuple[str, Path, Preset]] = [
            ("dav2 fixed 518x518", om.dav2_fixed(d / "a.onnx"), "dav2"),
            ("dav2 dynamic", om.dav2_dynamic(d / "b.onnx"), "dav2"),
            ("da3 5-D 504x504", om.da3_5d(d / "c.onnx", views=1), "da3"),
            ("moge points (native)", om.moge_points(d / "d.onnx"), "moge"),
            ("moge points + mask", om.moge_points(d / "e.onnx", mask_output=True), "moge"),
        ]
        for label, path, preset in cases:
            prior = OnnxDepthPrior(path, preset=preset, threads=args.threads)
            hw = prior.input_hw(image_hw)
            x = preprocess(rgb, preset=prior.preset, input_hw=hw)
            feed = x[:, None] if len(prior.input_shape) == 5 else x
            names = [prior.output_name] + ([prior.mask_name] if prior.mask_name else [])
            sess = prior._session  # the runner's own session, for the reference timing
            outs = sess.run(names, {prior.input_name: feed})
            mask = outs[1] if prior.mask_name else None

            def pre(hw: tuple[int, int] = hw, p: Any = prior) -> Any:
                return preprocess(rgb, preset=p.preset, input_hw=hw)

            def post(o: Any = outs[0], p: Any = prior, m: Any = mask) -> Any:
                return postprocess(o, preset=p.preset, image_hw=image_hw, kind=p.output_kind,
                                   mask=m)

            t_pre = median_ms(pre, args.repeats)
            t_post = median_ms(post, args.repeats)
            def pred(p: Any = prior) -> Any:
                return p.predict(rgb)

            def run(s: Any = sess, n: Any = names, p: Any = prior, f: Any = feed) -> Any:
                return s.run(n, {p.input_name: f})

            t_pred = median_ms(pred, args.repeats)
            t_run = median_ms(run, args.repeats)
            rows.append((label, f"{hw[1]}x{hw[0]}", t_pre, t_post, t_pre + t_post, t_pred, t_run))

    head = ("model", "net input", "pre ms", "post ms", "pre+post", "predict ms", "net only")
    print(f"640x480 RGB, median of {args.repeats} runs, onnxruntime threads={args.threads}")
    print(f"{head[0]:<22} {head[1]:>9} {head[2]:>8} {head[3]:>8} {head[4]:>9} "
          f"{head[5]:>10} {head[6]:>9}")
    worst = 0.0
    for label, size, a, b, c, e, f in rows:
        worst = max(worst, c)
        print(f"{label:<22} {size:>9} {a:8.2f} {b:8.2f} {c:9.2f} {e:10.2f} {f:9.2f}")
    verdict = "meets" if worst < TARGET_MS else "MISSES"
    print(f"worst pre+post {worst:.2f} ms: {verdict} the {TARGET_MS:.0f} ms target")
    return 0


if __name__ == "__main__":
    sys.exit(main())
