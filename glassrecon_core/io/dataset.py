"""Read and write datasets in the GlassRecon layout (see ``docs/design.md``).

```
<dataset>/images/<stem>.png|.jpg            RGB
<dataset>/sensor_depths/<stem>.png          uint16; meters = value / depth_scale; 0 = no reading
<dataset>/masks/<stem>.png                  uint8; 0 = not glass; binary (255) or ids 1..K
<dataset>/intrinsics/<stem>.json            fx, fy, cx, cy (+ width, height, depth_scale) or K
<dataset>/annotations/<stem>.json           {"instances": [{"mask_id", "points"}]}
<dataset>/evaluation_depths/depths_npy/<stem>.npy   float32 GT meters; 0 = excluded
<dataset>/completed_depths/<stem>.npy       float32 meters
```

Every error is a :class:`~glassrecon_core.errors.DatasetError` that names the file.
Writes are atomic (temporary file ``.<name>.<8 random chars>.tmp`` in the same folder,
fsynced, then renamed), so a crash never leaves a half-written file under its final name;
:func:`remove_stale_temps` removes the temporary files a crash left behind. Files get the
mode a plain ``open()`` would give them (``0o666`` less the umask, default ACLs applied by
the kernel), not ``mkstemp``'s 0600. :class:`StagedFiles` writes several files as one
unit (all staged first, then all renamed), for callers that must commit something else
(a database transaction) in between; its errors are :class:`WriteFailed`.
"""

from __future__ import annotations

import errno
import glob
import io
import json
import os
import re
import secrets
import stat
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, ClassVar, Self

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core.annotation import Annotation, annotation_to_json, load_annotation
from glassrecon_core.camera import Intrinsics, load_intrinsics
from glassrecon_core.conventions import SPACES, Space
from glassrecon_core.errors import DatasetError, IntrinsicsError
from glassrecon_core.io.special import is_special_file, write_in_place
from glassrecon_core.matching import instance_ids

__all__ = [
    "DEFAULT_DEPTH_SCALE",
    "Sample",
    "SamplePaths",
    "StagedFiles",
    "TEMP_GRACE_S",
    "TEMP_NAME_RE",
    "WriteFailed",
    "atomic_write",
    "create_temp",
    "PriorInfo",
    "PriorName",
    "Stem",
    "list_priors",
    "list_stems",
    "prior_path",
    "read_prior",
    "read_prior_info",
    "load_sample",
    "read_array_2d",
    "read_depth_png",
    "read_gt",
    "read_mask",
    "read_rgb",
    "remove_stale_temps",
    "sample_paths",
    "validate_prior_name",
    "validate_stem",
    "write_annotation",
    "write_depth_png",
    "write_json",
    "write_npy",
    "write_prior",
    "write_prior_info",
    "write_sample",
]

#: Sensor units per meter when neither the sample nor the caller says (Matterport3D: 0.25 mm).
DEFAULT_DEPTH_SCALE = 4000.0
_IMAGE_EXTS = (".png", ".jpg", ".jpeg")
# validated with fullmatch: "$" would also accept a trailing newline
_STEM_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,199}")

IMAGES = "images"
SENSOR_DEPTHS = "sensor_depths"
MASKS = "masks"
INTRINSICS = "intrinsics"
ANNOTATIONS = "annotations"
GT_DIR = "evaluation_depths/depths_npy"
COMPLETED_DIR = "completed_depths"
PRIORS_DIR = "priors"
_PRIOR_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")


class _CheckedName(str):
    """A ``str`` checked once where it enters: :meth:`_pattern` matched whole, no ``..``.
    ``Cls(text)`` / ``Cls.parse(text)`` raise DatasetError ("invalid <_NOUN> ...")
    otherwise; a value of the class given again is returned as is."""

    __slots__ = ()
    _NOUN: ClassVar[str]

    @staticmethod
    def _pattern() -> re.Pattern[str]:  # the module's, read at each check
        raise NotImplementedError

    def __new__(cls, text: str) -> Self:
        if type(text) is cls:
            return text
        if not isinstance(text, str) or not cls._pattern().fullmatch(text) or ".." in text:
            raise DatasetError(f"invalid {cls._NOUN} {text!r}: use letters, digits, '.', '_', '-'")
        return super().__new__(cls, text)

    @classmethod
    def parse(cls, text: str) -> Self:
        """``text`` as this class, or DatasetError."""
        return cls(text)


