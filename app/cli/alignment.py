"""Alignment commands: ``align`` (one prior to one sensor depth) and ``eval`` (every
method on a dataset, the paper's Table I). Parsing and printing only: the work is in
:mod:`glassrecon_core.alignment` and :mod:`glassrecon_core.evaluation.pipeline` (the one
evaluation pipeline, which the server's benchmark jobs run too)."""

from __future__ import annotations

import argparse
import csv
import io
import sys
from pathlib import Path
from typing import Any

import numpy as np

from app.executor import TaskError, add_executor_arguments, executor_options, run_tasks
from glassrecon_core.alignment import DEFAULT_METHOD, Alignment, align, default_methods, method_names
from glassrecon_core.alignment.request import AlignRequest, mask_statement, parse_option, requests_for
from glassrecon_core.camera import load_intrinsics
from glassrecon_core.errors import GlassReconError
from glassrecon_core.evaluation.pipeline import plan_eval
from glassrecon_core.evaluation.table import CSV_FIELDS, SampleResult, SkippedSample, parse_methods
from glassrecon_core.io import dataset as ds
from glassrecon_core.io.special import own_descriptor

from .common import CliError, add_depth_scale, existing_dir, list_samples, output_file

__all__ = ["register", "run_align", "run_eval"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    a = sub.add_parser(
        "align",
        help="align a relative depth prior to a sensor depth image (scale and shift)",
        description=(
            "Fit s * prior + t to the sensor depth (or, with --space disparity, to 1 / depth) "
            "and write the aligned metric depth. Prints scale and shift."
        ),
    )
    a.add_argument("--raw", required=True, help="sensor depth: uint16 PNG (units of "
                   "--depth-scale) or .npy in meters")
    a.add_argument("--prior", required=True, help="prior .npy (H, W)")
    a.add_argument("--out", required=True, help="output .npy (float32 meters) or .png (uint16, "
                   "same units as the input PNG)")
    add_depth_scale(a, per=None)
    a.add_argument("--space", choices=("depth", "disparity"), default="depth",
                   help="what the prior is (default depth)")
    a.add_argument("--method", choices=method_names(), default=DEFAULT_METHOD,  # the registry's
                   help=f"alignment method (default {DEFAULT_METHOD}; planes: robust, then the pane planes "
                   "suggested around each glass instance, needs --mask and --intrinsics)")
    a.add_argument("--mask", help="optional glass mask PNG (0 = not glass): excluded from the fit "
                   "(with --method planes: the instances whose planes are suggested, and not "
                   "excluded, as the paper's methods are blind)")
    a.add_argument("--intrinsics", help="camera intrinsics JSON (the dataset's intrinsics/STEM.json "
                   "form) or Matterport3D .conf; needed by --method planes")
    a.add_argument("--seed", type=int, default=0, help="random seed of local / robust (default 0)")
    a.set_defaults(func=run_align)

    e = sub.add_parser(
        "eval",
        help="evaluate alignment methods on a dataset (AbsRel / delta1, easy / hard, glass)",
        description=(
            "Align prior NAME to the sensor depth of every sample that has ground truth and "
            "that prior, with each method; print AbsRel and delta1 over All / Easy / Hard "
            "samples (easy: sensor AbsRel <= 0.03) and over glass pixels only."
        ),
    )
    e.add_argument("dataset", help="dataset folder (design layout)")
    e.add_argument("--prior", required=True, metavar="NAME", help="prior name (priors/NAME)")
    e.add_argument("--methods", default=None,
                   help=f"comma-separated methods of {', '.join(method_names())} (default "
                   f"{','.join(default_methods())}; plus none for "
                   "a metric prior; planes: robust, then the suggested pane planes, which uses the "
                   "glass mask, marked †)")
    e.add_argument("--space", choices=("auto", "depth", "disparity"), default="auto",
                   help="prior space (default auto: priors/NAME/prior.json)")
    e.add_argument("--json", dest="json_out", help="write the full report as JSON here")
    e.add_argument("--csv", dest="csv_out", help="write per-sample rows as CSV here")
    e.add_argument("--seed", type=int, default=0, help="random seed of local / robust (default 0)")
    add_depth_scale(e)
    e.add_argument("--use-mask", action="store_true",
                   help="give the glass masks to the aligners (default: blind, as published)")
    e.add_argument("--option", action="append", default=[], metavar="METHOD.NAME=VALUE",
                   help="an alignment option of one method, e.g. robust.iterations=32 (repeatable)")
    e.add_argument("--stems", nargs="*", help="only these samples")
    add_executor_arguments(e)
    e.set_defaults(func=run_eval)


# ----------------------------------------------------------------------------- align


def _load_array(path: Path, what: str) -> np.ndarray:
    if not path.exists():
        raise CliError(f"{what} not found: {path}")
    return ds.read_array_2d(path, what)


def _load_raw(path: Path, depth_scale: float) -> np.ndarray:
    if not depth_scale > 0:
        raise CliError(f"--depth-scale must be positive, got {depth_scale}")
    if path.suffix.lower() == ".npy":
        return _load_array(path, "sensor depth").astype(np.float32)
    if path.suffix.lower() != ".png":
        raise CliError(f"{path}: sensor depth must be a .png or .npy file")
    if not path.exists():
        raise CliError(f"sensor depth not found: {path}")
    return ds.read_depth_png(path, depth_scale)


def run_align(args: argparse.Namespace) -> int:
    out = output_file(args.out, "--out")  # '-', /dev/stdout: the file type comes from the suffix
    if out.suffix.lower() not in (".npy", ".png"):
        raise CliError(f"--out must end in .npy or .png, got {args.out}")
    raw = _load_raw(Path(args.raw), args.depth_scale)
    prior = _load_array(Path(args.prior), "prior")
    if prior.shape != raw.shape:
        raise CliError(f"prior {args.prior} is {prior.shape[1]}x{prior.shape[0]} but sensor depth "
                       f"{args.raw} is {raw.shape[1]}x{raw.shape[0]}")
    mask = None
    if args.mask:
        mask = ds.read_mask(args.mask)
        if mask.shape != raw.shape:
            raise CliError(f"mask {args.mask} is {mask.shape[1]}x{mask.shape[0]} but sensor depth "
                           f"is {raw.shape[1]}x{raw.shape[0]}")
    if args.method == "planes":
        a = _align_planes(args, prior, raw, mask)
    else:
        if args.intrinsics:
            raise CliError(f"--intrinsics is used by --method planes only, not {args.method}")
        a = align(prior, raw, args.method, space=args.space, mask=mask, seed=args.seed)
    if out.suffix.lower() == ".npy":
        ds.write_npy(out, a.depth)
    else:
        ds.write_depth_png(out, a.depth, args.depth_scale)
    d = a.diagnostics
    print(f"scale {a.scale:.9g} shift {a.shift:.9g}")  # noqa: T201
    inl = "-" if not np.isfinite(d.inlier_fraction) else f"{d.inlier_fraction:.3f}"
    print(  # noqa: T201
        f"method {a.method} space {a.space}: {d.n_valid} valid pixels, {d.n_candidates} "
        f"candidates, inliers {inl}, {d.seconds * 1e3:.1f} ms"
        + (f", fallback {d.fallback}" if d.fallback else "") + f"; wrote {out}"
    )
    return 0


def _align_planes(args: argparse.Namespace, prior: np.ndarray, raw: np.ndarray,
                  instances: np.ndarray | None) -> Alignment:
    """``--method planes``: the robust fit (blind), then every confidently suggested pane's
    plane over its instance; prints which instances used a plane."""
    from glassrecon_core.alignment.planes import align_planes

    if instances is None or not args.intrinsics:
        raise CliError("--method planes needs --mask (the glass instance mask PNG) and "
                       "--intrinsics (the camera JSON): it fits a plane around each pane")
    h, w = raw.shape
    k = load_intrinsics(args.intrinsics, width=w, height=h)
    if (k.width, k.height) != (w, h):
        raise CliError(f"intrinsics {args.intrinsics} are for {k.width}x{k.height} but sensor depth "
                       f"is {w}x{h}")
    res = align_planes(prior, raw, instances, k, space=args.space, seed=args.seed)
    n = int(instances.max()) if instances.size else 0
    used = ", ".join(str(i) for i in res.used) or "none"
    print(f"planes: {len(res.used)} of {n} glass instances got their suggested plane "  # noqa: T201
          f"(ids {used})")
    return res.alignment


# ----------------------------------------------------------------------------- eval


def eval_requests(methods: tuple[str, ...] | list[str], *, space: str, seed: int, use_mask: bool,
                  option_args: list[str]) -> tuple[AlignRequest, ...]:
    """The alignment requests of ``eval`` (one per method): ``--option METHOD.NAME=VALUE``
    words parsed as :func:`glassrecon_core.alignment.request.parse_option` does."""
    options: dict[str, dict[str, Any]] = {}
    for word in option_args:
        left, eq, text = word.partition("=")
        method, dot, name = left.partition(".")
        if not (eq and dot and method and name):
            raise CliError(f"--option {word!r}: write METHOD.NAME=VALUE (e.g. robust.iterations=32)")
        if method not in methods:
            raise CliError(f"--option {word!r}: method {method!r} is not evaluated "
                           f"(--methods {','.join(methods)})")
        options.setdefault(method, {})[name] = parse_option(method, name, text)
    return requests_for(list(methods), space=space, seed=seed, use_mask=use_mask, options=options)


def run_eval(args: argparse.Namespace) -> int:
    root = existing_dir(args.dataset).absolute()
    if args.workers < 1:
        raise CliError(f"--workers must be at least 1, got {args.workers}")
    # before the work: a wrong path fails now, not after the last sample ('-': stdout)
    json_out = output_file(args.json_out, "--json") if args.json_out else None
    csv_out = output_file(args.csv_out, "--csv") if args.csv_out else None
    plan = plan_eval(root, args.prior, space=args.space)  # the one pipeline: evaluation.pipeline
    default = ",".join(default_methods(metric=plan.metric))
    methods = parse_methods(args.methods or default, metric=plan.metric)
    list_samples(root, command="eval")  # says which images it leaves out
    stems = list(plan.stems)
    if args.stems:
        wanted = set(args.stems)
        unknown = sorted(wanted - set(stems) - set(plan.lacking))
        if unknown:
            raise CliError(f"unknown sample(s): {', '.join(unknown)}")
        stems = [s for s in stems if s in wanted]
    if not stems:
        raise CliError(f"{root}: no sample has both ground truth and prior '{args.prior}'")
    requests = eval_requests(methods, space=args.space, seed=args.seed, use_mask=args.use_mask,
                             option_args=args.option)
    work = plan.task(requests, depth_scale=args.depth_scale)
    outcomes: list[SampleResult | SkippedSample] = []
    for stem, r in run_tasks(work, stems, desc="eval", options=executor_options(args, shared=(root,))):
        # a worker that died (memory, signal) or a task that raised: report, go on
        out = SkippedSample(stem, f"worker failed: {r}") if isinstance(r, TaskError) else r
        if isinstance(out, SkippedSample):
            print(f"skipped {out.stem}: {out.reason}", file=sys.stderr)  # noqa: T201
        outcomes.append(out)
    run = plan.finish(requests, outcomes)
    results = run.results
    ignored = sum(not mr.diagnostics.mask_used for r in results for mr in r.methods.values()
                  if mr.method != "none")
    mask_note = mask_statement(args.use_mask) + (
        f"; ignored in {ignored} alignment(s) with too few valid pixels outside it"
        if args.use_mask and ignored else "")
    title = run.title(suffix=f"; seed {args.seed}, {mask_note}")
    # a report on stdout ('-', /dev/stdout): the table goes to stderr, so stdout is the report alone
    on_stdout = any(own_descriptor(p) == 1 for p in (json_out, csv_out) if p is not None)
    print(run.table(title), file=sys.stderr if on_stdout else sys.stdout)  # noqa: T201
    if json_out is not None:
        ds.write_json(json_out, run.report())
    if csv_out is not None:
        _write_csv(csv_out, run.rows())
    if not results:
        raise CliError("every sample was skipped")
    return 0


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(CSV_FIELDS), lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow({k: ("" if v is None else v) for k, v in row.items()})
    try:
        with ds.atomic_write(path, "w") as f:
            f.write(buf.getvalue())
    except OSError as exc:
        raise GlassReconError(f"{path}: cannot write CSV ({exc})") from None
