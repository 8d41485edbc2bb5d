"""The synthetic world: its primitives (boxes, spheres, framed glass panes), materials with
procedural texture, and the :class:`Scene` that holds them with the camera and the lights.

World frame of the generator: x right, y up, z forward (meters). A scene's camera has
position ``cam_pos`` and rotation ``r_wc`` (camera -> world; camera frame OpenCV: x right,
y down, z forward). Everything here is plain data and small helpers; the ray caster
(:mod:`.raycast`), shading (:mod:`.shading`) and the scene sampler (:mod:`.rooms`) use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal, cast

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core.camera import Intrinsics

__all__ = [
    "FAILURES",
    "Box",
    "Failure",
    "Material",
    "MaterialSet",
    "PaneGeom",
    "PaneKind",
    "Scene",
    "Sphere",
    "WorldNoise",
    "camera_plane",
    "hash01",
    "rot_x",
    "rot_y",
    "rot_z",
    "smooth_field",
]

#: How the sensor behaves on a pane: the depth of what is behind it, no return, or blobs of both.
Failure = Literal["see_through", "no_return", "mixed"]
#: Where a pane stands: in a wall (window) or in the room (door, partition).
PaneKind = Literal["window", "door", "partition"]
FAILURES: tuple[Failure, ...] = ("see_through", "no_return", "mixed")
_F64 = npt.NDArray[np.float64]
_F32 = npt.NDArray[np.float32]


def smooth_field(rng: np.random.Generator, shape: tuple[int, int], cells: int) -> _F32:
    """Low-frequency random field (H, W) float32, normalised to max |value| = 1."""
    h, w = shape
    gy = max(2, int(round(cells * h / max(h, w))) + 1)
    gx = max(2, int(round(cells * w / max(h, w))) + 1)
    g = rng.standard_normal((gy, gx)).astype(np.float32)
    f = cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)
    m = float(np.abs(f).max())
    return (f / m if m > 0 else f).astype(np.float32)


@dataclass(frozen=True)
class WorldNoise:
    """Sum of a few random sinusoids of a 3-D point: smooth procedural texture."""

    freqs: _F64  # (K, 3) rad/m
    phases: _F64  # (K,)
    amps: _F64  # (K,)

    @staticmethod
    def make(rng: np.random.Generator, lo: float, hi: float, k: int = 4) -> WorldNoise:
        """``k`` sinusoids of random directions with frequencies log-uniform in [lo, hi]
        rad/m, amplitudes ~ 1 / sqrt(frequency) summing to 1."""
        dirs = rng.standard_normal((k, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        mags = np.exp(rng.uniform(math.log(lo), math.log(hi), k))
        amps = 1.0 / np.sqrt(mags)
        amps /= amps.sum()
        return WorldNoise(dirs * mags[:, None], rng.uniform(0, 2 * math.pi, k), amps)

    def __call__(self, p: npt.NDArray[Any]) -> npt.NDArray[Any]:
        """Noise (N,) in [-1, 1] at points p (N, 3) meters, in the dtype of ``p``."""
        dt = p.dtype
        return np.sin(p @ self.freqs.T.astype(dt) + self.phases.astype(dt)) @ self.amps.astype(dt)


def hash01(i: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """A deterministic pseudo-random value in [0, 1) per (integer-valued) element of ``i``."""
    x = np.sin(i * 12.9898 + 78.233) * 43758.5453
    return x - np.floor(x)


@dataclass(frozen=True)
class Material:
    """A surface: albedo, texture kind and period, its noise, and whether it is lit by the sun."""

    base: _F64  # (3,) RGB albedo in [0, 1]
    tex: str  # plain, planks, tiles, facade, foliage, ground, sky, wood
    noise: WorldNoise
    scale: float = 0.2  # texture period, meters
    outdoor: bool = False


@dataclass(frozen=True)
class Box:
    """A box (room, furniture, building), world frame: centre and half sizes (meters), a yaw
    about world up (radians) and one material id per face."""

    center: _F64
    half: _F64
    yaw: float
    mats: tuple[int, ...]  # 6 material ids: -x, +x, -y, +y, -z, +z faces
    inside: bool = False  # the ray starts inside (room, outdoor shell)

    @property
    def rot(self) -> _F64:
        """(3, 3) rotation world -> box frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


@dataclass(frozen=True)
class Sphere:
    """A sphere (a tree's crown), world frame, meters."""

    center: _F64
    radius: float
    mat: int