class Stem(_CheckedName):
    """A sample name, checked once where it enters (a route's path parameter):
    a safe file stem (a letter or digit, then letters, digits, ``._-``, at most 200; no
    ``..``, slashes or absolute paths). A ``str``; what takes a Stem (``sample_paths``,
    ``prior_path``, the app's services) trusts it and checks nothing again. A parameter
    type: what is stored (``SamplePaths.stem``, ``Sample.stem``) stays a plain str.

    ``Stem(text)`` / ``Stem.parse(text)`` raise DatasetError ("invalid sample name ...")
    for anything else; a Stem given again is returned as is."""

    __slots__ = ()
    _NOUN = "sample name"

    @staticmethod
    def _pattern() -> re.Pattern[str]:
        return _STEM_RE


class PriorName(_CheckedName):
    """A prior's folder name (``priors/<name>/``), checked once as :class:`Stem` is: a
    letter or digit, then letters, digits, ``._-``, at most 64, no ``..``.
    ``PriorName(text)`` / ``PriorName.parse(text)`` raise DatasetError otherwise."""

    __slots__ = ()
    _NOUN = "prior name"

    @staticmethod
    def _pattern() -> re.Pattern[str]:
        return _PRIOR_NAME_RE


def validate_stem(stem: str) -> str:
    """Return ``stem`` (a plain str) if it is a safe file stem (letters, digits, ``._-``; no
    ``..``, slashes or absolute paths; the rule of :class:`Stem`), else raise DatasetError."""
    return str(Stem(stem))


@dataclass(frozen=True)
class SamplePaths:
    """Where each part of sample ``stem`` lives (files may not exist)."""

    root: Path
    stem: str
    rgb: Path
    sensor_depth: Path
    mask: Path
    intrinsics: Path
    annotation: Path
    gt: Path
    completed: Path


def sample_paths(root: str | Path, stem: str) -> SamplePaths:
    """Paths of sample ``stem`` in dataset ``root``; the RGB may be .png, .jpg or .jpeg.
    A :class:`Stem` is taken as it is; any other text is checked (DatasetError).
    ``SamplePaths.stem`` is a plain str (data, as ``Sample.stem``: encoders that refuse str
    subclasses, such as viser's, get what they always got)."""
    r = Path(root)
    stem = str(Stem(stem))
    rgb = r / IMAGES / f"{stem}.png"
    for ext in _IMAGE_EXTS:
        cand = r / IMAGES / f"{stem}{ext}"
        if cand.exists():
            rgb = cand
            break
    else:  # camera files are often .JPG / .PNG: match the suffix case-insensitively
        img_dir = r / IMAGES
        found = sorted(
            (p for p in img_dir.glob(f"{glob.escape(stem)}.*") if p.stem == stem
             and p.suffix.lower() in _IMAGE_EXTS),
            key=lambda p: _IMAGE_EXTS.index(p.suffix.lower()),
        ) if img_dir.is_dir() else []
        if found:
            rgb = found[0]
    intr = r / INTRINSICS / f"{stem}.json"
    if not intr.exists() and (r / INTRINSICS / f"{stem}.conf").exists():
        intr = r / INTRINSICS / f"{stem}.conf"
    return SamplePaths(
        root=r,
        stem=stem,
        rgb=rgb,
        sensor_depth=r / SENSOR_DEPTHS / f"{stem}.png",
        mask=r / MASKS / f"{stem}.png",
        intrinsics=intr,
        annotation=r / ANNOTATIONS / f"{stem}.json",
        gt=r / GT_DIR / f"{stem}.npy",
        completed=r / COMPLETED_DIR / f"{stem}.npy",
    )


