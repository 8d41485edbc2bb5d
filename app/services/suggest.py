"""Suggested frame points and planes of one sample, for the annotate page.

:meth:`SuggestService.suggest` runs :func:`glassrecon_core.suggest.suggest_sample` on the
sample's sensor depth and glass mask (the decoded sample comes from the shared
:class:`~app.services.samples.SampleStore`) and adds, per instance, the ``fit`` of the
suggested points exactly as ``POST /api/samples/{stem}/fit`` would answer it (the "live
fit" the page shows with the ghost points). Nothing is saved to the dataset.

Results are cached like the compare page's alignments (:mod:`app.services.compare`): on
disk under ``DATASET/.glassrecon/suggest-cache/<stem>/<key>.json`` and in a small
in-memory LRU, keyed by the stem, the code version (the core's version and a hash of every
core source, as for the compare cache) and the signature (mtime, size, inode) of the
RGB, sensor depth, intrinsics and mask files plus the depth scale settings, so a changed
file is never served stale: a mask drawn in the browser (``PUT .../mask`` replaces
``masks/<stem>.png``) gives a new key. A sample without a mask file answers an empty
list with the reason, uncached.
"""

from __future__ import annotations

import hashlib
import json
import logging
import threading
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from app.errors import NotFound
from app.services.annotations import fit_in_window, fit_to_json
from app.services.cache import CODE_VERSION, prune, read_json_entry
from app.services.samples import SampleStore, StemLocks, file_signature
from glassrecon_core import suggest as suggest_mod
from glassrecon_core import tolerances as tol
from glassrecon_core.io import dataset

__all__ = ["CACHE_SUBDIR", "CODE_VERSION", "SuggestService"]

log = logging.getLogger("glassrecon.app")

#: Folder under ``DATASET/.glassrecon`` holding the cached suggestions.
CACHE_SUBDIR = "suggest-cache"
#: Cached files kept per sample; older ones are deleted.
KEEP_PER_STEM = 2


class SuggestService:
    """Suggestions of one dataset's samples (thread-safe)."""

    def __init__(self, store: SampleStore, cache_root: Path, *, memory_size: int = 32) -> None:
        self.store = store
        self.root = store.root
        self.cache_root = Path(cache_root)
        self.memory_size = memory_size
        self._locks = StemLocks()
        self._mem_lock = threading.Lock()
        self._mem: OrderedDict[str, dict[str, Any]] = OrderedDict()
        #: counters for tests and logs: suggestions computed / served from a cache
        self.computed = 0
        self.hits = 0

    def _key(self, stem: str) -> tuple[str, bool]:
        """(cache key, whether the sample has a mask); NotFound for an unknown stem."""
        p = self.store.paths(stem)  # validates the stem (422)
        rgb = file_signature(p.rgb)
        if rgb[2] < 0:
            raise NotFound(f"no sample named {stem!r}")
        files = (rgb, *(file_signature(f) for f in (p.sensor_depth, p.intrinsics, p.mask)))
        blob = json.dumps([stem, CODE_VERSION, repr(files), self.store.depth_scale,
                           self.store.default_depth_scale])
        return hashlib.sha1(blob.encode()).hexdigest()[:20], files[3][2] >= 0

    def suggest(self, stem: str) -> dict[str, Any]:
        """The body of ``POST /api/samples/{stem}/suggest``: ``instances`` (annotation
        format plus plane, rms_mm, confidence, warnings, diagnostics and ``fit``),
        ``reason`` (why there are none: no mask, or a mask without glass), ``ring_px``,
        ``confident_threshold``, ``seconds`` (compute time), ``cached``. NotFound for an
        unknown sample; DatasetError (422) for a broken file."""
        key, has_mask = self._key(stem)
        if not has_mask:
            return {"stem": stem, "instances": [], "cached": False, "seconds": 0.0,
                    "reason": f"sample {stem!r} has no glass mask "
                              f"({dataset.MASKS}/{stem}.png): nothing to suggest",
                    "ring_px": None, "confident_threshold": tol.SUGGEST_CONFIDENT,
                    "code_version": CODE_VERSION}
        with self._mem_lock:
            hit = self._mem.get(key)
            if hit is not None:
                self._mem.move_to_end(key)
        cached = hit is not None
        if hit is None:
            with self._locks.hold(key):
                hit = self._read(stem, key)
                cached = hit is not None
                if hit is None:
                    hit = self._compute(stem, key)
            with self._mem_lock:
                self._mem[key] = hit
                while len(self._mem) > self.memory_size:
                    self._mem.popitem(last=False)
        if cached:
            self.hits += 1
        return {**hit, "cached": cached}

    def points_of(self, stem: str) -> dict[int, npt.NDArray[np.float64]]:
        """{mask_id: (M, 2) float64 suggested pixels (u, v)} of ``stem`` (M = 0: none
        could be chosen; no entry without a mask), from the same cache as :meth:`suggest`."""
        return {int(i["mask_id"]): np.asarray(i["points"], dtype=np.float64).reshape(-1, 2)
                for i in self.suggest(stem)["instances"]}

    def _path(self, stem: str, key: str) -> Path:
        return self.cache_root / CACHE_SUBDIR / stem / f"{key}.json"

    def _read(self, stem: str, key: str) -> dict[str, Any] | None:
        return read_json_entry(self._path(stem, key), CODE_VERSION, what="suggestion cache")

    def _compute(self, stem: str, key: str) -> dict[str, Any]:
        t0 = time.perf_counter()
        loaded = self.store.load(stem)
        s = loaded.sample
        sug = suggest_mod.suggest_sample(s.depth_m, s.mask, s.intrinsics, boxes=loaded.boxes)
        items = []
        for i, inst in enumerate(sug.instances):
            item = inst.to_json()
            item["fit"] = (fit_to_json(fit_in_window(loaded, inst.points_uv, mask_id=inst.mask_id), i)
                           if inst.points_uv.shape[0] else None)
            items.append(item)
        body = {"stem": stem, "instances": items, "reason": sug.reason, "ring_px": sug.ring_px,
                "confident_threshold": tol.SUGGEST_CONFIDENT, "code_version": CODE_VERSION,
                "seconds": round(time.perf_counter() - t0, 4)}
        self.computed += 1
        try:
            dataset.write_json(self._path(stem, key), body)
            self._prune(stem)
        except OSError as exc:  # a read-only dataset still works, uncached
            log.warning("cannot write the suggestion cache for %s: %s", stem, exc)
        return body

    def _prune(self, stem: str) -> None:
        prune(self.cache_root / CACHE_SUBDIR / stem, "*.json", KEEP_PER_STEM)
