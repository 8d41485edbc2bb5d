"""TUM RGB-D benchmark folders to the dataset layout.

A TUM folder has ``rgb.txt`` and ``depth.txt`` (``timestamp filename`` lines, ``#``
comments), the PNGs they name (colour 8-bit, depth uint16 at 5000 units per meter) and
optionally ``groundtruth.txt`` (``timestamp tx ty tz qx qy qz qw``: the colour camera's
optical centre in the motion-capture world). Colour and depth are associated as TUM's
``associate.py`` does (nearest stamps within ``max_dt``, one to one); the files are copied
byte for byte (depth_scale 5000 per sample) unless the camera is distorted; poses are the
ground truth interpolated at the colour stamp (slerp), written as ``poses/<stem>.txt``.

Intrinsics: a file, or the published Freiburg 1/2/3 calibration (the TUM RGB-D benchmark's
"camera calibration" page): fr1 517.3 516.5 318.6 255.3, fr2 520.9 521.0 325.1 249.7,
fr3 535.4 539.2 320.1 247.6 (fx fy cx cy, 640x480). fr1's and fr2's images are raw: their
published distortion is removed at import (colour bilinear, depth nearest, re-encoded as PNG)
and recorded under ``undistorted``; fr3's images are already undistorted and are copied.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from decimal import ROUND_HALF_EVEN, Decimal
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core.camera import CameraFile, Intrinsics, load_camera_file
from glassrecon_core.errors import DatasetError, GlassReconError, IntrinsicsError
from glassrecon_core.io.dataset import list_stems, validate_stem
from glassrecon_core.nav.sequence import matrix_to_quaternion, parse_tum_trajectory

from .layout import (
    ImportReport,
    RecordingError,
    check_import_output,
    frame_present,
    output_errors,
    write_frame,
    write_import_record,
)
from .pairing import Pairing, associate
from .transforms import Trajectory
from .undistort import Undistorter, undistorter
from .units import depth_scale_warning

__all__ = [
    "FREIBURG",
    "TUM_DEPTH_SCALE",
    "FreiburgCamera",
    "freiburg_intrinsics",
    "guess_freiburg",
    "import_tum",
    "read_tum_list",
    "stamp_text_ns",
    "tum_file",
]

#: TUM RGB-D depth PNGs: 5000 units per meter.
TUM_DEPTH_SCALE = 5000.0
#: Ground-truth samples around a frame further apart than this give it no pose, seconds.
TUM_MAX_POSE_GAP_S = 0.1

FreiburgCamera = Literal["fr1", "fr2", "fr3"]
#: camera -> (fx, fy, cx, cy, d0..d4) of the 640x480 colour camera, as published.
FREIBURG: dict[str, tuple[float, ...]] = {
    "fr1": (517.3, 516.5, 318.6, 255.3, 0.2624, -0.9531, -0.0054, 0.0026, 1.1633),
    "fr2": (520.9, 521.0, 325.1, 249.7, 0.2312, -0.7849, -0.0033, -0.0001, 0.9172),
    "fr3": (535.4, 539.2, 320.1, 247.6, 0.0, 0.0, 0.0, 0.0, 0.0),
}


def freiburg_intrinsics(camera: str, *, width: int = 640, height: int = 480) -> tuple[Intrinsics, dict[str,
                                                                                                       Any]]:
    """Published intrinsics of Freiburg camera ``fr1``, ``fr2`` or ``fr3`` and the extra JSON
    keys (distortion)."""
    if camera not in FREIBURG:
        raise RecordingError(f"unknown TUM camera {camera!r}; choose fr1, fr2 or fr3")
    fx, fy, cx, cy, *d = FREIBURG[camera]
    intr = Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy, width=640, height=480)
    if (width, height) != (640, 480):
        intr = intr.scaled(width, height)
    return intr, {"distortion_model": "plumb_bob", "distortion": list(d),
                  "intrinsics_from": f"TUM RGB-D Freiburg {camera[-1]} (published)"}


def guess_freiburg(folder: str | Path) -> str | None:
    """``fr1``/``fr2``/``fr3`` from a TUM folder name such as ``rgbd_dataset_freiburg2_desk``."""
    m = re.search(r"freiburg([123])", Path(folder).resolve().name)
    return f"fr{m.group(1)}" if m else None


def stamp_text_ns(text: str) -> int:
    """A decimal seconds stamp as written in a TUM list (``1305031102.175304``), exactly in
    integer nanoseconds (nearest; a float64 of such a stamp is off by up to ~120 ns).
    ValueError when it is not a finite number."""
    try:
        d = Decimal(text.strip())
    except ArithmeticError:  # decimal.InvalidOperation
        raise ValueError(text) from None
    if not d.is_finite():
        raise ValueError(text)
    return int((d * 1_000_000_000).to_integral_value(rounding=ROUND_HALF_EVEN))


def read_tum_list(path: str | Path) -> tuple[npt.NDArray[np.float64], list[str]]:
    """``timestamp filename`` lines of rgb.txt / depth.txt: stamps (N,) float64 seconds and
    file names (relative to the folder), in file order. RecordingError names file and line."""
    stamps, _, files = _read_tum_lines(path)
    return stamps, files


def _read_tum_lines(path: str | Path) -> tuple[npt.NDArray[np.float64], list[int], list[str]]:
    """read_tum_list's stamps and files, and the stamps exactly in nanoseconds."""
    p = Path(path)
    if not p.is_file():
        raise RecordingError(f"{p}: not found (a TUM RGB-D folder has rgb.txt and depth.txt)")
    stamps: list[float] = []
    stamps_ns: list[int] = []
    files: list[str] = []
    for no, line in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), start=1):
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        parts = s.split()
        if len(parts) < 2:
            raise RecordingError(f"{p}:{no}: expected 'timestamp filename', got {s!r}")
        try:
            t = float(parts[0])
        except ValueError:
            raise RecordingError(f"{p}:{no}: timestamp is not a number: {parts[0]!r}") from None
        if not math.isfinite(t):
            raise RecordingError(f"{p}:{no}: timestamp is not finite")
        stamps.append(t)
        stamps_ns.append(stamp_text_ns(parts[0]))
        files.append(parts[1])
    return np.asarray(stamps, dtype=np.float64), stamps_ns, files


