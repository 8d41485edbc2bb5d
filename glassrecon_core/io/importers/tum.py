"""TUM RGB-D benchmark folders to the dataset layout.

A TUM folder has ``rgb.txt`` and ``depth.txt`` (``timestamp filename`` lines, ``#``
comments), the PNGs they name (colour 8-bit, depth uint16 at 5000 units per meter) and
optionally ``groundtruth.txt`` (``timestamp tx ty tz qx qy qz qw``: the colour camera's
optical centre in the motion-capture world). Colour and depth are associated as TUM's
``associate.py`` does (nearest stamps within ``max_dt``, one to one); the files are copied
byte for byte (depth_scale 5000 per sample); poses are the ground truth interpolated at
the colour stamp (slerp), written as ``poses/<stem>.txt``.

Intrinsics: a file, or the published Freiburg 1/2/3 calibration (the TUM RGB-D benchmark's
"camera calibration" page): fr1 517.3 516.5 318.6 255.3, fr2 520.9 521.0 325.1 249.7,
fr3 535.4 539.2 320.1 247.6 (fx fy cx cy, 640x480), with their distortion coefficients
kept in the intrinsics JSON (fr3's images are already undistorted).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from decimal import ROUND_HALF_EVEN, Decimal
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core.camera import Intrinsics, load_intrinsics
from glassrecon_core.errors import DatasetError, GlassReconError, IntrinsicsError
from glassrecon_core.io.dataset import list_stems, validate_stem
from glassrecon_core.nav.sequence import matrix_to_quaternion, parse_tum_trajectory

from .layout import (
    ImportReport,
    RecordingError,
    frame_present,
    output_errors,
    read_import_record,
    write_frame,
    write_import_record,
)
from .pairing import associate
from .transforms import Trajectory

__all__ = [
    "FREIBURG",
    "TUM_DEPTH_SCALE",
    "FreiburgCamera",
    "freiburg_intrinsics",
    "guess_freiburg",
    "import_tum",
    "read_tum_list",
    "stamp_text_ns",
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
    max_dt_s: float = 0.02,
    on_progress: Callable[[int, int], None] | None = None,
) -> ImportReport:
    """Import TUM RGB-D folder ``folder`` into dataset folder ``out``.

    Intrinsics from ``intrinsics`` (a JSON file in any dataset form, or a .conf), else the
    published ``camera`` (fr1/fr2/fr3), else the camera named in the folder
    (``...freiburg2...``). Stems are the colour files' stems (TUM's stamps). ``out`` must be new,
    empty, or an earlier import of the same folder (frames already there are skipped)."""
    with output_errors(out):
        return _import_tum(folder, out, camera=camera, intrinsics=intrinsics, max_dt_s=max_dt_s,
                           on_progress=on_progress)


def _import_tum(
    folder: str | Path,
    out: str | Path,
    *,
    camera: FreiburgCamera | None,
    intrinsics: str | Path | None,
    max_dt_s: float,
    on_progress: Callable[[int, int], None] | None,
) -> ImportReport:
    root = Path(folder)
    if not root.is_dir():
        raise RecordingError(f"TUM folder not found: {root}")
    if not (math.isfinite(max_dt_s) and max_dt_s >= 0):
        raise RecordingError(f"--max-dt must be >= 0 seconds, got {max_dt_s}")
    rgb_t, rgb_ns, rgb_f = _read_tum_lines(root / "rgb.txt")
    dep_t, dep_f = read_tum_list(root / "depth.txt")
    if not rgb_f:
        raise RecordingError(f"{root / 'rgb.txt'}: lists no images")
    if not dep_f:
        raise RecordingError(f"{root / 'depth.txt'}: lists no images")
    pairing = associate(rgb_t, dep_t, max_dt_s=max_dt_s)
    if not len(pairing):
        raise RecordingError(f"{root}: no colour image has a depth image within {max_dt_s * 1000:g} ms "
                             "(try a larger --max-dt)")

    # size and intrinsics from the first pair; every check before anything is written
    i0, j0 = int(pairing.first[0]), int(pairing.second[0])
    _, img0 = _image_size(root / rgb_f[i0], "colour image")
    _, dep0 = _image_size(root / dep_f[j0], "depth image")
    h, w = int(img0.shape[0]), int(img0.shape[1])
    if dep0.dtype != np.uint16 or dep0.ndim != 2:
        raise RecordingError(f"{root / dep_f[j0]}: TUM depth must be a 16-bit single-channel PNG, got "
                             f"{dep0.dtype} with {1 if dep0.ndim == 2 else dep0.shape[2]} channels")
    if dep0.shape != (h, w):
        raise RecordingError(f"{root / dep_f[j0]}: depth is {dep0.shape[1]}x{dep0.shape[0]} but colour "
                             f"is {w}x{h}")
    if intrinsics is not None:
        try:
            intr = load_intrinsics(intrinsics, width=w, height=h)
        except IntrinsicsError as exc:
            raise RecordingError(str(exc)) from None
        extra: dict[str, Any] = {"intrinsics_from": str(intrinsics)}
        if intr.shape != (h, w):
            raise RecordingError(f"{intrinsics}: intrinsics are for {intr.width}x{intr.height} but the "
                                 f"images are {w}x{h}")
        intr = Intrinsics(intr.fx, intr.fy, intr.cx, intr.cy, intr.width, intr.height)
    else:
        cam = camera or guess_freiburg(root)
        if cam is None:
            raise RecordingError(f"{root}: which camera? pass --camera fr1|fr2|fr3 or --intrinsics FILE "
                                 "(the folder name does not say freiburg1/2/3)")
        intr, extra = freiburg_intrinsics(cam, width=w, height=h)

    stems: list[str] = []
    for i in pairing.first:
        stem = Path(rgb_f[int(i)]).stem
        try:
            validate_stem(stem)
        except DatasetError as exc:
            raise RecordingError(f"{root / rgb_f[int(i)]}: {exc}") from None
        stems.append(stem)
    if len(set(stems)) != len(stems):
        raise RecordingError(f"{root / 'rgb.txt'}: two colour images have the same file name")

    traj: Trajectory | None = None
    gt = root / "groundtruth.txt"
    if gt.is_file():
        try:
            g_t, g_T = parse_tum_trajectory(gt.read_text(encoding="utf-8", errors="replace"), where=str(gt))
        except DatasetError as exc:
            raise RecordingError(str(exc)) from None
        traj = Trajectory()
        for t, m in zip(g_t, g_T, strict=True):
            traj.add(float(t), m[:3, 3], matrix_to_quaternion(m[:3, :3]))
        if not len(traj):
            traj = None

    out_p = Path(out)
    if out_p.exists() and not out_p.is_dir():
        raise RecordingError(f"output is not a folder: {out_p}")
    record = read_import_record(out_p) if out_p.is_dir() else None
    if record is not None:
        if record.get("source") != "tum" or record.get("folder") != str(root.resolve()):
            src = record.get("bag") or record.get("folder")
            raise RecordingError(f"{out_p}: holds an import of another recording ({src}); "
                                 "import into a new folder")
    elif out_p.is_dir() and any(out_p.iterdir()):
        raise RecordingError(f"output folder is not empty and holds no import.json: {out_p}")
    out_p.mkdir(parents=True, exist_ok=True)
    if record is None:
        # claim OUT before the first frame, so that an interrupted import is resumed, not refused
        write_import_record(out_p, {"source": "tum", "folder": str(root.resolve()), "incomplete": True,
                                    "frames": {}})

    written: list[str] = []
    present: list[str] = []
    skipped: list[tuple[str, str]] = []
    unposed: list[str] = []
    frames: dict[str, dict[str, Any]] = {}
    total = len(pairing)
    for n, (i, j, stem) in enumerate(zip(pairing.first, pairing.second, stems, strict=True)):
        t_rgb, t_dep = float(rgb_t[int(i)]), float(dep_t[int(j)])
        pose = traj.at(t_rgb, max_gap_s=TUM_MAX_POSE_GAP_S, tolerance_s=max_dt_s) if traj else None
        if traj is not None and pose is None:
            unposed.append(stem)
        rec = {"stamp": t_rgb, "stamp_ns": rgb_ns[int(i)], "depth_stamp": t_dep,
               "dt_ms": round((t_dep - t_rgb) * 1000, 3), "rgb_file": rgb_f[int(i)],
               "depth_file": dep_f[int(j)], "posed": pose is not None if traj else None}
        if frame_present(out_p, stem, pose=pose is not None):
            present.append(stem)
            frames[stem] = rec
        else:
            try:
                cdata, cimg = _image_size(root / rgb_f[int(i)], "colour image")
                ddata, dimg = _image_size(root / dep_f[int(j)], "depth image")
                if cimg.shape[:2] != (h, w) or dimg.shape != (h, w) or dimg.dtype != np.uint16:
                    raise RecordingError(f"colour {cimg.shape[1]}x{cimg.shape[0]} / depth {dimg.shape[1]}x"
                                         f"{dimg.shape[0]} {dimg.dtype}, the sequence is {w}x{h} uint16")
                ext = Path(rgb_f[int(i)]).suffix.lower()
                ext = ext if ext in (".png", ".jpg", ".jpeg") else ".png"
                if ext != Path(rgb_f[int(i)]).suffix.lower():
                    ok, buf = cv2.imencode(".png", cimg)
                    cdata = buf.tobytes()
                write_frame(out_p, stem, image=cdata, image_ext=ext, depth_png=ddata,
                            depth_scale=TUM_DEPTH_SCALE, intrinsics=intr, intrinsics_extra=extra,
                            T_world_camera=pose)
            except GlassReconError as exc:
                skipped.append((stem, str(exc)))
            else:
                written.append(stem)
                frames[stem] = rec
        if on_progress is not None:
            on_progress(n + 1, total)

    old = record.get("frames", {}) if record else {}
    all_frames = {**(old if isinstance(old, dict) else {}), **frames}
    unpaired = len(rgb_f) - len(pairing)
    ok_stems = set(written) | set(present)
    unposed_t = tuple(s for s in unposed if s in ok_stems)
    rec_all: dict[str, Any] = {
        "source": "tum",
        "folder": str(root.resolve()),
        "files": {"rgb": "rgb.txt", "depth": "depth.txt",
                  "groundtruth": "groundtruth.txt" if traj is not None else None},
        "frame_id": "openni_rgb_optical_frame",
        "depth_scale": TUM_DEPTH_SCALE,
        "intrinsics": {**intr.to_json(), **extra},
        "options": {"max_dt_s": max_dt_s, "camera": camera},
        "counts": {"colour_images": len(rgb_f), "depth_images": len(dep_f), "paired": len(pairing),
                   "unpaired": unpaired, "kept": len(ok_stems), "written": len(written),
                   "already_present": len(present), "skipped": len(skipped), "unposed": len(unposed_t),
                   "frames_in_folder": len(set(list_stems(out_p)) & set(all_frames))},
        "skipped": [{"stem": s, "reason": r} for s, r in skipped[:200]],
        "frames": dict(sorted(all_frames.items())),
    }
    write_import_record(out_p, rec_all)
    return ImportReport(out=out_p, written=tuple(written), present=tuple(present), unpaired=unpaired,
                        skipped=tuple(skipped), unposed=unposed_t, thinned=0, colour_frames=len(rgb_f),
                        depth_frames=len(dep_f), depth_scale=TUM_DEPTH_SCALE, intrinsics=intr,
                        poses=traj is not None, record=rec_all)