def list_stems(root: str | Path) -> list[str]:
    """Sorted stems of every RGB image in ``root/images``. Raises if the folder is missing."""
    img_dir = Path(root) / IMAGES
    if not img_dir.is_dir():
        raise DatasetError(f"{img_dir}: not found (a dataset needs an images/ folder)")
    stems = {
        p.stem
        for p in img_dir.iterdir()
        if p.suffix.lower() in _IMAGE_EXTS and p.is_file() and _STEM_RE.fullmatch(p.stem)
        and ".." not in p.stem  # the same rule as validate_stem
    }
    return sorted(stems)


def _imread(path: Path, flags: int, what: str) -> npt.NDArray[Any]:
    if not path.exists():
        raise DatasetError(f"{path}: {what} not found")
    data = np.fromfile(str(path), dtype=np.uint8)
    img = cv2.imdecode(data, flags) if data.size else None
    if img is None:
        raise DatasetError(f"{path}: unreadable {what} (not a valid image file)")
    return img


def read_rgb(path: str | Path) -> npt.NDArray[np.uint8]:
    """RGB image (H, W, 3) uint8, RGB order. Grey images are expanded to 3 channels;
    16-bit images are scaled to 8 bits; alpha is dropped."""
    p = Path(path)
    img = _imread(p, cv2.IMREAD_UNCHANGED, "RGB image")
    if img.dtype == np.uint16:
        img = (img / 257.0).round().astype(np.uint8)
    if img.dtype != np.uint8:
        raise DatasetError(f"{p}: RGB image must be 8 or 16 bit, got {img.dtype}")
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    else:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    return np.ascontiguousarray(img)


def read_depth_png(path: str | Path, depth_scale: float) -> npt.NDArray[np.float32]:
    """Sensor depth (H, W) float32 meters from a uint16 PNG (value / depth_scale); 0 = none."""
    p = Path(path)
    if not depth_scale > 0:
        raise DatasetError(f"{p}: depth_scale must be positive, got {depth_scale}")
    img = _imread(p, cv2.IMREAD_UNCHANGED, "sensor depth")
    if img.ndim != 2:
        raise DatasetError(f"{p}: sensor depth must be single-channel, got {img.shape[2]} channels")
    if img.dtype != np.uint16:
        raise DatasetError(
            f"{p}: sensor depth must be a 16-bit PNG (uint16), got {img.dtype}; an 8-bit image "
            "cannot hold depth in sensor units")
    return (img.astype(np.float32) / np.float32(depth_scale)).astype(np.float32)


def write_depth_png(
    path: str | Path, depth_m: npt.NDArray[np.floating[Any]], depth_scale: float
) -> None:
    """Write depth (H, W) meters as uint16 PNG (round(m * depth_scale)); invalid -> 0.

    Values beyond the uint16 range are written as 0 (no reading) rather than clipped."""
    d = np.asarray(depth_m, dtype=np.float64)
    units = np.where(np.isfinite(d) & (d > 0), np.round(d * depth_scale), 0.0)
    units = np.where(units > 65535, 0.0, units)
    ok, buf = cv2.imencode(".png", units.astype(np.uint16))
    if not ok:  # pragma: no cover - cv2 failure
        raise DatasetError(f"{path}: could not encode depth PNG")
    with atomic_write(path) as f:
        f.write(buf.tobytes())


def read_mask(path: str | Path) -> npt.NDArray[np.int32]:
    """Instance mask (H, W) int32: 0 = not glass, 1..K instances (binary masks split by
    8-connected components, ids in raster order of first pixel)."""
    p = Path(path)
    img = _imread(p, cv2.IMREAD_UNCHANGED, "glass mask")
    if img.ndim == 3:
        if not (np.all(img[..., 0] == img[..., 1]) and np.all(img[..., 1] == img[..., 2])):
            raise DatasetError(f"{p}: glass mask must be single-channel (got a colour image)")
        img = img[..., 0]
    return instance_ids(img)