def tum_file(root: Path, name: str, *, where: str) -> Path:
    """The file a TUM list names, inside ``root``; RecordingError (naming the list line) for an
    absolute path, a ``..`` out of the folder, or a symlink that resolves outside it."""
    rel = Path(name)
    if rel.is_absolute() or name.startswith(("/", "\\")) or re.match(r"^[A-Za-z]:", name):
        raise RecordingError(f"{where}: names an absolute path ({name}); a TUM list names files inside "
                             f"{root}")
    base = root.resolve()
    target = (root / rel).resolve()
    if not target.is_relative_to(base):
        how = "a symlink out of" if ".." not in rel.parts else "a path out of"
        raise RecordingError(f"{where}: {name} is {how} the folder {root}; refused")
    return root / rel


def _listed(root: Path, list_name: str, files: list[str]) -> list[Path]:
    """Every file of a TUM list, checked inside ``root`` before anything is read."""
    return [tum_file(root, f, where=f"{root / list_name} ({f})") for f in files]


def _image_size(path: Path, what: str) -> tuple[bytes, npt.NDArray[Any]]:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read {what} ({exc.strerror})") from None
    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED) if data else None
    if img is None:
        raise RecordingError(f"{path}: unreadable {what} (not a valid image file)")
    return data, img


def import_tum(
    folder: str | Path,
    out: str | Path,
    *,
    camera: FreiburgCamera | None = None,
    intrinsics: str | Path | None = None,
    depth_scale: float | None = None,
    max_dt_s: float = 0.02,
    on_progress: Callable[[int, int], None] | None = None,
) -> ImportReport:
    """Import TUM RGB-D folder ``folder`` into dataset folder ``out``.

    Intrinsics from ``intrinsics`` (a camera file :func:`~glassrecon_core.camera.load_camera_file`
    reads: the layout's JSON, Open3D's, ROS camera_info YAML, COLMAP cameras.txt, a .conf;
    a distorted one is undistorted at import), else the published ``camera`` (fr1/fr2/fr3;
    fr1's and fr2's published distortion is removed at import), else the camera named in the
    folder (``...freiburg2...``). Depth scale (units per meter):
    ``depth_scale``, else the intrinsics file's ``depth_scale``, else TUM's 5000; it is written
    as stated, with a warning when the first depth's median is implausible at it. Stems are
    the colour files' stems (TUM's stamps). ``out`` must be new, empty, or an earlier import of
    the same folder (frames already there are skipped). Listed files outside ``folder`` are
    refused before anything is read."""
    with output_errors(out):
        return _import_tum(folder, out, camera=camera, intrinsics=intrinsics, depth_scale=depth_scale,
                           max_dt_s=max_dt_s, on_progress=on_progress)


