"""Glass masks as COCO instance segmentation (the format CVAT and Label Studio export).

:func:`export_coco` writes every sample's instances as annotations of one category
(``glass`` by default): ``segmentation`` as polygons where they reproduce the instance
exactly when decoded by ``pycocotools`` (pixel-edge outlines, which COCO decoders fill
exactly), otherwise as uncompressed RLE (``{"counts": [...], "size": [H, W]}``, always
exact); ``bbox`` [x, y, w, h] and ``area`` in pixels; the instance id under
``attributes.glassrecon_id`` so a round trip keeps the ids the annotations point at.

:func:`import_coco` matches COCO images to samples by file name (the base name, then the
stem), decodes polygons, uncompressed and compressed RLE with ``pycocotools`` and writes
``masks/<stem>.png`` (atomically). Existing masks are kept unless ``overwrite``. Unknown
images, other categories, malformed or empty segmentations and size mismatches are
reported per entry (:class:`CocoReport`), never fatal.

COCO coordinates put pixel i on [i, i + 1]; GlassRecon's pixel centres are at integers,
so a COCO point (x, y) is the GlassRecon point (x - 0.5, y - 0.5). ``pycocotools`` is an
optional dependency (``pip install glassrecon[coco]``), imported when used.
"""

from __future__ import annotations

import json
import math
import sys
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core.errors import DatasetError, GlassReconError
from glassrecon_core.io import dataset

from .polygons import MAX_EDGE_ROWS, MAX_INSTANCE_ID, encode_mask_png, mask_for_storage

__all__ = [
    "DEFAULT_CATEGORY",
    "UNMASKED_KEY",
    "CocoEntry",
    "CocoReport",
    "SegmentationMode",
    "decode_segmentation",
    "encode_instance",
    "export_coco",
    "import_coco",
    "read_coco",
]

DEFAULT_CATEGORY = "glass"
#: An image key of GlassRecon's COCO export: the sample had no mask file (not yet masked),
#: as opposed to a mask with no glass; the import writes no mask for such an image.
UNMASKED_KEY = "glassrecon_unmasked"
SegmentationMode = Literal["auto", "polygon", "rle"]


def _mask_utils() -> Any:
    try:
        from pycocotools import mask as mask_utils
    except ImportError:  # pragma: no cover - optional dependency
        raise GlassReconError(
            "COCO interchange needs pycocotools (pip install 'glassrecon[coco]' or "
            "pip install pycocotools)") from None
    return mask_utils


# ---------------------------------------------------------------- one instance


def _uncompressed_rle(binary: npt.NDArray[np.bool_]) -> dict[str, Any]:
    """COCO uncompressed RLE of an (H, W) bool mask: run lengths in column-major order,
    starting with a (possibly empty) run of zeros."""
    flat = np.asarray(binary, dtype=bool).ravel(order="F")
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    bounds = np.concatenate([[0], change, [flat.size]])
    runs = np.diff(bounds).tolist()
    if flat.size and flat[0]:
        runs = [0, *runs]
    return {"counts": [int(r) for r in runs], "size": [int(binary.shape[0]), int(binary.shape[1])]}


