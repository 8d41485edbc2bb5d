"""Alignment benchmark: speed, peak memory and accuracy of global / local / robust.

Run:  .venv/bin/python benchmarks/bench_align.py            (defaults: ~2-3 min, 2 cores)
      .venv/bin/python benchmarks/bench_align.py --samples 24 --speed-samples 5 --big-samples 2

1. Speed (side by side, one process): the plain per-candidate loop of the published local
   RANSAC (``plain_local_loop``) against the vectorised ``local``, ``robust`` and
   ``global`` on fixed synthetic samples at 640x480 and 1280x1024. Per sample: the plain
   loop once, each method ``--repeats`` times (median); reported: median time per method
   and the median over samples of (plain time / method time). ``local`` must pick the same
   candidate as the plain loop (checked, reported).
2. Peak memory (tracemalloc, one call each) at both sizes, next to the size a
   (candidates x pixels) float64 score matrix would take.
3. Accuracy on fixed synthetic suites (glassrecon_core.synthetic, 640x480, typical prior):
   easy (small glass, no return), small glass (any failure), large see-through glass,
   large mixed (see-through + missing), several panes (3-5, medium coverage); both priors
   (depth-space and disparity-space). AbsRel / delta1 over the image and over glass, and
   all suites pooled, split easy / hard by the sensor's AbsRel (<= 0.03 easy).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from glassrecon_core.align import Method, Space, align, plain_local_loop
from glassrecon_core.evaluate import SampleResult, evaluate_arrays, summarize
from glassrecon_core.synthetic import SceneConfig, generate_sample

METHODS: tuple[Method, ...] = ("global", "local", "robust")
SPACES: tuple[Space, ...] = ("depth", "disparity")
SUITES: dict[str, dict[str, Any]] = {
    "easy (small, no return)": dict(coverage="small", failure="no_return"),
    "small glass": dict(coverage="small"),
    "large see-through": dict(coverage="large", failure="see_through"),
    "large mixed": dict(coverage="large", failure="mixed"),
    "several panes (3-5)": dict(n_panes=(3, 5), coverage="medium"),
}


@dataclass
class Case:
    prior_depth: np.ndarray
    prior_disp: np.ndarray
    raw: np.ndarray
    gt: np.ndarray
    mask: np.ndarray


def make_case(seed: int, config: SceneConfig) -> Case:
    s = generate_sample(seed, config=config)
    assert s.sample.gt_depth_m is not None
    return Case(s.prior_depth, s.prior_disparity, s.sample.depth_m, s.sample.gt_depth_m,
                s.sample.mask)


def timed(f: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    ts, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def peak_mib(f: Callable[[], Any]) -> float:
    tracemalloc.start()
    tracemalloc.reset_peak()
    f()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20


def speed(args: argparse.Namespace) -> list[str]:
    lines = ["## Speed and memory (plain loop vs vectorised, same process, same draws)", "",
             "| size | samples | plain loop | local | robust | global | plain/local | "
             "plain/robust | local == plain | peak MiB plain / local / robust / global | "
             "C x N float64 matrix |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---|---|---:|"]
    sizes = [(640, 480, args.speed_samples)]
    if args.big_samples > 0:
        sizes.append((1280, 1024, args.big_samples))
    for w, h, n in sizes:
        cfg = SceneConfig(width=w, height=h, coverage="medium")
        t_m: dict[str, list[float]] = {m: [] for m in ("plain", *METHODS)}
        ratio: dict[str, list[float]] = {"local": [], "robust": []}
        same, peaks, n_cand = [], {m: 0.0 for m in ("plain", *METHODS)}, 0
        for i in range(n):
            c = make_case(args.seed + 500 + i, cfg)
            t_plain, ref = timed(partial(plain_local_loop, c.prior_depth, c.raw, seed=i), 1)
            t_m["plain"].append(t_plain)
            n_cand = max(n_cand, ref.diagnostics.n_candidates)
            for m in METHODS:
                t, a = timed(partial(align, c.prior_depth, c.raw, m, seed=i), args.repeats)
                t_m[m].append(t)
                if m in ratio:
                    ratio[m].append(t_plain / t)
                if m == "local":
                    same.append(a.diagnostics.chosen_candidate == ref.diagnostics.chosen_candidate
                                and (a.scale, a.shift) == (ref.scale, ref.shift))
            if i == 0:
                peaks["plain"] = peak_mib(partial(plain_local_loop, c.prior_depth, c.raw))
                for m in METHODS:
                    peaks[m] = peak_mib(partial(align, c.prior_depth, c.raw, m))
            print(f"  speed {w}x{h} sample {i + 1}/{n}: plain {t_plain:.2f} s", file=sys.stderr)
        med = {m: statistics.median(v) for m, v in t_m.items()}
        mat = n_cand * w * h * 8 / 2**20
        lines.append(
            f"| {w}x{h} | {n} | {med['plain'] * 1e3:.0f} ms | {med['local'] * 1e3:.1f} ms | "
            f"{med['robust'] * 1e3:.1f} ms | {med['global'] * 1e3:.1f} ms | "
            f"{statistics.median(ratio['local']):.0f}x | {statistics.median(ratio['robust']):.0f}x | "
            f"{'yes' if all(same) else 'NO'} ({sum(same)}/{len(same)}) | "
            f"{peaks['plain']:.0f} / {peaks['local']:.0f} / {peaks['robust']:.0f} / "
            f"{peaks['global']:.0f} | {mat:,.0f} MiB |")
    return lines


def _fmt(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{v:.3f}"


def accuracy(args: argparse.Namespace) -> list[str]:
    lines: list[str] = []
    pooled: dict[str, list[SampleResult]] = {"depth": [], "disparity": []}
    per_suite: dict[tuple[str, str], list[SampleResult]] = {}
    for k, (name, kw) in enumerate(SUITES.items()):
        cfg = SceneConfig(width=args.width, height=args.height, **kw)
        for i in range(args.samples):
            c = make_case(args.seed + 1000 * (k + 1) + i, cfg)
            for space, prior in zip(SPACES, (c.prior_depth, c.prior_disp), strict=True):
                r = evaluate_arrays(prior, c.raw, c.gt, c.mask, methods=METHODS, space=space,
                                    stem=f"{k}_{i}", seed=i)
                per_suite.setdefault((name, space), []).append(r)
                pooled[space].append(r)
        print(f"  accuracy suite {name}: {args.samples} samples", file=sys.stderr)
    for space in ("depth", "disparity"):
        lines += ["", f"## Accuracy per suite, {space}-space prior "
                  f"({args.width}x{args.height}, {args.samples} samples per suite)", "",
                  "| suite | hard | " + " | ".join(f"{m} AbsRel / δ1 / glass AbsRel" for m in METHODS)
                  + " |", "|---|---:|" + "---|" * len(METHODS)]
        for name in SUITES:
            res = per_suite[(name, space)]
            s = summarize(res, METHODS)
            cells = [f"{_fmt(s.methods[m]['all'].absrel)} / {_fmt(s.methods[m]['all'].delta1)} / "
                     f"{_fmt(s.methods[m]['glass'].absrel)}" for m in METHODS]
            lines.append(f"| {name} | {s.n_hard}/{s.n_samples} | " + " | ".join(cells) + " |")
        s = summarize(pooled[space], METHODS)
        lines += ["", f"All suites pooled, {space}-space prior, split by the sensor's AbsRel "
                  f"(easy {s.n_easy}, hard {s.n_hard}):", "",
                  "| method | All AbsRel | All δ1 | Easy AbsRel | Easy δ1 | Hard AbsRel | Hard δ1 | "
                  "Glass AbsRel | Glass δ1 |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for m in METHODS:
            g = s.methods[m]
            lines.append(f"| {m} | " + " | ".join(
                f"{_fmt(getattr(g[k], f))}" for k in ("all", "easy", "hard", "glass")
                for f in ("absrel", "delta1")) + " |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=10, help="samples per accuracy suite (10)")
    ap.add_argument("--speed-samples", type=int, default=3, help="640x480 speed samples (3)")
    ap.add_argument("--big-samples", type=int, default=1, help="1280x1024 speed samples (1; 0 = skip)")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per method (median, 5)")
    ap.add_argument("--width", type=int, default=640, help="accuracy image width (640)")
    ap.add_argument("--height", type=int, default=480, help="accuracy image height (480)")
    ap.add_argument("--seed", type=int, default=0, help="suite seed (0)")
    ap.add_argument("--skip-speed", action="store_true")
    ap.add_argument("--skip-accuracy", action="store_true")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    cmd = " ".join(sys.argv[1:] if argv is None else argv)
    out = ["# bench_align", "", f"command: `python benchmarks/bench_align.py {cmd}`".rstrip(), ""]
    if not args.skip_speed:
        out += speed(args)
    if not args.skip_accuracy:
        out += accuracy(args)
    out += ["", f"total {time.perf_counter() - t0:.0f} s"]
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