def read_gt(path: str | Path) -> npt.NDArray[np.float32]:
    """Ground-truth depth (H, W) float32 meters from .npy; 0 = excluded. NaN is an error."""
    p = Path(path)
    if not p.exists():
        raise DatasetError(f"{p}: ground-truth depth not found")
    try:
        arr = np.load(p, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise DatasetError(f"{p}: unreadable .npy ({exc or 'empty or truncated'})") from exc
    if arr.ndim != 2 or not np.issubdtype(arr.dtype, np.floating):
        raise DatasetError(f"{p}: depth must be a 2-D float array, got {arr.dtype} {arr.shape}")
    if np.isnan(arr).any():
        raise DatasetError(f"{p}: contains NaN ({int(np.isnan(arr).sum())} pixels); use 0 to exclude")
    return arr.astype(np.float32)


#: Name of the temporary file of a write of ``NAME``: ``.NAME.<8 random characters>.tmp``
#: (the random part from ``[a-z0-9_]``, as ``tempfile.mkstemp`` made them before), or
#: ``.tmp.ply`` for writers that need the extension (Open3D).
TEMP_NAME_RE = re.compile(r"\.(?P<name>.+)\.[a-z0-9_]{8}\.tmp(?:\.ply)?")
#: Temporary files younger than this (seconds, by mtime) may belong to a write in progress
#: in another process; :func:`remove_stale_temps` leaves them alone.
TEMP_GRACE_S = 600.0
_TEMP_CHARS = "abcdefghijklmnopqrstuvwxyz0123456789_"
_FILE_MODE = 0o666  # what open() asks for; the kernel takes the umask (and default ACLs) off


class WriteFailed(OSError):
    """A file could not be written (disk full, read-only or missing folder, permission).

    An ``OSError`` with the cause's ``errno`` and ``strerror``; ``filename`` (and ``path``)
    is the file that was being written, not its temporary file. Not a user error: nothing
    in the data is wrong, the storage is."""

    @property
    def path(self) -> Path:
        return Path(str(self.filename))


def create_temp(path: Path, suffix: str = ".tmp") -> tuple[int, Path]:
    """Create ``.NAME.RANDOM<suffix>`` (:data:`TEMP_NAME_RE`) beside ``path`` exclusively,
    with the mode a plain ``open()`` gives a new file (unlike ``mkstemp``, which forces
    0600). Returns the open file descriptor (write-only) and the path."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0) \
        | getattr(os, "O_BINARY", 0)
    for _ in range(100):
        rand = "".join(secrets.choice(_TEMP_CHARS) for _ in range(8))
        tmp = path.parent / f".{path.name}.{rand}{suffix}"
        try:
            return os.open(tmp, flags, _FILE_MODE), tmp
        except FileExistsError:
            continue
    raise FileExistsError(errno.EEXIST, "no free temporary file name", str(path.parent))


def _unlink_quietly(path: Path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


@contextmanager
def atomic_write(path: str | Path, mode: str = "wb") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on success rename it onto ``path``
    (fsynced), on error delete it. The final name never holds a partial file. The file
    gets the mode a plain ``open()`` would give it (``0o666`` less the umask).

    A target that is not a regular file (:func:`~glassrecon_core.io.special.is_special_file`:
    ``/dev/null``, ``/dev/stdout``, a FIFO, ...) is never replaced: the content is kept in
    memory and written to it in place once the block ends without error (nothing on error)."""
    p = Path(path)
    if is_special_file(p):
        buf: io.BytesIO | io.StringIO = io.BytesIO() if "b" in mode else io.StringIO()
        yield buf
        value = buf.getvalue()
        write_in_place(p, value.encode("utf-8") if isinstance(value, str) else value)
        return
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = create_temp(p)
    try:
        with os.fdopen(fd, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
        _fsync_dir(p.parent)
    except BaseException:
        _unlink_quietly(tmp)
        raise


class StagedFiles:
    """Files written as one unit: :meth:`stage` writes each to a temporary file beside its
    target (fsynced), :meth:`commit` renames them all onto their targets, :meth:`discard`
    (or leaving the ``with`` block without commit) removes what is still staged.

    Between stage and commit the targets are untouched, so a caller can commit something
    else (a database transaction) only once every file is known to be on disk, and give up
    cleanly when one could not be written. Errors are :class:`WriteFailed` naming the target.
    A crash leaves at most temporary files (see :func:`remove_stale_temps`); a crash during
    :meth:`commit` can leave some targets renamed and others not.
    """

    def __init__(self) -> None:
        self._staged: list[tuple[Path, Path]] = []  # (temporary, target)

    def __enter__(self) -> StagedFiles:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.discard()

    @property
    def targets(self) -> list[Path]:
        """The files staged and not yet committed, in staging order."""
        return [t for _tmp, t in self._staged]

    def stage(self, path: str | Path, write: Callable[[IO[Any]], object], *,
              mode: str = "wb") -> None:
        """Write ``path``'s new content (``write(f)``) to its temporary file and fsync it.
        Raises WriteFailed (target untouched, temporary file removed)."""
        p = Path(path)
        tmp: Path | None = None
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = create_temp(p)
            with os.fdopen(fd, mode) as f:
                write(f)
                f.flush()
                os.fsync(f.fileno())
        except OSError as exc:
            if tmp is not None:
                _unlink_quietly(tmp)
            raise _write_failed(exc, p) from exc
        except BaseException:
            if tmp is not None:
                _unlink_quietly(tmp)
            raise
        self._staged.append((tmp, p))

    def stage_npy(self, path: str | Path, array: npt.NDArray[Any]) -> None:
        """Stage ``array`` as .npy (see :meth:`stage`)."""
        arr = np.asarray(array)
        self.stage(path, lambda f: np.save(f, arr, allow_pickle=False))

    def stage_json(self, path: str | Path, data: Any) -> None:
        """Stage ``data`` as indented JSON (see :meth:`stage`)."""
        text = json.dumps(data, indent=2) + "\n"
        self.stage(path, lambda f: f.write(text.encode("utf-8")))

    def commit(self) -> None:
        """Rename every staged file onto its target, in staging order, then fsync their
        folders. On a failure the files not yet renamed are removed and WriteFailed names
        the first target that could not be replaced (the earlier ones are replaced)."""
        staged, self._staged = self._staged, []
        folders: dict[Path, None] = {}
        for k, (tmp, target) in enumerate(staged):
            try:
                os.replace(tmp, target)
            except OSError as exc:
                for rest, _t in staged[k:]:
                    _unlink_quietly(rest)
                for folder in folders:
                    _fsync_dir(folder)
                raise _write_failed(exc, target) from exc
            folders[target.parent] = None
        for folder in folders:
            _fsync_dir(folder)

    def discard(self) -> None:
        """Remove every staged temporary file; the targets are left as they were."""
        staged, self._staged = self._staged, []
        for tmp, _target in staged:
            _unlink_quietly(tmp)


def _fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (POSIX); a no-op where folders cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_failed(exc: OSError, target: Path) -> WriteFailed:
    if isinstance(exc, WriteFailed):
        return exc
    code = exc.errno if exc.errno is not None else errno.EIO
    return WriteFailed(code, exc.strerror or str(exc) or os.strerror(code), str(target))


def remove_stale_temps(
    root: str | Path, *, older_than_s: float = TEMP_GRACE_S, now: float | None = None
) -> list[Path]:
    """Remove the temporary files of interrupted writes under ``root`` (recursively, not
    following symbolic links): regular files named like :data:`TEMP_NAME_RE` whose mtime is
    more than ``older_than_s`` seconds before ``now`` (default: the current time). Nothing
    else is touched; files that cannot be removed are left. Returns the files removed."""
    limit = (time.time() if now is None else now) - older_than_s
    removed: list[Path] = []
    for folder, _dirs, files in os.walk(root):
        for name in files:
            if not (name.endswith((".tmp", ".tmp.ply")) and TEMP_NAME_RE.fullmatch(name)):
                continue
            p = Path(folder) / name
            try:
                st = p.lstat()
                if not stat.S_ISREG(st.st_mode) or st.st_mtime > limit:
                    continue
                p.unlink()
            except OSError:
                continue
            removed.append(p)
    return sorted(removed)


def write_npy(path: str | Path, array: npt.NDArray[Any]) -> None:
    """Atomically write ``array`` as .npy."""
    with atomic_write(path) as f:
        np.save(f, np.asarray(array), allow_pickle=False)


def write_json(path: str | Path, data: Any) -> None:
    """Atomically write ``data`` as indented JSON."""
    with atomic_write(path, "w") as f:
        json.dump(data, f, indent=2)
        f.write("\n")


def write_annotation(path: str | Path, annotation: Annotation) -> None:
    """Atomically write ``annotations/<stem>.json``."""
    write_json(path, annotation_to_json(annotation))


@dataclass(frozen=True)
class Sample:
    """One RGB-D sample with glass.

    rgb: (H, W, 3) uint8 RGB. depth_m: (H, W) float32 sensor depth, meters, 0 = no reading.
    mask: (H, W) int32 instance ids, 0 = not glass. gt_depth_m: (H, W) float32 meters,
    0 = excluded, or None. depth_scale: sensor units per meter of the depth PNG.
    """

    stem: str
    rgb: npt.NDArray[np.uint8]
    depth_m: npt.NDArray[np.float32]
    mask: npt.NDArray[np.int32]
    intrinsics: Intrinsics
    depth_scale: float = DEFAULT_DEPTH_SCALE
    annotation: Annotation | None = None
    gt_depth_m: npt.NDArray[np.float32] | None = None

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W)."""
        return (int(self.depth_m.shape[0]), int(self.depth_m.shape[1]))

    @property
    def instance_ids(self) -> list[int]:
        """Sorted instance ids present in the mask (1..K)."""
        return [int(i) for i in np.unique(self.mask) if i != 0]


def _check_shape(path: Path, what: str, shape: tuple[int, ...], want: tuple[int, int]) -> None:
    if tuple(shape[:2]) != want:
        raise DatasetError(
            f"{path}: {what} is {shape[1]}x{shape[0]} but the RGB image is {want[1]}x{want[0]}"
        )


def load_sample(
    root: str | Path,
    stem: str,
    *,
    depth_scale: float | None = None,
    default_depth_scale: float = DEFAULT_DEPTH_SCALE,
    require_mask: bool = True,
) -> Sample:
    """Load sample ``stem``. Required: RGB, sensor depth, intrinsics and (unless
    ``require_mask`` is False, then an empty mask) the glass mask. Optional: annotation, GT.

    depth_scale: overrides everything (CLI flag); else the intrinsics JSON's
    ``depth_scale``; else ``default_depth_scale``.
    """
    paths = sample_paths(root, stem)
    rgb = read_rgb(paths.rgb)
    shape = (int(rgb.shape[0]), int(rgb.shape[1]))
    try:
        intr = load_intrinsics(paths.intrinsics, width=shape[1], height=shape[0])
    except IntrinsicsError as exc:
        if not paths.intrinsics.exists():
            raise DatasetError(f"{paths.intrinsics}: intrinsics not found") from None
        raise DatasetError(str(exc)) from None
    if intr.shape != shape:
        raise DatasetError(
            f"{paths.intrinsics}: intrinsics are for {intr.width}x{intr.height} but the RGB "
            f"image is {shape[1]}x{shape[0]}"
        )
    # an explicit depth_scale wins, also a wrong one (0 is refused, never read as 'not given')
    scale = depth_scale if depth_scale is not None else (intr.depth_scale or default_depth_scale)
    depth = read_depth_png(paths.sensor_depth, scale)
    _check_shape(paths.sensor_depth, "sensor depth", depth.shape, shape)
    if paths.mask.exists() or require_mask:
        mask = read_mask(paths.mask)
        _check_shape(paths.mask, "glass mask", mask.shape, shape)
    else:
        mask = np.zeros(shape, dtype=np.int32)
    annotation = load_annotation(paths.annotation) if paths.annotation.exists() else None
    gt = None
    if paths.gt.exists():
        gt = read_gt(paths.gt)
        _check_shape(paths.gt, "ground truth", gt.shape, shape)
    return Sample(
        stem=paths.stem,  # a plain str (data), whatever the caller passed
        rgb=rgb,
        depth_m=depth,
        mask=mask,
        intrinsics=intr,
        depth_scale=float(scale),
        annotation=annotation,
        gt_depth_m=gt,
    )


def write_sample(
    root: str | Path,
    sample: Sample,
    *,
    rgb_ext: str = ".png",
    extra: Callable[[SamplePaths], None] | None = None,
) -> SamplePaths:
    """Write every part of ``sample`` that it has into dataset ``root`` (atomic per file).

    The mask is written as uint8 instance ids (K <= 255); intrinsics as flat JSON with
    width, height and the sample's depth_scale. Returns the paths written.
    """
    validate_stem(sample.stem)
    r = Path(root)
    paths = SamplePaths(**{**sample_paths(r, sample.stem).__dict__,
                           "rgb": r / IMAGES / f"{sample.stem}{rgb_ext}"})
    ok, buf = cv2.imencode(rgb_ext, cv2.cvtColor(sample.rgb, cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover
        raise DatasetError(f"{paths.rgb}: could not encode image")
    with atomic_write(paths.rgb) as f:
        f.write(buf.tobytes())
    write_depth_png(paths.sensor_depth, sample.depth_m, sample.depth_scale)
    if int(sample.mask.max(initial=0)) > 255:
        raise DatasetError(f"{paths.mask}: more than 255 glass instances cannot be stored as uint8")
    ok, buf = cv2.imencode(".png", sample.mask.astype(np.uint8))
    with atomic_write(paths.mask) as f:
        f.write(buf.tobytes())
    intr = sample.intrinsics.to_json()
    intr["depth_scale"] = sample.depth_scale
    write_json(paths.intrinsics, intr)
    if sample.annotation is not None:
        write_annotation(paths.annotation, sample.annotation)
    if sample.gt_depth_m is not None:
        write_npy(paths.gt, sample.gt_depth_m.astype(np.float32))
    if extra is not None:
        extra(paths)
    return paths


# ---------------------------------------------------------------- precomputed priors


@dataclass(frozen=True)
class PriorInfo:
    """``priors/<name>/prior.json``: space of the values, the model that made them, and
    whether they are metric depth (then usable unaligned, method ``none``)."""

    name: str
    space: Space
    model: str = ""
    metric: bool = False
    extra: Mapping[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {**dict(self.extra), "space": self.space, "model": self.model, "metric": self.metric}


def validate_prior_name(name: str) -> str:
    """Return ``name`` (a plain str) if it is a safe prior folder name (the rule of
    :class:`PriorName`), else raise DatasetError."""
    return str(PriorName(name))


def prior_path(root: str | Path, name: str, stem: str) -> Path:
    """``root/priors/<name>/<stem>.npy`` (a :class:`PriorName` and a :class:`Stem` are taken
    as they are; other text is checked: DatasetError)."""
    return Path(root) / PRIORS_DIR / PriorName(name) / f"{Stem(stem)}.npy"


def list_priors(root: str | Path) -> list[str]:
    """Names of the priors in ``root/priors`` that have a prior.json, sorted."""
    d = Path(root) / PRIORS_DIR
    if not d.is_dir():
        return []
    return sorted(p.name for p in d.iterdir() if (p / "prior.json").is_file())


def read_prior_info(root: str | Path, name: str) -> PriorInfo:
    """Parse ``priors/<name>/prior.json``; errors name the file."""
    p = Path(root) / PRIORS_DIR / validate_prior_name(name) / "prior.json"
    if not p.exists():
        raise DatasetError(f"{p}: prior '{name}' not found (no prior.json)")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{p}: unreadable prior.json ({exc})") from exc
    if not isinstance(data, Mapping):
        raise DatasetError(f"{p}: prior.json must be a JSON object")
    space = data.get("space")
    if space not in SPACES:
        raise DatasetError(f"{p}: 'space' must be \"depth\" or \"disparity\", got {space!r}")
    metric = data.get("metric", False)
    if not isinstance(metric, bool):
        raise DatasetError(f"{p}: 'metric' must be true or false, got {metric!r}")
    model = data.get("model", "")
    extra = {k: v for k, v in data.items() if k not in ("space", "model", "metric")}
    return PriorInfo(name=name, space=space, model=str(model), metric=metric, extra=extra)


def write_prior_info(root: str | Path, info: PriorInfo) -> Path:
    """Atomically write ``priors/<info.name>/prior.json``."""
    p = Path(root) / PRIORS_DIR / validate_prior_name(info.name) / "prior.json"
    write_json(p, info.to_json())
    return p


def read_prior(
    root: str | Path, name: str, stem: str, *, shape: tuple[int, int] | None = None
) -> npt.NDArray[np.float32]:
    """Precomputed prior (H, W) float32 (relative depth or disparity, see PriorInfo).

    ``shape`` (H, W), if given, must match. Non-finite values are kept (alignment treats
    them as invalid)."""
    p = prior_path(root, name, stem)
    if not p.exists():
        raise DatasetError(f"{p}: prior '{name}' has no values for sample '{stem}'")
    arr = read_array_2d(p, "prior")
    if shape is not None and tuple(arr.shape) != tuple(shape):
        raise DatasetError(
            f"{p}: prior is {arr.shape[1]}x{arr.shape[0]} but the sample is {shape[1]}x{shape[0]}"
        )
    return arr.astype(np.float32)


def _npy_magic(path: Path) -> bool | None:
    """Whether ``path`` starts as a .npy file does (None: it could not be read)."""
    try:
        with open(path, "rb") as f:
            head = f.read(6)
    except OSError:
        return None
    return head == b"\x93NUMPY" if head else None


def read_array_2d(path: str | Path, what: str = "array") -> npt.NDArray[np.float32]:
    """A 2-D numeric ``.npy`` (leading singleton axes dropped) as (H, W) float32; errors name the
    file and ``what`` it should hold. Non-finite values are kept."""
    p = Path(path)
    if not p.exists():
        raise DatasetError(f"{p}: {what} not found")
    try:
        arr = np.load(p, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        if _npy_magic(p) is False:  # numpy then talks of pickled data: say what it is instead
            raise DatasetError(f"{p}: unreadable .npy (not a NumPy .npy file; the {what} "
                               "must be one)") from None
        raise DatasetError(f"{p}: unreadable .npy ({exc or 'empty or truncated'})") from exc
    while arr.ndim > 2 and arr.shape[0] == 1:  # (1, H, W), (1, 1, H, W): leading axes only
        arr = arr[0]
    if arr.ndim != 2 or not (
        np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)
    ):
        raise DatasetError(f"{p}: {what} must be a 2-D numeric array, got {arr.dtype} {arr.shape}")
    return arr.astype(np.float32)


def write_prior(root: str | Path, name: str, stem: str, values: npt.NDArray[Any]) -> Path:
    """Atomically write ``priors/<name>/<stem>.npy`` as float32 (H, W)."""
    p = prior_path(root, name, stem)
    arr = np.asarray(values, dtype=np.float32)
    if arr.ndim != 2:
        raise DatasetError(f"{p}: prior must be (H, W), got shape {arr.shape}")
    write_npy(p, arr)
    return p
