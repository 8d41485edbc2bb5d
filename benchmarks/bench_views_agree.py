"""The compare page and the 3D view on the same alignment request: AbsRel of each method
with and without the glass mask, on a synthetic large see-through pane (issue 12's case).

    python benchmarks/bench_views_agree.py

Before the one AlignRequest, the 3D view always gave the aligners the glass mask and the
compare page never did, so "global" read 0.339 on compare and 0.058 in 3D on this scene.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from app import urls
from app.routes import route_table
from app.services.compare import CompareService
from app.services.samples import SampleStore
from app.viewer import scene as vs
from glassrecon_core.alignment.request import AlignRequest
from glassrecon_core.io import dataset
from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset


def main() -> None:
    root = Path(tempfile.mkdtemp()) / "ds"
    write_synthetic_dataset(root, count=1, seed=3, config=SceneConfig(
        width=320, height=240, n_panes=1, coverage="large", failure="see_through"))
    stem, prior = "synth_0000", "synthetic-depth"
    urls.use_routes(route_table())  # the answers' links, without an app
    store = SampleStore(root)
    svc = CompareService(store, root / ".glassrecon")
    sample = store.load(stem).sample
    info = dataset.read_prior_info(root, prior)
    pi = vs.PriorInput(prior, dataset.read_prior(root, prior, stem), info.space)
    print("| method | glass mask | compare AbsRel | 3D view AbsRel |")
    print("|---|---|---:|---:|")
    for method in ("global", "local", "robust"):
        for use_mask in (False, True):
            req = AlignRequest(method, use_mask=use_mask)
            c = svc.align(stem, prior, [req]).methods[0].image.absrel  # type: ignore[union-attr]
            sc = vs.build_sample_scene(sample, prior=pi, request=req)
            assert sc.prior_score is not None
            print(f"| {method} | {'used' if use_mask else 'not used'} | {c:.4f} | "
                  f"{sc.prior_score.image.absrel:.4f} |")


if __name__ == "__main__":
    main()
