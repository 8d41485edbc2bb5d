"""Rigid transforms of a recording: interpolation (slerp) and a small tf tree.

A pose is a (4, 4) float64 matrix ``T_parent_child`` (child-frame points to the parent
frame, meters). Quaternions are Hamilton ``(qx, qy, qz, qw)`` as in ROS. Between two samples
the translation is interpolated linearly and the rotation by slerp; a stamp outside the
samples has no pose (like tf2, nothing is extrapolated). Frame names are compared without a
leading ``/`` (tf2 does the same).
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from glassrecon_core.nav.sequence import quaternion_to_matrix

from .layout import RecordingError

__all__ = ["TfTree", "Trajectory", "pose_matrix", "slerp"]

_F64 = npt.NDArray[np.float64]


def _unit(q: npt.ArrayLike) -> _F64:
    v = np.asarray(q, dtype=np.float64).reshape(4)
    n = float(np.linalg.norm(v))
    if not math.isfinite(n) or n < 1e-12:
        raise RecordingError(f"quaternion must be finite and non-zero, got {v.tolist()}")
    return v / n


def slerp(q0: npt.ArrayLike, q1: npt.ArrayLike, w: float) -> _F64:
    """Unit quaternion (4,) ``(x, y, z, w)`` a fraction ``w`` in [0, 1] of the shortest arc
    from ``q0`` to ``q1`` (both normalised first; nearly equal ones are lerped)."""
    a, b = _unit(q0), _unit(q1)
    d = float(a @ b)
    if d < 0:
        b, d = -b, -d
    if d > 0.9995:
        out = a + w * (b - a)
        return out / np.linalg.norm(out)
    theta = math.acos(min(1.0, d))
    s = math.sin(theta)
    return (math.sin((1 - w) * theta) / s) * a + (math.sin(w * theta) / s) * b


def pose_matrix(translation: npt.ArrayLike, quaternion_xyzw: npt.ArrayLike) -> _F64:
    """(4, 4) float64 of a translation (3,) meters and a quaternion (4,) ``(x, y, z, w)``."""
    t = np.eye(4)
    t[:3, :3] = quaternion_to_matrix(quaternion_xyzw)
    t[:3, 3] = np.asarray(translation, dtype=np.float64).reshape(3)
    return t


def _inverse(t: _F64) -> _F64:
    out = np.eye(4)
    r = t[:3, :3]
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ t[:3, 3]
    return out


class Trajectory:
    """Time-stamped poses of one frame in another, interpolated on demand.

    Add samples with :meth:`add` (any order); :meth:`at` gives the pose at a stamp (s)."""

    def __init__(self) -> None:
        self._t: list[float] = []
        self._x: list[tuple[float, ...]] = []
        self._arrays: tuple[_F64, _F64] | None = None

    def __len__(self) -> int:
        return len(self._t)

    def add(self, stamp_s: float, translation: npt.ArrayLike, quaternion_xyzw: npt.ArrayLike) -> None:
        """One sample: stamp in seconds, translation (3,) meters, quaternion (4,) (x, y, z, w)."""
        q = _unit(quaternion_xyzw)
        tr = np.asarray(translation, dtype=np.float64).reshape(3)
        if not (math.isfinite(stamp_s) and np.isfinite(tr).all()):
            raise RecordingError("a transform has a non-finite stamp or translation")
        self._t.append(float(stamp_s))
        self._x.append((*tr.tolist(), *q.tolist()))
        self._arrays = None

    def _sorted(self) -> tuple[_F64, _F64]:
        if self._arrays is None:
            t = np.asarray(self._t, dtype=np.float64)
            x = np.asarray(self._x, dtype=np.float64).reshape(-1, 7)
            o = np.argsort(t, kind="stable")
            self._arrays = (t[o], x[o])
        return self._arrays

    @property
    def span_s(self) -> tuple[float, float] | None:
        """(first, last) stamp, seconds, or None when empty."""
        if not self._t:
            return None
        t, _ = self._sorted()
        return float(t[0]), float(t[-1])

    def at(self, stamp_s: float, *, max_gap_s: float | None = None, tolerance_s: float = 0.0) -> _F64 | None:
        """Pose (4, 4) at ``stamp_s``: between the two samples around it (linear + slerp),
        or the nearest sample when within ``tolerance_s``. None outside the samples, or when
        the two around it are more than ``max_gap_s`` apart."""
        if not self._t:
            return None
        t, x = self._sorted()
        i = int(np.searchsorted(t, stamp_s, side="right"))  # t[i-1] <= stamp < t[i]
        if 0 < i < t.size and t[i - 1] <= stamp_s <= t[i]:
            t0, t1 = float(t[i - 1]), float(t[i])
            if max_gap_s is None or t1 - t0 <= max_gap_s:
                w = 0.0 if t1 <= t0 else (stamp_s - t0) / (t1 - t0)
                tr = (1 - w) * x[i - 1, :3] + w * x[i, :3]
                return pose_matrix(tr, slerp(x[i - 1, 3:], x[i, 3:], w))
        cand = [j for j in (i - 1, i) if 0 <= j < t.size]
        j = min(cand, key=lambda k: abs(float(t[k]) - stamp_s))
        if abs(float(t[j]) - stamp_s) <= tolerance_s:
            return pose_matrix(x[j, :3], x[j, 3:])
        return None


@dataclass(frozen=True)
class _Edge:
    parent: str
    static: bool


def _name(frame: str) -> str:
    return frame.lstrip("/")


class TfTree:
    """The tf tree of a recording (``/tf`` and ``/tf_static``): each child frame has one
    parent; :meth:`lookup` composes the chain between two frames at a stamp."""

    def __init__(self) -> None:
        self._edges: dict[str, _Edge] = {}
        self._dynamic: dict[str, Trajectory] = defaultdict(Trajectory)
        self._static: dict[str, _F64] = {}

    def add(self, parent: str, child: str, stamp_s: float, translation: npt.ArrayLike,
            quaternion_xyzw: npt.ArrayLike, *, static: bool) -> None:
        """One transform ``T_parent_child`` (a TransformStamped). A child keeps the first
        parent it was given (a tree); later transforms of it to another parent are ignored."""
        p, c = _name(parent), _name(child)
        if not p or not c or p == c:
            return
        edge = self._edges.get(c)
        if edge is not None and edge.parent != p:
            return
        if static:
            self._edges[c] = _Edge(p, True)
            self._static[c] = pose_matrix(translation, quaternion_xyzw)
        else:
            if edge is None or edge.static:
                self._edges[c] = _Edge(p, False)
            self._dynamic[c].add(stamp_s, translation, quaternion_xyzw)

    @property
    def frames(self) -> list[str]:
        """Every frame named, sorted."""
        return sorted(set(self._edges) | {e.parent for e in self._edges.values()})

    def __len__(self) -> int:
        return len(self._edges)

    def _chain(self, frame: str) -> list[str]:
        """``frame``, its parent, ..., the root."""
        out = [frame]
        while out[-1] in self._edges and len(out) <= len(self._edges) + 1:
            out.append(self._edges[out[-1]].parent)
        return out

    def check(self, target: str, source: str) -> None:
        """RecordingError unless both frames are in the tree and connected."""
        t, s = _name(target), _name(source)
        names = self.frames
        shown = ", ".join(names[:30]) + (" ..." if len(names) > 30 else "")
        for f in (t, s):
            if f not in names:
                raise RecordingError(f"tf has no frame '{f}' (frames in /tf and /tf_static: "
                                     f"{shown or 'none'})")
        if self._chain(t)[-1] != self._chain(s)[-1]:
            raise RecordingError(f"tf has no chain between '{t}' and '{s}' (they are in different trees; "
                                 f"frames: {shown})")

    def _to_root(self, frame: str, stamp_s: float) -> _F64 | None:
        """T_root_frame at the stamp, or None when a moving link has no sample around it."""
        out = np.eye(4)
        for child in self._chain(frame)[:-1]:
            edge = self._edges[child]
            if edge.static:
                link = self._static[child]
            else:
                got = self._dynamic[child].at(stamp_s)
                if got is None:
                    return None
                link = got
            out = link @ out
        return out

    def lookup(self, target: str, source: str, stamp_s: float) -> _F64 | None:
        """T_target_source (4, 4) at ``stamp_s`` seconds: source-frame points to the target
        frame, every moving link interpolated at the stamp. None when a moving link has no
        samples around the stamp; RecordingError for unknown or unconnected frames."""
        t, s = _name(target), _name(source)
        self.check(t, s)
        a = self._to_root(t, stamp_s)
        b = self._to_root(s, stamp_s)
        if a is None or b is None:
            return None
        return _inverse(a) @ b