def _freiburg_camera(cam: str, *, w: int, h: int) -> tuple[Intrinsics, dict[str, Any], Undistorter | None]:
    """The published camera ``cam`` at the images' size, with the undistortion of its published
    distortion (fr1, fr2: their images are raw; None for fr3, whose images are undistorted).
    Depth is registered to the raw colour image, so it goes through the same maps (nearest)
    and stays pixel for pixel with the colour."""
    intr, published = freiburg_intrinsics(cam, width=w, height=h)
    und = undistorter(CameraFile(intr, published["distortion_model"], tuple(published["distortion"]), "tum"),
                      where=published["intrinsics_from"])
    if und is None:
        return intr, published, None
    return intr, {"intrinsics_from": published["intrinsics_from"], "undistorted": und.record}, und


def _tum_camera(root: Path, *, camera: FreiburgCamera | None, intrinsics: str | Path | None,
                w: int, h: int) -> tuple[Intrinsics, dict[str, Any], float | None, Undistorter | None]:
    """The camera of the import: intrinsics, their extra JSON keys, the file's depth_scale (or
    None) and the undistortion (None when the images are pinhole)."""
    if intrinsics is None:
        cam = camera or guess_freiburg(root)
        if cam is None:
            raise RecordingError(f"{root}: which camera? pass `camera` fr1|fr2|fr3 or `intrinsics` FILE "
                                 "(the folder name does not say freiburg1/2/3)")
        intr, published, und = _freiburg_camera(cam, w=w, h=h)
        return intr, published, None, und
    try:
        cf: CameraFile = load_camera_file(intrinsics, width=w, height=h)
    except IntrinsicsError as exc:
        raise RecordingError(str(exc)) from None
    intr = cf.intrinsics
    if intr.shape != (h, w):
        raise RecordingError(f"{intrinsics}: intrinsics are for {intr.width}x{intr.height} but the "
                             f"images are {w}x{h}")
    und = undistorter(cf, where=str(intrinsics))
    extra: dict[str, Any] = {"intrinsics_from": f"{intrinsics} ({cf.format})"}
    if und is not None:
        extra["undistorted"] = und.record
    elif cf.distortion_model:
        extra.update({"distortion_model": cf.distortion_model, "distortion": list(cf.distortion)})
    return Intrinsics(intr.fx, intr.fy, intr.cx, intr.cy, intr.width, intr.height), extra, \
        intr.depth_scale, und


@dataclass(frozen=True)
class _TumLists:
    """Stage 1-2 of a TUM import: rgb.txt's stamps (s; and exactly, ns) and files, depth.txt's
    stamps (s) and files, the files' checked paths, and the colour -> depth pairing."""

    rgb_t: npt.NDArray[np.float64]
    rgb_ns: list[int]
    rgb_f: list[str]
    dep_t: npt.NDArray[np.float64]
    dep_f: list[str]
    rgb_p: list[Path]
    dep_p: list[Path]
    pairing: Pairing


