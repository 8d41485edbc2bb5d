"""Hand-made analytic test scenes, written WITHOUT glassrecon's own writers (plain cv2/json),
so tests can check that glassrecon reads a dataset made by another tool."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

W, H = 320, 240
FX = FY = 280.0
CX, CY = 159.5, 119.5


def _plane_depth(n: np.ndarray, d: float) -> np.ndarray:
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    rays = np.stack([(u - CX) / FX, (v - CY) / FY, np.ones_like(u)], -1)
    with np.errstate(divide="ignore"):
        z = -d / (rays @ n)
    return np.where(z > 0, z, np.inf)


@dataclass
class ForeignScene:
    rgb: np.ndarray  # (H, W, 3) uint8 RGB
    sensor_m: np.ndarray  # (H, W) float64
    mask: np.ndarray  # (H, W) uint8 binary 0/255
    true_glass_m: np.ndarray  # (H, W) float64, depth of the glass surface (inf elsewhere)
    clicks: list[list[list[int]]]  # per pane, [[u, v], ...] on the frame
    pane_boxes: list[tuple[int, int, int, int]]  # (v0, v1, u0, u1)


def make_scene(seed: int = 0, noise_m: float = 0.002) -> ForeignScene:
    rng = np.random.default_rng(seed)
    # back wall tilted, 4 m away; a window in it; a glass partition at 2 m, turned 30 degrees
    n_wall = np.array([0.15, 0.05, -1.0])
    n_wall /= np.linalg.norm(n_wall)
    wall = _plane_depth(n_wall, 4.0)
    a = np.deg2rad(30)
    n_part = np.array([np.sin(a), 0.0, -np.cos(a)])
    part = _plane_depth(n_part, 2.0)
    outside = np.full((H, W), 12.0)
    true = wall.copy()
    sensor = wall.copy()
    mask = np.zeros((H, W), np.uint8)
    boxes = [(40, 110, 30, 120), (90, 200, 190, 290)]
    clicks = []
    for k, ((v0, v1, u0, u1), surf, behind) in enumerate([(boxes[0], wall, outside), (boxes[1], part, wall)]):
        f = 6  # frame width, pixels, coplanar with the pane
        true[v0 - f : v1 + f, u0 - f : u1 + f] = surf[v0 - f : v1 + f, u0 - f : u1 + f]
        sensor[v0 - f : v1 + f, u0 - f : u1 + f] = surf[v0 - f : v1 + f, u0 - f : u1 + f]
        true[v0:v1, u0:u1] = surf[v0:v1, u0:u1]
        if k == 0:
            sensor[v0:v1, u0:u1] = behind[v0:v1, u0:u1]  # see-through
        else:
            sensor[v0:v1, u0:u1] = 0.0  # no return
        mask[v0:v1, u0:u1] = 255
        m = f // 2
        clicks.append(
            [
                [u0 - m, v0 - m],
                [u1 + m - 1, v0 - m],
                [u1 + m - 1, v1 + m - 1],
                [u0 - m, v1 + m - 1],
                [(u0 + u1) // 2, v0 - m],
                [u0 - m, (v0 + v1) // 2],
            ]
        )
    noisy = sensor + rng.normal(0, noise_m, sensor.shape) * (sensor > 0)
    rgb = np.clip(rng.normal(120, 20, (H, W, 3)), 0, 255).astype(np.uint8)
    rgb[mask > 0] = (rgb[mask > 0] * 0.5 + np.array([40, 90, 110])).astype(np.uint8)
    glass = np.where(mask > 0, true, np.inf)
    return ForeignScene(rgb, noisy, mask, glass, clicks, boxes)


def write_foreign_dataset(
    root: Path, stems: tuple[str, ...] = ("room_a", "room_b")
) -> dict[str, ForeignScene]:
    """Write scenes with cv2/json only: JPG RGB, 255-binary masks, K as a nested matrix
    without width/height or depth_scale (defaults apply: 4000 units per meter)."""
    scenes = {}
    for d in ("images", "sensor_depths", "masks", "intrinsics", "annotations"):
        (root / d).mkdir(parents=True, exist_ok=True)
    for i, stem in enumerate(stems):
        sc = make_scene(seed=i)
        cv2.imwrite(str(root / "images" / f"{stem}.jpg"), cv2.cvtColor(sc.rgb, cv2.COLOR_RGB2BGR))
        units = np.clip(np.round(sc.sensor_m * 4000), 0, 65535).astype(np.uint16)
        units[~np.isfinite(sc.sensor_m)] = 0
        cv2.imwrite(str(root / "sensor_depths" / f"{stem}.png"), units)
        cv2.imwrite(str(root / "masks" / f"{stem}.png"), sc.mask)
        (root / "intrinsics" / f"{stem}.json").write_text(
            json.dumps({"K": [[FX, 0, CX], [0, FY, CY], [0, 0, 1]]})
        )
        # instances listed without mask_id in the second sample: matched by hull
        inst = [{"mask_id": (j + 1) if i == 0 else None, "points": c} for j, c in enumerate(sc.clicks)]
        if i == 1:
            inst = [{"points": c} for c in sc.clicks]
        (root / "annotations" / f"{stem}.json").write_text(json.dumps({"instances": inst}))
        scenes[stem] = sc
    return scenes
