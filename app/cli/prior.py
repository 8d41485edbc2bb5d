"""``glassrecon prior``: run a local ONNX depth model over a dataset's images.

Writes ``priors/<name>/<stem>.npy`` (float32, the image's size) and
``priors/<name>/prior.json`` (space, model, metric, preset, model SHA-256). Resumable:
samples whose prior already exists are skipped, and every file is written atomically, so
a crash or Ctrl-C never leaves a half-written prior under its final name.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from app.executor import TaskError, add_executor_arguments, executor_options, run_tasks, worker_cached
from glassrecon_core.errors import DatasetError, PriorError
from glassrecon_core.io import dataset as ds
from glassrecon_core.priors import PRESETS, OnnxDepthPrior, Preset

from .common import CliError, clean_temps, existing_dir, list_samples

__all__ = ["register"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "prior",
        help="compute a monocular depth prior for every image with a local ONNX model",
        description=(
            "Run a Depth Anything V2 (dav2), Depth Anything 3 (da3) or MoGe (moge) ONNX export "
            "over DATASET/images and write DATASET/priors/NAME/<stem>.npy plus prior.json. "
            "Samples that already have a prior are skipped (re-run to resume). Nothing is "
            "downloaded: see docs/priors.md for where to get or how to make the .onnx file."
        ),
    )
    p.add_argument("dataset", help="dataset folder (needs images/)")
    p.add_argument("--model", required=True, help="the .onnx file")
    p.add_argument("--preset", required=True, choices=PRESETS,
                   help="model family: input size, normalisation and output handling")
    p.add_argument("--name", required=True,
                   help="prior name: output goes to DATASET/priors/NAME/ (letters, digits, ._-)")
    p.add_argument("--metric", action="store_true",
                   help="the model outputs metric depth in meters (prior.json gets metric: true)")
    p.add_argument("--overwrite", action="store_true",
                   help="recompute every sample, replacing existing files and prior.json")
    p.add_argument("--threads", type=int, default=None,
                   help="onnxruntime CPU threads per worker (default: onnxruntime's choice; "
                   "cores / workers when several workers share this machine)")
    p.add_argument("--input-size", type=int, default=None,
                   help="dynamic-size models only: dav2 short side (default 518), da3 square "
                        "side, a multiple of 14 (default 504), moge short side (default: the "
                        "image's size)")
    p.add_argument("--num-tokens", type=int, default=None,
                   help="moge exports with a num_tokens input only: ViT tokens (default 2500)")
    p.add_argument("--cpu", action="store_true", help="use the CPU even if CUDA is available")
    add_executor_arguments(p)
    p.set_defaults(func=_prior)


@dataclass(frozen=True)
class _ModelSpec:
    """What a worker needs to open the run's model (picklable; the per-process cache key)."""

    model: str
    preset: Preset
    metric: bool
    threads: int | None
    providers: tuple[str, ...] | None
    input_size: int | None
    num_tokens: int | None
    sha256: str


def _runner(spec: _ModelSpec) -> OnnxDepthPrior:
    """The model of ``spec``, opened once per process (a Dask worker keeps it for every
    task), with the providers this machine has (CUDA where available unless --cpu)."""

    def make() -> OnnxDepthPrior:
        r = OnnxDepthPrior(spec.model, preset=spec.preset, metric=spec.metric,
                           threads=spec.threads, input_size=spec.input_size,
                           providers=list(spec.providers) if spec.providers else None,
                           num_tokens=spec.num_tokens)
        if r.model_sha256 != spec.sha256:
            raise PriorError(f"{spec.model} here is not the model the run started with (SHA-256 "
                             "differs): the model must be on storage every worker sees")
        return r

    return worker_cached(("prior", spec), make)


def _same(runner: OnnxDepthPrior) -> OnnxDepthPrior:
    return runner


def _prior_one(spec: _ModelSpec, root: Path, name: str, overwrite: bool,
               stem: str) -> tuple[str, str | None]:
    """One sample, wherever the executor runs it: ("computed", None), ("failed", why) for
    a bad image, or ("model", why) for a model failure (which stops the run)."""
    out = ds.prior_path(root, name, stem)
    try:
        rgb = ds.read_rgb(ds.sample_paths(root, stem).rgb)
    except DatasetError as exc:
        if overwrite:  # never leave the previous model's output for this sample
            out.unlink(missing_ok=True)
        return "failed", str(exc)
    try:
        prior = _runner(spec).predict(rgb)
    except PriorError as exc:
        return "model", str(exc)
    ds.write_prior(root, name, stem, prior.values)
    return "computed", None


