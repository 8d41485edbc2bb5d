"""Worst-case CPU time of one alignment request within the work bound
(``glassrecon_core.alignment.request.MAX_WORK``), against what the old per-option bounds
allowed, and the calibration of the per-method work models.

    python benchmarks/bench_align_limits.py [--size 640x480] [--n 2]

In-process: ``align_request`` on a synthetic scene (a prior that is affine to the raw depth
with noise, and a see-through pane). Three tables:

1. calibration: for each term of the work models (``local_work``, ``robust_work``), a request
   whose work that term dominates; measured CPU ns per counted element next to the
   model's constant (the model should not under-estimate: ratio measured / model <= 1);
2. before / after: the requests the old bounds accepted (issue 23: local 1 x 1 x 10^6 x 33,
   robust top_k 1000 ...), their CPU time (aligned without the request's check) and what
   the new bound answers;
3. the worst requests within the new bound: each integer option at the schema's maximum
   (the largest any request may have: the others at their smallest), and options pushed
   to the largest value the bound allows beside others (1 x 1 grids, every pixel
   screened, refined or polished); CPU (min of ``--n`` runs) and model work. The largest
   CPU time is the worst request we could build.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np


def _scene(w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    prior = rng.uniform(0.5, 5.0, (h, w)).astype(np.float32)
    raw = (2.0 * prior + 0.3) * (1.0 + 0.01 * rng.standard_normal((h, w)))
    raw[h // 5:3 * h // 5, w // 3:2 * w // 3] *= 1.5  # a see-through pane: raw behind
    return prior, raw.astype(np.float32)


def _cpu(fn: Any, n: int) -> float:
    best = float("inf")
    for _ in range(n):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="640x480", help="image size WxH")
    ap.add_argument("--n", type=int, default=2, help="runs per request (min CPU reported)")
    args = ap.parse_args()
    w, h = (int(x) for x in args.size.lower().split("x"))

    from glassrecon_core.alignment import align
    from glassrecon_core.alignment import request as rq

    prior, raw = _scene(w, h)
    n_pix = w * h

    def run(method: str, opts: dict[str, Any]) -> float:
        return _cpu(lambda: align(prior, raw, method, space="depth", seed=1, **opts), args.n)  # type: ignore[arg-type]

    def work(method: str, opts: dict[str, Any], n: int | None = None) -> float:
        return rq._work_of(method, opts, n)

    base = {m: run(m, {}) for m in ("global", "local", "robust")}
    print(f"image {w}x{h}; defaults CPU s: " + ", ".join(f"{m} {v:.3f}" for m, v in base.items()))

    print("\n1. calibration (measured ns per element; the model's constant)")
    cal = [  # (term, method, options, elements, model constant, base method)
        ("patch", "local", {"rows": 128, "cols": 128, "iterations": 1, "sample_size": 2},
         128 * 128, rq._UNITS_PATCH + rq._UNITS_L1_CANDIDATE),
        ("L1 candidate", "local", {"rows": 1, "cols": 1, "iterations": 30_000}, 30_000,
         rq._UNITS_L1_CANDIDATE),
        ("drawn pixel", "local", {"rows": 1, "cols": 1, "iterations": 10_000, "sample_size": 250},
         10_000 * 250, rq._UNITS_DRAWN + rq._UNITS_L1_CANDIDATE / 250),
        ("permuted pixel", "local", {"rows": 1, "cols": 1, "iterations": 100, "sample_size": 2000},
         100 * n_pix, rq._UNITS_PERMUTED),
        ("robust candidate", "robust", {"rows": 1, "cols": 1, "iterations": 50_000}, 50_000,
         rq._UNITS_ROBUST_CANDIDATE + 512 * rq._UNITS_SCREENED),
        ("screened pixel", "robust", {"rows": 1, "cols": 1, "iterations": 5000, "screen_pixels": 20_000},
         5000 * 20_000, rq._UNITS_SCREENED),
        ("refined pixel", "robust", {"top_k": 40, "refine_iterations": 4, "refine_pixels": n_pix},
         40 * 5 * n_pix, rq._UNITS_REFINED),
        ("polished pixel", "robust", {"polish_iterations": 40, "polish_pixels": n_pix},
         41 * n_pix, rq._UNITS_POLISHED),
    ]
    print(f"{'term':18s} {'CPU s':>7s} {'ns/elem':>9s} {'model':>9s} {'ratio':>6s}")
    for term, method, opts, elems, const in cal:
        cpu = run(method, opts)
        per = (cpu - base[method]) / elems * 1e9
        print(f"{term:18s} {cpu:7.3f} {per:9.1f} {const:9.1f} {per / const:6.2f}")

    print("\n2. before / after: requests the old bounds accepted")
    before = [
        ("local", {"rows": 1, "cols": 1, "iterations": 1_000_000, "sample_size": 33}),
        ("robust", {"top_k": 1000, "refine_pixels": 1_000_000, "polish_iterations": 1000,
                    "polish_pixels": 1_000_000}),
        ("local", {"rows": 16, "cols": 16, "iterations": 1000}),
        ("robust", {"rows": 256, "cols": 256, "iterations": 1}),
    ]
    for method, opts in before:
        rq._check_values(method, opts)  # the old bounds: accepted
        cpu = run(method, opts)
        try:
            rq.AlignRequest(method, options=opts)  # type: ignore[arg-type]
            answer = "accepted"
        except rq.AlignRequestError as exc:
            answer = f"refused ({exc.field}: {exc.message[:60]}...)"
        print(f"{method:6s} {opts}\n       before: {cpu:.2f} s CPU; now: {answer}")

    print(f"\n3. worst requests within the bound (MAX_WORK {rq.MAX_WORK:.3g} units)")

    cases: list[tuple[str, dict[str, Any]]] = []
    for method in ("local", "robust"):
        ints = {n: f for n, f in rq.option_schema(method).items()
                if f["type"] == "integer" and n != "min_patch_valid"}
        least = {n: f["minimum"] for n, f in ints.items()}
        for name, f in ints.items():  # the corners: one option at its largest, the rest least
            if f["maximum"] > f["default"]:
                cases.append((method, {**least, name: f["maximum"]}))
    one = {"rows": 1, "cols": 1}
    for method, fixed, name in (("local", {**one, "sample_size": 33}, "iterations"),
                                ("local", one, "iterations"),
                                ("robust", {**one, "screen_pixels": n_pix}, "iterations"),
                                ("robust", {"refine_pixels": n_pix, "refine_iterations": 0}, "top_k"),
                                ("robust", {"polish_pixels": n_pix}, "polish_iterations")):
        lo, hi = 1, rq.MAX_OPTION_INT
        while lo < hi:  # the largest value of `name` beside `fixed` within the bound
            mid = (lo + hi + 1) // 2
            ok = work(method, {**fixed, name: mid}) <= rq.MAX_WORK
            lo, hi = (mid, hi) if ok else (lo, mid - 1)
        cases.append((method, {**fixed, name: lo}))
    worst = (0.0, "")
    print(f"{'method':6s} {'CPU s':>7s} {'model s':>8s}  options")
    for method, opts in cases:
        rq.AlignRequest(method, options=opts)  # type: ignore[arg-type]  # accepted
        cpu = run(method, opts)
        print(f"{method:6s} {cpu:7.3f} {work(method, opts) / 1e9:8.3f}  {opts}")
        if cpu > worst[0]:
            worst = (cpu, f"{method} {opts}")
    print(f"\nworst within the bound: {worst[0]:.3f} s CPU ({worst[1]}); defaults: "
          f"local {base['local']:.3f} s, robust {base['robust']:.3f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