@dataclass(frozen=True)
class PaneGeom:
    """A framed glass pane, world frame: centre, unit axes along (``ex``) and up (``ey``),
    glass half sizes ``a`` x ``b`` and frame width ``fw`` (meters), the sensor's
    behaviour on it, and (windows) the room face it is set in."""

    kind: PaneKind
    center: _F64  # world
    ex: _F64  # along the pane (horizontal), unit
    ey: _F64  # up, unit
    a: float  # glass half width, m
    b: float  # glass half height, m
    fw: float  # frame width, m
    frame_mat: int
    failure: Failure
    wall_face: int = -1  # room face index for windows, else -1
    tint: _F64 = field(default_factory=lambda: np.array([0.55, 0.68, 0.70]))
    alpha: float = 0.2

    @property
    def normal(self) -> _F64:
        """(3,) unit normal ``ex x ey``, world frame."""
        n = np.cross(self.ex, self.ey)
        return cast(_F64, n / np.linalg.norm(n))


@dataclass(frozen=True)
class Scene:
    """Everything a view renders: the camera (intrinsics, position, camera -> world
    rotation), the room, furniture, outdoor objects, panes, materials and lights. A new
    view of the same world is ``dataclasses.replace(scene, cam_pos=..., r_wc=...)``."""

    intr: Intrinsics
    cam_pos: _F64  # world
    r_wc: _F64  # camera -> world rotation
    room: Box
    furniture: tuple[Box, ...]
    outdoor: tuple[Box | Sphere, ...]  # the shell first
    panes: tuple[PaneGeom, ...]
    materials: tuple[Material, ...]
    light: _F64  # indoor point light, world
    sun: _F64  # unit direction towards the sun
    room_dims: tuple[float, float, float, float, float]  # x0, x1, height, z_back, z_front

    @property
    def supports(self) -> tuple[Box, ...]:
        """Half walls under raised partitions (derived from the panes)."""
        out = []
        for p in self.panes:
            bottom = float(p.center[1] - p.b - p.fw)
            if p.kind == "partition" and bottom > 0.05:
                c = np.array([p.center[0], bottom / 2, p.center[2]])
                yaw = math.atan2(-float(p.ex[2]), float(p.ex[0]))
                out.append(Box(c, np.array([p.a + p.fw, bottom / 2, 0.05]), yaw,
                                (self.room.mats[0],) * 6))
        return tuple(out)

    @property
    def objects(self) -> list[Box | Sphere | PaneGeom]:
        """Every object in casting order: room, furniture, supports, outdoor, panes."""
        return [self.room, *self.furniture, *self.supports, *self.outdoor, *self.panes]

    @property
    def first_pane(self) -> int:
        """Index in :attr:`objects` of the first pane."""
        return 1 + len(self.furniture) + len(self.supports) + len(self.outdoor)


def camera_plane(pane: PaneGeom, scene: Scene) -> tuple[_F64, float]:
    """The plane of ``pane`` in the frame of ``scene``'s camera: (normal (3,) float64,
    offset meters) with ``normal . P + offset = 0`` and ``offset >= 0`` (the normal faces
    the camera)."""
    r_cw = scene.r_wc.T
    nrm = r_cw @ pane.normal
    offset = -float(nrm @ (r_cw @ (pane.center - scene.cam_pos)))
    if offset < 0:
        nrm, offset = -nrm, -offset
    return nrm, offset


def rot_x(a: float) -> _F64:
    """(3, 3) rotation by ``a`` radians about x."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> _F64:
    """(3, 3) rotation by ``a`` radians about y."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def rot_z(a: float) -> _F64:
    """(3, 3) rotation by ``a`` radians about z."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


class MaterialSet:
    """The materials of a scene being built: :meth:`add` one (its colour jittered by the
    set's random generator) and get its id; ``items`` is the list a :class:`Scene` takes."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.items: list[Material] = []

    def add(self, base: npt.ArrayLike, tex: str = "plain", scale: float = 0.2,
            outdoor: bool = False, jitter: float = 0.05) -> int:
        """Add a material of albedo ``base`` (RGB in [0, 1], each channel scaled by
        1 +- ``jitter``); returns its id."""
        b = np.clip(np.asarray(base, dtype=np.float64) * self.rng.uniform(1 - jitter, 1 + jitter, 3), 0, 1)
        self.items.append(Material(b, tex, WorldNoise.make(self.rng, 1.5, 25.0), scale, outdoor))
        return len(self.items) - 1