def _tum_lists(root: Path, *, max_dt_s: float) -> _TumLists:
    """Stages 1-2: open the lists (every file inside ``root``) and pair each colour image
    with the nearest depth image within ``max_dt_s``; none paired is an error."""
    rgb_t, rgb_ns, rgb_f = _read_tum_lines(root / "rgb.txt")
    dep_t, dep_f = read_tum_list(root / "depth.txt")
    if not rgb_f:
        raise RecordingError(f"{root / 'rgb.txt'}: lists no images")
    if not dep_f:
        raise RecordingError(f"{root / 'depth.txt'}: lists no images")
    rgb_p, dep_p = _listed(root, "rgb.txt", rgb_f), _listed(root, "depth.txt", dep_f)
    pairing = associate(rgb_t, dep_t, max_dt_s=max_dt_s)
    if not len(pairing):
        raise RecordingError(f"{root}: no colour image has a depth image within {max_dt_s * 1000:g} ms "
                             "(try a larger `max_dt_s`)")
    return _TumLists(rgb_t, rgb_ns, rgb_f, dep_t, dep_f, rgb_p, dep_p, pairing)


@dataclass(frozen=True)
class _TumCamera:
    """Stage 3: the frames' size (pixels), intrinsics and their extra JSON keys, the
    undistortion (None: pinhole), the depth scale (units per meter) and where it is from,
    the report's warnings."""

    h: int
    w: int
    intr: Intrinsics
    extra: dict[str, Any]
    und: Undistorter | None
    scale: float
    scale_from: str
    warnings: tuple[str, ...]


def _tum_camera_of_first_pair(root: Path, ls: _TumLists, *, camera: FreiburgCamera | None,
                              intrinsics: str | Path | None, depth_scale: float | None) -> _TumCamera:
    """Stage 3: size and intrinsics from the first pair, every check before anything is
    written (16-bit depth of the colour's size, intrinsics of that size)."""
    i0, j0 = int(ls.pairing.first[0]), int(ls.pairing.second[0])
    _, img0 = _image_size(ls.rgb_p[i0], "colour image")
    _, dep0 = _image_size(ls.dep_p[j0], "depth image")
    h, w = int(img0.shape[0]), int(img0.shape[1])
    if dep0.dtype != np.uint16 or dep0.ndim != 2:
        raise RecordingError(f"{root / ls.dep_f[j0]}: TUM depth must be a 16-bit single-channel PNG, got "
                             f"{dep0.dtype} with {1 if dep0.ndim == 2 else dep0.shape[2]} channels")
    if dep0.shape != (h, w):
        raise RecordingError(f"{root / ls.dep_f[j0]}: depth is {dep0.shape[1]}x{dep0.shape[0]} but colour "
                             f"is {w}x{h}")
    intr, extra, file_scale, und = _tum_camera(root, camera=camera, intrinsics=intrinsics, w=w, h=h)
    # the stated scale wins: the flag, else the camera file's, else TUM's own
    scale = depth_scale if depth_scale is not None else (file_scale or TUM_DEPTH_SCALE)
    scale_from = "stated" if depth_scale is not None else (
        f"{intrinsics} (depth_scale)" if file_scale else "TUM RGB-D (5000)")
    warn = depth_scale_warning(dep0, scale, where=f"{ls.dep_p[j0]}")
    return _TumCamera(h, w, intr, extra, und, scale, scale_from, (warn,) if warn else ())


def _tum_stems(root: Path, ls: _TumLists) -> list[str]:
    """The stem of each paired colour image (its file's stem: TUM's stamp), checked."""
    stems: list[str] = []
    for i in ls.pairing.first:
        stem = Path(ls.rgb_f[int(i)]).stem
        try:
            validate_stem(stem)
        except DatasetError as exc:
            raise RecordingError(f"{root / ls.rgb_f[int(i)]}: {exc}") from None
        stems.append(stem)
    if len(set(stems)) != len(stems):
        raise RecordingError(f"{root / 'rgb.txt'}: two colour images have the same file name")
    return stems


