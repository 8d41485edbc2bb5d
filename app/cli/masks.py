"""``glassrecon masks import-coco|export-coco``: glass masks from and to COCO files (the
instance-segmentation format CVAT and Label Studio export and import)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from glassrecon_core.errors import reword
from glassrecon_core.io import dataset
from glassrecon_core.io.special import is_special_file
from glassrecon_core.masks.coco import DEFAULT_CATEGORY, export_coco, import_coco, read_coco

from .common import CliError, existing_dir, output_file

__all__ = ["register"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("masks", help="glass masks: COCO import and export",
                       description="Exchange glass masks with CVAT, Label Studio and other tools "
                       "as COCO instance segmentation (see docs/masks.md).")
    msub = p.add_subparsers(dest="masks_command", metavar="ACTION")
    msub.required = True
    i = msub.add_parser(
        "import-coco", help="write masks/<stem>.png from a COCO file",
        description="Match the COCO file's images to samples by file name and write each one's "
        "annotations of the category as its instance mask. Unknown images, other categories and "
        "malformed segmentations are reported per entry. Existing masks are kept unless --overwrite.")
    i.add_argument("dataset", metavar="DATASET")
    i.add_argument("file", metavar="FILE.json")
    i.add_argument("--category", default=DEFAULT_CATEGORY,
                   help=f"the category that is glass (default {DEFAULT_CATEGORY!r})")
    i.add_argument("--overwrite", action="store_true", help="replace existing masks")
    i.add_argument("--dry-run", action="store_true", help="report only, write nothing")
    i.add_argument("--report", metavar="OUT.json", default=None,
                   help="also write the per-entry report as JSON")
    i.set_defaults(func=_import)
    e = msub.add_parser(
        "export-coco", help="write the dataset's masks as a COCO file",
        description="Every sample becomes a COCO image, every glass instance an annotation: "
        "polygons where they are exact, else RLE (--segmentation).")
    e.add_argument("dataset", metavar="DATASET")
    e.add_argument("file", metavar="FILE.json")
    e.add_argument("--category", default=DEFAULT_CATEGORY,
                   help=f"category name of the instances (default {DEFAULT_CATEGORY!r})")
    e.add_argument("--segmentation", choices=("auto", "polygon", "rle"), default="auto",
                   help="auto (default): polygons when they decode exactly, else RLE")
    e.add_argument("--overwrite", action="store_true", help="replace FILE.json if it exists")
    e.set_defaults(func=_export)


def _writable_file(path: str, flag: str) -> Path:
    """``path`` as a file to write: CliError (before any work) when it is a directory.
    ``-`` is standard output; a device or FIFO is written in place (``output_file``)."""
    if Path(path).is_dir():
        raise CliError(f"{flag} {path} is a directory; give a file name")
    return output_file(path, flag)


def _import(args: argparse.Namespace) -> int:
    root = existing_dir(args.dataset)
    report_path = _writable_file(args.report, "--report") if args.report else None
    report = import_coco(root, read_coco(args.file), category=args.category,
                         overwrite=args.overwrite, dry_run=args.dry_run)
    for entry in report.problems:
        where = f" ({entry.stem})" if entry.stem else ""
        message = reword(entry.message, {"overwrite": "--overwrite"})  # the library's word, as a flag
        print(f"{entry.status} {entry.what} {entry.ref}{where}: {message}",  # noqa: T201
              file=sys.stderr)
    if report_path is not None:
        try:
            dataset.write_json(report_path, report.to_json())
        except OSError as exc:
            raise CliError(f"cannot write the report {report_path}: {exc.strerror or exc} "
                           f"(the import itself is done)") from None
    verb = "would write" if args.dry_run else "wrote"
    n_ann = sum(e.what == "annotation" and e.status == "imported" for e in report.entries)
    print(f"{verb} {len(report.written)} mask(s) with {n_ann} instance(s); "  # noqa: T201
          f"{len(report.problems)} entr{'y' if len(report.problems) == 1 else 'ies'} skipped or "
          "refused (listed above). Samples that have annotations need new ground truth: "
          "glassrecon groundtruth DATASET")
    return 0


def _export(args: argparse.Namespace) -> int:
    root = existing_dir(args.dataset)
    out = _writable_file(args.file, "FILE.json")
    if out.exists() and not args.overwrite and not is_special_file(out):
        raise CliError(f"{out} exists (use --overwrite to replace it)")
    data = export_coco(root, category=args.category, mode=args.segmentation)
    try:
        with dataset.atomic_write(out, "w") as f:
            json.dump(data, f)
    except OSError as exc:
        raise CliError(f"cannot write {out}: {exc.strerror or exc}") from None
    n_poly = sum(isinstance(a["segmentation"], list) for a in data["annotations"])
    print(f"wrote {len(data['images'])} image(s), {len(data['annotations'])} instance(s) "  # noqa: T201
          f"({n_poly} as polygons, {len(data['annotations']) - n_poly} as RLE) to {out}")
    return 0