def _is_valid_prior(path: Path) -> bool:
    """Cheap check (header only) that ``path`` is a readable 2-D .npy."""
    try:
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError, EOFError):
        return False
    shape = tuple(arr.shape)
    while len(shape) > 2 and shape[0] == 1:  # (1, H, W): leading axes only, as read_array_2d
        shape = shape[1:]
    return len(shape) == 2 and arr.size > 0  # not squeeze: a 1 x W image's prior is 2-D too


def _check_existing(root: Path, name: str, info: ds.PriorInfo, overwrite: bool) -> None:
    """Refuse to mix two models' outputs under one name unless --overwrite."""
    prior_dir = root / ds.PRIORS_DIR / name
    if overwrite or not prior_dir.exists():
        return
    hint = "pass --overwrite to replace it, or choose another --name"
    if not (prior_dir / "prior.json").exists():
        if any(prior_dir.glob("*.npy")):
            raise CliError(f"{prior_dir} holds .npy files but no prior.json; {hint}")
        return
    old = ds.read_prior_info(root, name)
    keys = ("preset", "model_sha256", "input_size", "num_tokens")
    same = (
        old.space == info.space
        and old.metric == info.metric
        and all(old.extra.get(k) == info.extra.get(k) for k in keys)
    )
    if not same:
        made_by = (
            f"model {old.model!r} (preset {old.extra.get('preset')}, {old.space}"
            f"{', metric' if old.metric else ''})"
            if old.extra.get("model_sha256") else "another source (no model_sha256)"
        )
        raise CliError(
            f"prior '{name}' in {prior_dir} was made by {made_by}, not by "
            f"{info.model!r} with these settings; {hint}"
        )


def _prior(args: argparse.Namespace) -> int:
    root = existing_dir(args.dataset).absolute()
    clean_temps(root / ds.PRIORS_DIR)
    stems = list_samples(root, command="prior")
    if not stems:
        raise CliError(f"{root / ds.IMAGES}: no images (.png, .jpg, .jpeg)")
    ds.prior_path(root, args.name, stems[0])  # validates the name before any work
    if args.threads is not None and args.threads < 1:
        raise CliError("--threads must be >= 1")
    if args.input_size is not None and args.input_size < 1:
        raise CliError("--input-size must be >= 1")
    opts = executor_options(args, shared=(root,),
                            writes=(ds.prior_path(root, args.name, stems[0]).parent,))
    # several workers on this machine: cores / workers onnxruntime threads each, by default
    threads = args.threads if args.threads is not None else opts.threads_per_worker()
    runner = OnnxDepthPrior(
        args.model,
        preset=args.preset,
        metric=args.metric,
        threads=threads,
        providers=["CPUExecutionProvider"] if args.cpu else None,
        input_size=args.input_size,
        num_tokens=args.num_tokens,
    )
    extra: dict[str, Any] = {
        "preset": args.preset,
        "model_sha256": runner.model_sha256,
        "input_size": args.input_size,
        "num_tokens": args.num_tokens,
        "source": "glassrecon prior",
    }
    info = ds.PriorInfo(name=args.name, space=runner.space, model=Path(args.model).name,
                        metric=runner.metric, extra=extra)
    _check_existing(root, args.name, info, args.overwrite)
    info_path = ds.write_prior_info(root, info)

    spec = _ModelSpec(str(Path(args.model).absolute()), args.preset, args.metric, threads,
                      ("CPUExecutionProvider",) if args.cpu else None, args.input_size,
                      args.num_tokens, runner.model_sha256)
    if opts.in_process:  # the tasks run here: reuse the model just opened
        worker_cached(("prior", spec), functools.partial(_same, runner))
    del runner  # elsewhere the workers open their own
    todo = [s for s in stems if args.overwrite or not _is_valid_prior(ds.prior_path(root, args.name, s))]
    skipped, computed = len(stems) - len(todo), 0
    failed: list[str] = []
    work = functools.partial(_prior_one, spec, root, args.name, args.overwrite)
    with contextlib.closing(run_tasks(work, todo, desc=f"prior {args.name}", options=opts)) as done:
        for stem, r in done:
            status, why = ("failed", f"worker failed: {r}") if isinstance(r, TaskError) else r
            if status == "model":  # a model failure stops the run: exit 2
                raise PriorError(str(why))
            if status == "failed":
                failed.append(stem)
                tqdm.write(f"skipped {stem}: {why}", file=sys.stderr)
            else:
                computed += 1

    tag = info.space + (", metric" if info.metric else "")
    print(  # noqa: T201
        f"prior '{args.name}' ({args.preset}, {tag}; model {info.model}): {computed} computed, "
        f"{skipped} already present, {len(failed)} failed -> {info_path.parent}"
    )
    if failed:
        print(f"failed samples: {', '.join(failed)}", file=sys.stderr)  # noqa: T201
    return 1 if failed else 0