def _tum_trajectory(root: Path) -> Trajectory | None:
    """The poses of ``groundtruth.txt`` (None: no file, or no pose in it)."""
    gt = root / "groundtruth.txt"
    if not gt.is_file():
        return None
    try:
        g_t, g_T = parse_tum_trajectory(gt.read_text(encoding="utf-8", errors="replace"), where=str(gt))
    except DatasetError as exc:
        raise RecordingError(str(exc)) from None
    traj = Trajectory()
    for t, m in zip(g_t, g_T, strict=True):
        traj.add(float(t), m[:3, 3], matrix_to_quaternion(m[:3, :3]))
    return traj if len(traj) else None


def _import_tum(
    folder: str | Path,
    out: str | Path,
    *,
    camera: FreiburgCamera | None,
    intrinsics: str | Path | None,
    depth_scale: float | None,
    max_dt_s: float,
    on_progress: Callable[[int, int], None] | None,
) -> ImportReport:
    """The stages: options checked, the lists opened and paired, the camera from the first
    pair, stems and poses, OUT checked and claimed, frames converted and written, the record."""
    root = Path(folder)
    if not root.is_dir():
        raise RecordingError(f"TUM folder not found: {root}")
    if not (math.isfinite(max_dt_s) and max_dt_s >= 0):
        raise RecordingError(f"`max_dt_s` must be >= 0 seconds, got {max_dt_s}")
    if depth_scale is not None and not (math.isfinite(depth_scale) and depth_scale > 0):
        raise RecordingError(f"depth scale must be a positive number of units per meter, got {depth_scale}")
    ls = _tum_lists(root, max_dt_s=max_dt_s)
    cam = _tum_camera_of_first_pair(root, ls, camera=camera, intrinsics=intrinsics, depth_scale=depth_scale)
    stems = _tum_stems(root, ls)
    traj = _tum_trajectory(root)
    out_p = Path(out)
    src = str(root.resolve())
    record = check_import_output(out_p, lambda r: r.get("source") == "tum" and r.get("folder") == src)
    out_p.mkdir(parents=True, exist_ok=True)
    if record is None:
        # claim OUT before the first frame, so that an interrupted import is resumed, not refused
        write_import_record(out_p, {"source": "tum", "folder": str(root.resolve()), "incomplete": True,
                                    "frames": {}})
    done = _write_tum_frames(out_p, ls, cam, stems, traj, max_dt_s=max_dt_s, on_progress=on_progress)
    written, present, skipped, unposed, frames = done
    old = record.get("frames", {}) if record else {}
    all_frames = {**(old if isinstance(old, dict) else {}), **frames}
    unpaired = len(ls.rgb_f) - len(ls.pairing)
    ok_stems = set(written) | set(present)
    unposed_t = tuple(s for s in unposed if s in ok_stems)
    rec_all: dict[str, Any] = {
        "source": "tum",
        "folder": str(root.resolve()),
        "files": {"rgb": "rgb.txt", "depth": "depth.txt",
                  "groundtruth": "groundtruth.txt" if traj is not None else None},
        "frame_id": "openni_rgb_optical_frame",
        "depth_scale": cam.scale,
        "depth_scale_from": cam.scale_from,
        "intrinsics": {**cam.intr.to_json(), **cam.extra},
        "options": {"max_dt_s": max_dt_s, "camera": camera, "depth_scale": depth_scale},
        "warnings": list(cam.warnings),
        "counts": {"colour_images": len(ls.rgb_f), "depth_images": len(ls.dep_f), "paired": len(ls.pairing),
                   "unpaired": unpaired, "kept": len(ok_stems), "written": len(written),
                   "already_present": len(present), "skipped": len(skipped), "unposed": len(unposed_t),
                   "frames_in_folder": len(set(list_stems(out_p)) & set(all_frames))},
        "skipped": [{"stem": s, "reason": r} for s, r in skipped[:200]],
        "frames": dict(sorted(all_frames.items())),
    }
    write_import_record(out_p, rec_all)
    return ImportReport(out=out_p, written=tuple(written), present=tuple(present), unpaired=unpaired,
                        skipped=tuple(skipped), unposed=unposed_t, thinned=0, colour_frames=len(ls.rgb_f),
                        depth_frames=len(ls.dep_f), depth_scale=cam.scale, intrinsics=cam.intr,
                        poses=traj is not None, record=rec_all, warnings=cam.warnings)


