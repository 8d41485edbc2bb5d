"""``glassrecon suggest``: suggested frame points and planes for every pane of a dataset.

Parsing, scheduling and printing only: the work is :func:`glassrecon_core.suggest.suggest_sample`.
"""

from __future__ import annotations

import argparse
import functools
import sys
from dataclasses import dataclass
from pathlib import Path

import glassrecon_core
from app.executor import TaskError, add_executor_arguments, executor_options, run_tasks
from glassrecon_core import tolerances as tol
from glassrecon_core.errors import GlassReconError
from glassrecon_core.io import dataset as ds
from glassrecon_core.suggest import (
    SUGGESTIONS_DIR,
    SuggestOptions,
    suggest_sample,
    suggestion_path,
    write_suggestions,
)

from .common import CliError, add_depth_scale, existing_dir, list_samples

__all__ = ["SuggestOutcome", "register", "run_suggest", "suggest_one"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "suggest",
        help="suggest frame points and a plane for every glass pane (pre-labelling)",
        description=(
            "For every sample with a glass mask: fit a robust plane to the sensor depth in a "
            "ring around each glass instance and pick 6-8 frame points on it; write "
            f"DATASET/{SUGGESTIONS_DIR}/<stem>.json (the annotation format plus, per instance, "
            "plane, rms_mm, confidence and warnings). Existing files are kept (so an "
            "interrupted run resumes) unless --overwrite; samples without a mask are skipped."
        ),
    )
    p.add_argument("dataset", help="dataset folder (design layout)")
    p.add_argument("--overwrite", action="store_true",
                   help="recompute samples that already have a suggestions file")
    p.add_argument("--stems", nargs="*", help="only these samples")
    add_depth_scale(p)
    add_executor_arguments(p)
    p.add_argument("--ring-px", type=int, default=None,
                   help="ring width in pixels (default: 12 at 640x480, scaled with the image)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the plane search (default 0)")
    p.set_defaults(func=run_suggest)


@dataclass(frozen=True)
class SuggestOutcome:
    """What happened to one sample: status ``written``, ``exists``, ``no_mask`` or
    ``failed``; panes / confident counts; a one-line message for failures."""

    stem: str
    status: str
    panes: int = 0
    confident: int = 0
    message: str = ""


def suggest_one(root: str | Path, stem: str, *, overwrite: bool, depth_scale: float | None,
                options: SuggestOptions) -> SuggestOutcome:
    """Suggest one sample and write its file; never raises on a bad sample."""
    try:
        out = suggestion_path(root, stem)
        if out.exists() and not overwrite:
            return SuggestOutcome(stem, "exists")
        if not ds.sample_paths(root, stem).mask.exists():
            return SuggestOutcome(stem, "no_mask")
        sample = ds.load_sample(root, stem, depth_scale=depth_scale)
        sug = suggest_sample(sample.depth_m, sample.mask, sample.intrinsics, options=options)
        write_suggestions(root, stem, sug, generator="glassrecon suggest",
                          version=glassrecon_core.__version__, seed=options.seed)
        return SuggestOutcome(stem, "written", panes=len(sug.instances),
                              confident=sum(s.confident for s in sug.instances))
    except GlassReconError as exc:
        return SuggestOutcome(stem, "failed", message=str(exc))
    except Exception as exc:  # a corrupt file can fail anywhere; never end the run
        return SuggestOutcome(stem, "failed", message=f"{type(exc).__name__}: {exc}".splitlines()[0])


def run_suggest(args: argparse.Namespace) -> int:
    root = existing_dir(args.dataset)
    if args.depth_scale is not None and not args.depth_scale > 0:
        raise CliError(f"--depth-scale must be positive, got {args.depth_scale}")
    try:
        options = SuggestOptions(ring_px=args.ring_px, seed=args.seed)
    except GlassReconError as exc:
        raise CliError(str(exc).replace("suggest: ring_px", "--ring-px").replace(
            "suggest: seed", "--seed")) from None
    stems = list_samples(root, command="suggest")
    if args.stems:
        unknown = sorted(set(args.stems) - set(stems))
        if unknown:
            raise CliError(f"unknown sample(s): {', '.join(unknown)}")
        stems = [s for s in stems if s in set(args.stems)]
    if not stems:
        raise CliError(f"{root}: no samples (images/<stem>.png|.jpg)")
    work = functools.partial(suggest_one, root, overwrite=args.overwrite,
                             depth_scale=args.depth_scale, options=options)
    outcomes: list[SuggestOutcome] = []

    def collect(o: SuggestOutcome) -> None:
        outcomes.append(o)
        if o.status == "failed":
            print(f"skipped {o.stem}: {o.message}", file=sys.stderr)  # noqa: T201

    opts = executor_options(args, shared=(root,), writes=(root / SUGGESTIONS_DIR,))
    for stem, r in run_tasks(work, stems, desc="suggest", options=opts):
        if isinstance(r, TaskError):  # a worker died (memory, signal): report, go on
            r = SuggestOutcome(stem, "failed", message=f"worker failed: {r}")
        collect(r)
    count = {k: sum(o.status == k for o in outcomes) for k in ("written", "exists", "no_mask", "failed")}
    panes = sum(o.panes for o in outcomes)
    confident = sum(o.confident for o in outcomes)
    print(  # noqa: T201
        f"suggested {panes} panes ({confident} with confidence >= {tol.SUGGEST_CONFIDENT}) in "
        f"{count['written']} samples, written to {root / SUGGESTIONS_DIR}; skipped: "
        f"{count['exists']} already done (--overwrite recomputes them), {count['no_mask']} "
        f"without a glass mask, {count['failed']} failed")
    if count["failed"] and not (count["written"] or count["exists"]):
        raise CliError("every sample failed")
    return 0