def _edge_polygons(binary: npt.NDArray[np.bool_]) -> list[list[float]]:
    """Pixel-edge outlines of each 8-connected part of ``binary`` in COCO coordinates (flat
    [x0, y0, x1, y1, ...]): contours of the 2x upsampled mask, which follow the pixel
    edges a quarter pixel inside."""
    b = np.asarray(binary, dtype=np.uint8)
    up = np.repeat(np.repeat(b, 2, axis=0), 2, axis=1)
    contours, _ = cv2.findContours(up, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    out = []
    for c in contours:
        pts = (c.reshape(-1, 2).astype(np.float64) + 0.5) / 2.0
        while pts.shape[0] < 3:
            pts = np.concatenate([pts, pts[-1:]], axis=0)
        out.append([float(x) for x in pts.ravel()])
    return out


def decode_segmentation(segmentation: Any, height: int, width: int) -> npt.NDArray[np.bool_]:
    """(H, W) bool mask of a COCO ``segmentation``: polygons (a list of flat [x, y, ...]
    lists, 3+ points each), uncompressed RLE (``counts`` a list) or compressed RLE
    (``counts`` a string). Raises GlassReconError saying what is malformed."""
    with warnings.catch_warnings():  # pycocotools' numpy 2 "copy keyword" notice
        warnings.simplefilter("ignore", DeprecationWarning)
        return _decode(segmentation, height, width)


def _decode(segmentation: Any, height: int, width: int) -> npt.NDArray[np.bool_]:
    mu = _mask_utils()
    h, w = int(height), int(width)
    if isinstance(segmentation, list):
        if not segmentation:
            raise GlassReconError("empty polygon list")
        polys = []
        for i, poly in enumerate(segmentation):
            if (not isinstance(poly, list) or len(poly) < 6 or len(poly) % 2
                    or not all(isinstance(x, int | float) and not isinstance(x, bool)
                               and math.isfinite(x) for x in poly)):
                raise GlassReconError(
                    f"polygon {i} must be a flat list of 3 or more x, y pairs of finite numbers")
            xs, ys = poly[0::2], poly[1::2]
            if not (all(-w <= x <= 2 * w for x in xs) and all(-h <= y <= 2 * h for y in ys)):
                raise GlassReconError(
                    f"polygon {i} has points far outside the {w}x{h} image (x must be in "
                    f"[{-w}, {2 * w}], y in [{-h}, {2 * h}])")
            polys.append([float(x) for x in poly])
        # what rasterising costs (pycocotools walks every edge in steps of 1/5 pixel along
        # its longer axis): the API's edge-row bound, on the longer of |dx| and |dy|
        length = 0.0
        for i, poly in enumerate(polys):
            xy = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
            d = np.abs(xy - np.roll(xy, 1, axis=0))
            length += float(np.maximum(d[:, 0], d[:, 1]).sum())
            if length > MAX_EDGE_ROWS:
                raise GlassReconError(
                    f"the polygons' edges are longer than {MAX_EDGE_ROWS} pixels in all (the sum "
                    f"of max(|dx|, |dy|) over every edge, MAX_EDGE_ROWS; polygon {i} goes past "
                    f"it): rasterising them would take too much memory and time")
        rle = mu.merge(mu.frPyObjects(polys, h, w))
    elif isinstance(segmentation, Mapping) and "counts" in segmentation:
        size = segmentation.get("size")
        if (not isinstance(size, list) or len(size) != 2
                or [int(s) if isinstance(s, int) else s for s in size] != [h, w]):
            raise GlassReconError(f"RLE size {size!r} is not the image's [{h}, {w}]")
        counts = segmentation["counts"]
        if isinstance(counts, list):
            if not all(isinstance(c, int) and not isinstance(c, bool) and c >= 0 for c in counts):
                raise GlassReconError("RLE counts must be non-negative integers")
            if sum(counts) != h * w:
                raise GlassReconError(f"RLE counts add up to {sum(counts)}, not {h}x{w} = {h * w}")
            rle = mu.frPyObjects({"counts": counts, "size": [h, w]}, h, w)
        elif isinstance(counts, str | bytes):
            raw = counts.encode() if isinstance(counts, str) else counts
            total = sum(_compressed_counts(raw))
            if total != h * w:
                raise GlassReconError(f"RLE counts add up to {total}, not {h}x{w} = {h * w}")
            rle = {"counts": raw, "size": [h, w]}
        else:
            raise GlassReconError("RLE counts must be a list or a string")
    else:
        raise GlassReconError("segmentation must be a list of polygons or an RLE object")
    try:
        m = mu.decode(rle)
    except Exception as exc:  # pycocotools raises plain exceptions on bad strings
        raise GlassReconError(f"undecodable RLE ({exc})") from None
    m = np.asarray(m)
    if m.ndim == 3:
        m = m[..., 0]
    return m.astype(bool)


def _compressed_counts(raw: bytes) -> list[int]:
    """The run lengths of a COCO compressed RLE string (``rleFrString`` of pycocotools,
    which does not check them: a short or corrupt string decodes to whatever memory holds).
    Raises GlassReconError for a character outside '0'..'o', a cut-off run or a negative
    run length."""
    counts: list[int] = []
    p = 0
    while p < len(raw):
        x, k, more = 0, 0, True
        while more:
            if p >= len(raw):
                raise GlassReconError("compressed RLE counts end inside a run length")
            c = raw[p] - 48
            if not 0 <= c < 64:
                raise GlassReconError(f"compressed RLE counts hold {chr(raw[p])!r} (only '0'..'o')")
            x |= (c & 0x1F) << (5 * k)
            more = bool(c & 0x20)
            p += 1
            k += 1
            if not more and c & 0x10:
                x |= -1 << (5 * k)
        if len(counts) > 2:
            x += counts[-2]
        if x < 0:
            raise GlassReconError(f"compressed RLE run {len(counts)} has a negative length")
        counts.append(x)
    return counts


def encode_instance(binary: npt.NDArray[np.bool_], *, mode: SegmentationMode = "auto"
                    ) -> tuple[Any, bool]:
    """COCO ``segmentation`` of an (H, W) bool instance and whether it decodes to exactly
    those pixels. ``polygon``: pixel-edge outlines (holes are lost); ``rle``: uncompressed
    RLE; ``auto``: the polygons when exact, else the RLE."""
    b = np.asarray(binary, dtype=bool)
    if mode == "rle":
        return _uncompressed_rle(b), True
    polys = _edge_polygons(b)
    exact = bool(polys) and np.array_equal(decode_segmentation(polys, *b.shape), b)
    if mode == "polygon" or exact:
        return polys, exact
    return _uncompressed_rle(b), True


# ---------------------------------------------------------------- export


def export_coco(
    root: str | Path,
    *,
    category: str = DEFAULT_CATEGORY,
    stems: Sequence[str] | None = None,
    mode: SegmentationMode = "auto",
) -> dict[str, Any]:
    """The COCO JSON (a dict) of the samples ``stems`` (default: all) of dataset ``root``:
    every sample is an image (file name = the RGB's base name), every instance of its mask
    an annotation of ``category``; samples without a mask file have no annotations and are
    marked ``"glassrecon_unmasked": true`` (:data:`UNMASKED_KEY`), so that an import keeps
    them unmasked instead of writing an empty ("no glass") mask."""
    if mode not in ("auto", "polygon", "rle"):
        raise GlassReconError(f"unknown segmentation mode {mode!r}: use auto, polygon or rle")
    r = Path(root)
    images: list[dict[str, Any]] = []
    annotations: list[dict[str, Any]] = []
    for image_id, stem in enumerate(stems if stems is not None else dataset.list_stems(r), start=1):
        paths = dataset.sample_paths(r, stem)
        has_mask = paths.mask.is_file()
        if has_mask:
            ids = dataset.read_mask(paths.mask)
            h, w = int(ids.shape[0]), int(ids.shape[1])
        else:
            ids = None
            h, w = dataset.read_rgb(paths.rgb).shape[:2]
        images.append({"id": image_id, "file_name": paths.rgb.name, "width": int(w),
                       "height": int(h), **({} if has_mask else {UNMASKED_KEY: True})})
        if ids is None:
            continue
        for mid in (int(i) for i in np.unique(ids) if i != 0):
            b = ids == mid
            seg, _exact = encode_instance(b, mode=mode)
            rows, cols = np.nonzero(b)
            x0, y0 = int(cols.min()), int(rows.min())
            annotations.append({
                "id": len(annotations) + 1,
                "image_id": image_id,
                "category_id": 1,
                "segmentation": seg,
                "area": int(b.sum()),
                "bbox": [x0, y0, int(cols.max()) + 1 - x0, int(rows.max()) + 1 - y0],
                "iscrowd": 0,
                "attributes": {"glassrecon_id": mid},
            })
    return {
        "info": {"description": f"GlassRecon glass masks of {r.name}", "version": "1.0"},
        "licenses": [],
        "images": images,
        "annotations": annotations,
        "categories": [{"id": 1, "name": category, "supercategory": ""}],
    }


# ---------------------------------------------------------------- import


@dataclass(frozen=True)
class CocoEntry:
    """One line of an import report: ``what`` is "image" or "annotation", ``ref`` the
    COCO file name or annotation id, ``status`` "imported" | "skipped" | "error"."""

    what: Literal["image", "annotation"]
    ref: str
    status: Literal["imported", "skipped", "error"]
    message: str
    stem: str | None = None

    def to_json(self) -> dict[str, Any]:
        return {"what": self.what, "ref": self.ref, "status": self.status,
                "message": self.message, "stem": self.stem}


@dataclass(frozen=True)
class CocoReport:
    """What :func:`import_coco` did: ``written`` stems whose mask was written, every
    problem (and every import) as a :class:`CocoEntry`."""

    written: tuple[str, ...]
    entries: tuple[CocoEntry, ...] = field(default_factory=tuple)

    @property
    def problems(self) -> list[CocoEntry]:
        return [e for e in self.entries if e.status != "imported"]

    def to_json(self) -> dict[str, Any]:
        return {"written": list(self.written), "entries": [e.to_json() for e in self.entries]}


def read_coco(path: str | Path) -> dict[str, Any]:
    """Parse a COCO JSON file; DatasetError names the file when it is not one."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except RecursionError:
        raise DatasetError(f"{p}: not a readable JSON file (arrays and objects nested deeper "
                           f"than the JSON parser allows, about {sys.getrecursionlimit()} "
                           f"levels)") from None
    except (OSError, ValueError) as exc:  # UnicodeDecodeError, JSONDecodeError, long integers
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DatasetError(f"{p}: not a readable JSON file ({why})") from None
    if not isinstance(data, dict) or not isinstance(data.get("images"), list) \
            or not isinstance(data.get("annotations", []), list) \
            or not isinstance(data.get("categories", []), list):
        raise DatasetError(f"{p}: not a COCO file (needs 'images', 'annotations', 'categories' lists)")
    return data


def _ref(x: Any) -> int | str | None:
    """A COCO id usable as a key (an integer or a string), else None."""
    return x if isinstance(x, int | str) and not isinstance(x, bool) else None


def _order(a: Mapping[str, Any]) -> tuple[int, int | str]:
    """Annotations are drawn in id order: integers first, then strings, then the rest."""
    ref = _ref(a.get("id"))
    return (0, ref) if isinstance(ref, int) else (1, ref) if isinstance(ref, str) else (2, "")


def _assign_ids(anns: list[dict[str, Any]]) -> list[int]:
    """Instance ids of an image's annotations: their ``attributes.glassrecon_id`` when every
    one has a distinct id in 1..255 (not 255 alone: that reads as a binary mask), else
    1..K in order."""
    ids = []
    for a in anns:
        attrs = a.get("attributes")
        gid = attrs.get("glassrecon_id") if isinstance(attrs, Mapping) else None
        if not isinstance(gid, int) or isinstance(gid, bool) or not 1 <= gid <= MAX_INSTANCE_ID:
            break
        ids.append(gid)
    if len(ids) == len(anns) and len(set(ids)) == len(ids) and ids != [MAX_INSTANCE_ID]:
        return ids
    return list(range(1, len(anns) + 1))


def import_coco(
    root: str | Path,
    data: Mapping[str, Any],
    *,
    category: str = DEFAULT_CATEGORY,
    overwrite: bool = False,
    dry_run: bool = False,
) -> CocoReport:
    """Write the masks of a COCO file ``data`` (see :func:`read_coco`) into dataset
    ``root``: for every image that matches a sample, the union of its ``category``
    annotations as an instance mask (later annotations over earlier ones). Returns the
    per-entry report; with ``dry_run`` nothing is written.

    The stages: the category's ids, the annotations grouped by image, then per image its
    sample found and checked, its annotations decoded, the instance mask composed and
    written atomically."""
    r = Path(root)
    chosen = _category_ids(data, category)
    stems = set(dataset.list_stems(r))
    entries: list[CocoEntry] = []
    by_image, uses = _group_annotations(data, entries)
    written = []
    seen_stems: dict[str, str] = {}
    for img in data.get("images", []):
        target = _coco_target(img, r, stems, by_image, uses, seen_stems, entries, overwrite=overwrite)
        if target is None:
            continue
        name, stem, anns, paths, (h, w) = target
        good, refused = _decode_annotations(anns, chosen, category, h, w, stem, entries)
        if len(good) > MAX_INSTANCE_ID:
            entries.append(CocoEntry("image", name, "error",
                                     f"{len(good)} instances; a uint8 mask holds at most {MAX_INSTANCE_ID}",
                                     stem))
            continue
        if refused and not good:  # an unreadable file must not blank a mask
            entries.append(CocoEntry("image", name, "error",
                                     f"none of its {refused} {category!r} annotation(s) could be "
                                     f"read; {paths.mask} left as it is", stem))
            continue
        out, pixels = _compose_mask(good, h, w, stem, entries)
        stored = mask_for_storage(out, field=name)
        if not dry_run:
            with dataset.atomic_write(paths.mask) as f:
                f.write(encode_mask_png(stored))
        written.append(stem)
        entries.append(CocoEntry("image", name, "imported",
                                 f"{sum(px > 0 for px in pixels)} instance(s) -> {paths.mask}",
                                 stem))
    for image_id, anns in by_image.items():
        for a in anns:
            entries.append(CocoEntry("annotation", str(a.get("id")), "error",
                                     f"image_id {image_id!r} is not among the images"))
    return CocoReport(written=tuple(written), entries=tuple(entries))


def _category_ids(data: Mapping[str, Any], category: str) -> set[int | str]:
    """The ids of the COCO categories named ``category``; GlassReconError when there is
    none, or none with an integer (or string) id."""
    cats = [c for c in data.get("categories", []) if isinstance(c, Mapping)]
    named = [c.get("id") for c in cats if c.get("name") == category]
    chosen = {ref for ref in map(_ref, named) if ref is not None}
    if named and not chosen:
        raise GlassReconError(f"the COCO category {category!r} needs an integer id, got "
                              f"{', '.join(repr(x) for x in named)}")
    if not chosen:
        names = ", ".join(repr(c.get("name")) for c in cats) or "none"
        raise GlassReconError(f"the COCO file has no category named {category!r} (categories: {names})")
    return chosen


def _group_annotations(data: Mapping[str, Any], entries: list[CocoEntry],
                       ) -> tuple[dict[Any, list[dict[str, Any]]], dict[int | str, int]]:
    """The annotations by image id (a malformed one is an error entry) and how many images
    use each id."""
    by_image: dict[Any, list[dict[str, Any]]] = {}
    for a in data.get("annotations", []):
        if not isinstance(a, Mapping):
            entries.append(CocoEntry("annotation", "?", "error", "not a JSON object"))
            continue
        image_ref = _ref(a.get("image_id"))
        if image_ref is None:
            entries.append(CocoEntry("annotation", str(a.get("id")), "error",
                                     f"image_id {a.get('image_id')!r} must be an integer or a string"))
            continue
        by_image.setdefault(image_ref, []).append(dict(a))
    uses: dict[int | str, int] = {}
    for img in data.get("images", []):
        if not isinstance(img, Mapping):
            continue
        ref = _ref(img.get("id"))
        if ref is not None:
            uses[ref] = uses.get(ref, 0) + 1
    return by_image, uses


def _coco_target(img: Any, r: Path, stems: set[str], by_image: dict[Any, list[dict[str, Any]]],
                 uses: dict[int | str, int], seen_stems: dict[str, str], entries: list[CocoEntry], *,
                 overwrite: bool) -> tuple[str, str, list[dict[str, Any]], dataset.SamplePaths,
                                           tuple[int, int]] | None:
    """The sample a COCO image is for: (file name, stem, its annotations in order, the
    sample's paths, its (H, W)); None with an entry saying why when it is not written (no
    such sample, an id used twice, a size that differs, a mask kept without ``overwrite``)."""
    if not isinstance(img, Mapping):
        entries.append(CocoEntry("image", "?", "error", "not a JSON object"))
        return None
    name = str(img.get("file_name", ""))
    base = name.replace("\\", "/").rsplit("/", 1)[-1]
    stem = Path(base).stem
    image_ref = _ref(img.get("id"))
    if image_ref is None:
        entries.append(CocoEntry("image", name, "error",
                                 f"id {img.get('id')!r} must be an integer or a string"))
        return None
    if uses[image_ref] > 1:  # whose annotations are whose cannot be told: none is written
        n_anns = len(by_image.pop(image_ref, []))
        entries.append(CocoEntry("image", name, "error",
                                 f"image id {image_ref!r} is used by {uses[image_ref]} images "
                                 f"({n_anns} annotation(s) ignored)"))
        return None
    anns = sorted(by_image.pop(image_ref, []), key=_order)
    if img.get(UNMASKED_KEY) is True and not anns:  # exported from a sample without a mask
        entries.append(CocoEntry("image", name, "skipped",
                                 "not masked where it was exported (no glass marked yet): no "
                                 "mask written", stem if stem in stems else None))
        return None
    if stem not in stems:
        entries.append(CocoEntry("image", name, "skipped",
                                 f"no sample named {stem!r} in {r} ({len(anns)} annotation(s) ignored)"))
        return None
    if stem in seen_stems:
        entries.append(CocoEntry("image", name, "skipped",
                                 f"sample {stem!r} was already matched by {seen_stems[stem]!r}", stem))
        return None
    seen_stems[stem] = name
    paths = dataset.sample_paths(r, stem)
    try:
        h, w = dataset.read_rgb(paths.rgb).shape[:2]
    except DatasetError as exc:
        entries.append(CocoEntry("image", name, "error", str(exc), stem))
        return None
    if (img.get("width"), img.get("height")) != (w, h):
        entries.append(CocoEntry("image", name, "error",
                                 f"COCO size {img.get('width')}x{img.get('height')} but the "
                                 f"sample's image is {w}x{h}", stem))
        return None
    if paths.mask.exists() and not overwrite:
        entries.append(CocoEntry("image", name, "skipped",
                                 f"{paths.mask} exists (use `overwrite` to replace it)", stem))
        return None
    return name, stem, anns, paths, (h, w)


def _decode_annotations(anns: list[dict[str, Any]], chosen: set[int | str], category: str, h: int, w: int,
                        stem: str, entries: list[CocoEntry],
                        ) -> tuple[list[tuple[dict[str, Any], npt.NDArray[np.bool_]]], int]:
    """The ``category`` annotations of one image with their (H, W) bool masks (another
    category, an empty or malformed segmentation: an entry), and how many were malformed."""
    good: list[tuple[dict[str, Any], npt.NDArray[np.bool_]]] = []
    refused = 0
    for a in anns:
        ref = str(a.get("id"))
        if _ref(a.get("category_id")) not in chosen:
            entries.append(CocoEntry("annotation", ref, "skipped",
                                     f"category {a.get('category_id')!r} is not {category!r}", stem))
            continue
        try:
            m = decode_segmentation(a.get("segmentation"), h, w)
        except GlassReconError as exc:
            entries.append(CocoEntry("annotation", ref, "error", f"malformed segmentation: {exc}",
                                     stem))
            refused += 1
            continue
        if not m.any():
            entries.append(CocoEntry("annotation", ref, "skipped", "empty segmentation", stem))
            continue
        good.append((a, m))
    return good, refused


def _compose_mask(good: list[tuple[dict[str, Any], npt.NDArray[np.bool_]]], h: int, w: int, stem: str,
                  entries: list[CocoEntry]) -> tuple[npt.NDArray[np.uint8], list[int]]:
    """The (H, W) uint8 instance mask of the decoded annotations (later over earlier; ids
    from :func:`_assign_ids`, a lone 255 renumbered 1 so it does not read as binary) and the
    pixels each kept; an entry per annotation (imported, or covered by later ones)."""
    ids = _assign_ids([a for a, _ in good])
    out = np.zeros((h, w), np.uint8)
    for mid, (_a, m) in zip(ids, good, strict=True):
        out[m] = mid
    left = np.bincount(out.ravel(), minlength=MAX_INSTANCE_ID + 1)
    pixels = [int(left[mid]) for mid in ids]
    if np.flatnonzero(left).tolist() == [0, MAX_INSTANCE_ID]:  # would read back as binary
        out[out == MAX_INSTANCE_ID] = 1  # the only instance left (the others are covered)
        ids = [1 if mid == MAX_INSTANCE_ID else mid for mid in ids]
    for mid, px, (a, _m) in zip(ids, pixels, good, strict=True):
        if px:
            entries.append(CocoEntry("annotation", str(a.get("id")), "imported",
                                     f"instance {mid}, {px} px", stem))
        else:
            entries.append(CocoEntry("annotation", str(a.get("id")), "skipped",
                                     "covered entirely by later annotations", stem))
    return out, pixels
