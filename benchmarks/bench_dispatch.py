"""Registry dispatch against the old ``if method ==`` dispatch, side by side in one process.

Run:  .venv/bin/python benchmarks/bench_dispatch.py --baseline /path/to/old/checkout

The old tree's ``glassrecon_core/alignment`` package is loaded under another name
(``baseline_alignment``; the rest of the core is shared), so ``align()`` of both runs on the
same arrays in the same process, interleaved. Per method and size: the median and the worst
of ``--repeats`` calls each, and the ratio new / old of the medians (1.00 = no change).
Small images show the dispatch overhead (per call, the fit itself is tiny), 640x480 what a
user waits for. Both must give the same scale and shift (checked).
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from glassrecon_core import alignment as new


def load_baseline(root: Path) -> ModuleType:
    """The ``glassrecon_core/alignment`` package of the checkout ``root``, as
    ``baseline_alignment``."""
    pkg = root / "glassrecon_core" / "alignment"
    spec = importlib.util.spec_from_file_location("baseline_alignment", pkg / "__init__.py",
                                                  submodule_search_locations=[str(pkg)])
    if spec is None or spec.loader is None:
        raise SystemExit(f"no alignment package under {root}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["baseline_alignment"] = mod
    spec.loader.exec_module(mod)
    return mod


def _images(w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    prior = rng.uniform(0.5, 3.0, (h, w)).astype(np.float32)
    raw = (1.7 * prior + 0.2 + rng.normal(0, 0.01, (h, w))).astype(np.float32)
    raw[rng.random((h, w)) < 0.1] = 0  # missing returns
    return prior, raw


def _time(f: Any, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        out.append(time.perf_counter() - t)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", type=Path, required=True, help="checkout with the old alignment/")
    ap.add_argument("--repeats", type=int, default=31, help="calls per method, size and side (31)")
    args = ap.parse_args()
    old = load_baseline(args.baseline)
    print(f"command: `python benchmarks/bench_dispatch.py --baseline {args.baseline} "
          f"--repeats {args.repeats}`\n")
    print("| size | method | old median | new median | old worst | new worst | new / old |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for w, h in ((64, 48), (640, 480)):
        prior, raw = _images(w, h)
        for method in ("global", "local", "robust", "none"):
            a_old = old.align(prior, raw, method, seed=1)
            a_new = new.align(prior, raw, method, seed=1)
            assert (a_old.scale, a_old.shift) == (a_new.scale, a_new.shift), method
            t_old: list[float] = []
            t_new: list[float] = []
            for _ in range(3):  # interleaved rounds: drifts of a busy machine hit both
                t_old += _time(lambda m=method, p=prior, r=raw: old.align(p, r, m, seed=1), args.repeats // 3)
                t_new += _time(lambda m=method, p=prior, r=raw: new.align(p, r, m, seed=1), args.repeats // 3)
            mo, mn = statistics.median(t_old), statistics.median(t_new)
            print(f"| {w}x{h} | {method} | {mo * 1e3:.3f} ms | {mn * 1e3:.3f} ms | "
                  f"{max(t_old) * 1e3:.3f} ms | {max(t_new) * 1e3:.3f} ms | {mn / mo:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