_Frames = tuple[list[str], list[str], list[tuple[str, str]], list[str], dict[str, dict[str, Any]]]


def _write_tum_frames(out_p: Path, ls: _TumLists, cam: _TumCamera, stems: list[str], traj: Trajectory | None,
                      *, max_dt_s: float, on_progress: Callable[[int, int], None] | None) -> _Frames:
    """Convert and write each pair not yet complete in OUT (the files as they are, or
    undistorted: :func:`_frame_files`), its pose from the trajectory at the colour stamp.
    Returns (written, already present, (stem, why) skipped, without a pose, the record's
    frames)."""
    h, w = cam.h, cam.w
    written: list[str] = []
    present: list[str] = []
    skipped: list[tuple[str, str]] = []
    unposed: list[str] = []
    frames: dict[str, dict[str, Any]] = {}
    total = len(ls.pairing)
    for n, (i, j, stem) in enumerate(zip(ls.pairing.first, ls.pairing.second, stems, strict=True)):
        t_rgb, t_dep = float(ls.rgb_t[int(i)]), float(ls.dep_t[int(j)])
        pose = traj.at(t_rgb, max_gap_s=TUM_MAX_POSE_GAP_S, tolerance_s=max_dt_s) if traj else None
        if traj is not None and pose is None:
            unposed.append(stem)
        rec = {"stamp": t_rgb, "stamp_ns": ls.rgb_ns[int(i)], "depth_stamp": t_dep,
               "dt_ms": round((t_dep - t_rgb) * 1000, 3), "rgb_file": ls.rgb_f[int(i)],
               "depth_file": ls.dep_f[int(j)], "posed": pose is not None if traj else None}
        if frame_present(out_p, stem, pose=pose is not None):
            present.append(stem)
            frames[stem] = rec
        else:
            try:
                cdata, cimg = _image_size(ls.rgb_p[int(i)], "colour image")
                ddata, dimg = _image_size(ls.dep_p[int(j)], "depth image")
                if cimg.shape[:2] != (h, w) or dimg.shape != (h, w) or dimg.dtype != np.uint16:
                    raise RecordingError(f"colour {cimg.shape[1]}x{cimg.shape[0]} / depth {dimg.shape[1]}x"
                                         f"{dimg.shape[0]} {dimg.dtype}, the sequence is {w}x{h} uint16")
                cdata, ext, ddata = _frame_files(ls.rgb_f[int(i)], cdata, cimg, ddata, dimg, cam.und)
                write_frame(out_p, stem, image=cdata, image_ext=ext, depth_png=ddata,
                            depth_scale=cam.scale, intrinsics=cam.intr, intrinsics_extra=cam.extra,
                            T_world_camera=pose)
            except GlassReconError as exc:
                skipped.append((stem, str(exc)))
            else:
                written.append(stem)
                frames[stem] = rec
        if on_progress is not None:
            on_progress(n + 1, total)
    return written, present, skipped, unposed, frames


def _encode_png(img: npt.NDArray[Any]) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    if not ok:  # pragma: no cover - cv2 failure
        raise RecordingError("could not encode an image as PNG")
    return bytes(buf.tobytes())


def _frame_files(name: str, cdata: bytes, cimg: npt.NDArray[Any], ddata: bytes, dimg: npt.NDArray[Any],
                 und: Undistorter | None) -> tuple[bytes, str, bytes]:
    """(colour bytes, extension, depth PNG bytes) to write: the files as they are, or
    undistorted and re-encoded (colour as PNG) when the camera is distorted."""
    ext = Path(name).suffix.lower()
    ext = ext if ext in (".png", ".jpg", ".jpeg") else ".png"
    if und is not None:
        return _encode_png(und.colour(cimg)), ".png", _encode_png(und.depth(dimg))
    if ext != Path(name).suffix.lower():
        cdata = _encode_png(cimg)
    return cdata, ext, ddata
