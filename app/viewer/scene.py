"""What the 3D view shows for one sample, and how it is put into a viser scene.

:func:`build_sample_scene` composes core functions into a :class:`SampleScene` (no
viser): the point clouds of the raw sensor depth, of the ground truth and of an aligned
prior (one shared pixel-grid stride keeps each within the point budget), each fitted
pane as a polygon on its plane, the clicked points in 3D, and what the camera frustum
needs. The prior is aligned as an :class:`~glassrecon_core.alignment.request.AlignRequest` says,
through :func:`glassrecon_core.evaluation.pipeline.evaluate_method` (the call the compare page and
``glassrecon eval`` make), and scored against the same GT file, so the AbsRel the 3D view
states (:class:`PriorScore`) is the compare page's for the same request.
:class:`SceneView` puts a SampleScene into a viser ``SceneApi`` (a client's own
``client.scene``) and applies :class:`ViewOptions` (layer toggles, colours, point size,
layout) without resending what did not change.

Frames: everything is in the sample's camera frame (x right, y down, z forward,
meters); the viewer's up direction is -y. Node names (stable, tests rely on them)::

    /raw/points  /gt/points  /prior/points            point clouds (float32 positions)
    /panes/pane_<id>/plane                            semi-transparent pane polygon
    /panes/pane_<id>/outline                          its outline
    /panes/pane_<id>/label                            "pane <id>: <source>" (suggested,
                                                      edited or manual) at its centre
    /clicks/pane_<id>/<k>                             clicked point k (small sphere)
    /camera                                           the sensor's frustum with its image

The polygon and outline vertices sent are exactly on the fitted plane; both nodes are
drawn scaled by ``1 - PANE_LIFT`` about the camera centre (their node scale), which moves
the pane ``PANE_LIFT`` of its depth towards the camera without changing where it falls in
the image, so it shows in front of the GT points that lie on it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, get_args

import numpy as np
import numpy.typing as npt

from app.services.nav import NavService
from glassrecon_core import tolerances as tol
from glassrecon_core.alignment.request import AlignRequest, mask_statement
from glassrecon_core.camera import Intrinsics, backproject_pixels
from glassrecon_core.conventions import Space, sensor_valid
from glassrecon_core.errors import GlassReconError
from glassrecon_core.evaluation.colormap import instance_colors
from glassrecon_core.evaluation.metrics import DepthMetrics
from glassrecon_core.evaluation.pipeline import evaluate_method
from glassrecon_core.evaluation.provenance import AGREEMENT_NOTE
from glassrecon_core.evaluation.table import parse_methods
from glassrecon_core.groundtruth import build_ground_truth
from glassrecon_core.io.dataset import Sample
from glassrecon_core.nav.uncertainty import read_uncertainty_file
from glassrecon_core.planes import Plane
from glassrecon_core.pointcloud import (
    Cloud,
    PanePolygon,
    budget_stride,
    depth_cloud,
    error_colors,
    grid_select,
    pane_polygon,
    robust_bounds,
)

if TYPE_CHECKING:
    from viser import SceneApi

__all__ = [
    "CAMERA_NODE",
    "DEFAULT_BUDGET",
    "LAYERS",
    "PANE_LIFT",
    "CloudLayer",
    "ColorMode",
    "LayerName",
    "Layout",
    "PaneOverlay",
    "PriorInput",
    "PriorScore",
    "SampleScene",
    "SceneView",
    "ViewOptions",
    "build_sample_scene",
    "click_node",
    "cloud_node",
    "default_point_size",
    "label_node",
    "outline_node",
    "plane_node",
    "read_frame_uncertainty",
]

LayerName = Literal["raw", "gt", "prior"]
ColorMode = Literal["rgb", "error", "uncertainty"]
Layout = Literal["overlay", "side_by_side"]
LAYERS: tuple[LayerName, ...] = get_args(LayerName)
COLOR_MODES: tuple[str, ...] = get_args(ColorMode)
LAYOUTS: tuple[str, ...] = get_args(Layout)

#: Default most points per cloud.
DEFAULT_BUDGET = 500_000
CAMERA_NODE = "/camera"
_LABELS = {"raw": "raw sensor depth", "gt": "ground truth", "prior": "aligned prior"}
_PLANE_OPACITY = 0.45
#: Panes are drawn this fraction of their depth nearer the camera (module docstring).
PANE_LIFT = 0.003
_THUMB_WIDTH = 160


def cloud_node(layer: str) -> str:
    """Scene node of a point cloud layer: ``/raw/points``, ``/gt/points``, ``/prior/points``."""
    return f"/{layer}/points"


def plane_node(mask_id: int) -> str:
    """Scene node of pane ``mask_id``'s polygon."""
    return f"/panes/pane_{mask_id}/plane"


def outline_node(mask_id: int) -> str:
    """Scene node of pane ``mask_id``'s outline."""
    return f"/panes/pane_{mask_id}/outline"


def label_node(mask_id: int) -> str:
    """Scene node of pane ``mask_id``'s label (its id and the source of its points)."""
    return f"/panes/pane_{mask_id}/label"


def click_node(mask_id: int, k: int) -> str:
    """Scene node of the ``k``-th clicked point of pane ``mask_id``."""
    return f"/clicks/pane_{mask_id}/{k}"


@dataclass(frozen=True)
class PriorInput:
    """A precomputed prior to align and show. values: (H, W) float32 relative depth or
    disparity (see ``space``); metric priors are shown unaligned (method ``none``)."""

    name: str
    values: npt.NDArray[np.float32]
    space: Space
    metric: bool = False


@dataclass(frozen=True)
class CloudLayer:
    """One point cloud: ``cloud`` (float32 points, RGB, error vs GT in meters) and a label."""

    name: LayerName
    label: str
    cloud: Cloud


@dataclass(frozen=True)
class PaneOverlay:
    """A fitted pane: its plane, its polygon on the plane and the clicked points lifted to
    3D (clicks_m: (K, 3) float32 meters; clicks without sensor depth are left out).
    source: where its points came from (suggested, edited or manual)."""

    mask_id: int
    plane: Plane
    polygon: PanePolygon
    clicks_m: npt.NDArray[np.float32]
    rms_m: float | None
    color: tuple[int, int, int]
    source: str = "manual"


@dataclass(frozen=True)
class PriorScore:
    """How the shown aligned prior compares with the GT. request: what aligned it (its
    space resolved); scale, shift: the fit; image / glass: AbsRel and delta1 over the
    image and over glass pixels (NaN, n = 0 without GT); mask_used: whether the glass
    mask took part in the fit; gt_source: ``"GT file"`` (the evaluation depth the compare
    page and eval score against) or ``"annotation"`` (no GT file yet) or ``None``."""

    prior: str
    request: AlignRequest
    scale: float
    shift: float
    image: DepthMetrics
    glass: DepthMetrics
    mask_used: bool
    gt_source: str | None
    #: the method's glass depth and the GT are planes fitted to the same sensor depth
    #: (planes against clicked GT): its AbsRel is agreement, not accuracy (‡)
    agreement: bool = False

    def text(self) -> str:
        """Markdown lines for the 3D view's panel."""
        r = self.request
        opts = ", ".join(f"{k}={v}" for k, v in r.options.items())
        lines = [f"prior **{self.prior}** aligned by **{r.method}** ({r.space}, seed {r.seed}"
                 + (f"; {opts}" if opts else "") + ")",
                 f"{mask_statement(r.use_mask, self.mask_used, method=r.method)}"]
        if self.gt_source is None:
            lines.append("AbsRel: no ground truth")
        else:
            glass = (f", glass {self.glass.absrel:.4f}" if math.isfinite(self.glass.absrel) else "")
            lines.append(f"AbsRel {self.image.absrel:.4f}{glass} (δ1 {self.image.delta1:.3f}; "
                         f"vs the {self.gt_source})" + (" ‡" if self.agreement else ""))
            if self.agreement:
                lines.append(AGREEMENT_NOTE)
        return "  \n".join(lines)


@dataclass(frozen=True)
class SampleScene:
    """Everything the 3D view draws for one sample (see the module docstring).

    stride: the pixel-grid stride of every cloud (1 = all pixels). median_depth_m: median
    z of the shown points (camera placement, sizes). notes: what could not be shown and why.
    prior_score: the aligned prior's request and metrics (None without a shown prior).
    """

    stem: str
    intrinsics: Intrinsics
    stride: int
    budget: int
    clouds: tuple[CloudLayer, ...]
    panes: tuple[PaneOverlay, ...]
    thumbnail: npt.NDArray[np.uint8]
    median_depth_m: float
    extent_x_m: float
    notes: tuple[str, ...] = ()
    prior_score: PriorScore | None = None
    #: (H, W) float32 meters, one sigma: the corrected depth's uncertainty of this frame
    #: (``uncertainty/<stem>.npy`` of ``correct``; 0 = no corrected depth), or None
    uncertainty_m: npt.NDArray[np.float32] | None = None

    def layer(self, name: str) -> CloudLayer | None:
        """The cloud layer ``name`` or None when the sample has none."""
        for c in self.clouds:
            if c.name == name:
                return c
        return None


def _aligned_prior(sample: Sample, prior: PriorInput, request: AlignRequest,
                   gt_built: npt.NDArray[np.float32] | None, gt_provenance: str = "unknown",
                   ) -> tuple[npt.NDArray[np.float32], PriorScore]:
    """The prior aligned as ``request`` says and scored as the compare page scores it
    (against the GT file; the GT built from the annotation only when there is none).
    gt_provenance: where the GT file comes from (evaluation/provenance.py)."""
    parse_methods([request.method], metric=prior.metric)  # none: only a metric prior
    gt, source, prov = sample.gt_depth_m, "GT file", gt_provenance
    if gt is None:
        gt, source, prov = gt_built, "annotation", "clicks"
    a, scored = evaluate_method(prior.values, sample.depth_m, gt, sample.mask, request,
                                space=prior.space, stem=sample.stem,
                                intrinsics=sample.intrinsics,  # planes: the pane planes
                                gt_source=prov)
    score = PriorScore(prior=prior.name, request=request.with_space(prior.space), scale=a.scale,
                       shift=a.shift, image=scored.all_m, glass=scored.glass,
                       mask_used=a.diagnostics.mask_used, gt_source=source if gt is not None else None,
                       agreement=gt is not None and not scored.independent)
    return a.depth, score


def build_sample_scene(
    sample: Sample,
    *,
    budget: int = DEFAULT_BUDGET,
    prior: PriorInput | None = None,
    request: AlignRequest | None = None,
    gt_provenance: str = "unknown",
    uncertainty_m: npt.NDArray[np.float32] | None = None,
) -> SampleScene:
    """The 3D view of ``sample``.

    GT: from the sample's annotation (``build_ground_truth``: the same planes as the
    panes drawn), else the sample's GT file, else none. budget: most points per cloud
    (>= 1); one stride for all clouds (the smallest that fits the fullest layer). prior:
    aligned to the raw depth as ``request`` says (default: robust, seed 0, blind; ``none``
    for a metric prior, shown as is) and scored (``prior_score``); a failed alignment
    becomes a note. gt_provenance: where the sample's GT file comes from
    (:func:`glassrecon_core.evaluation.provenance.gt_source`): ``planes`` against ``clicks``
    GT is marked ‡ in the panel. uncertainty_m: (H, W) float32 meters, the frame's
    per-pixel uncertainty (:func:`read_frame_uncertainty`), for the ``uncertainty`` colours.
    """
    if request is not None:
        req = request
    else:
        req = AlignRequest(method="none" if prior is not None and prior.metric else "robust")
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise GlassReconError(f"point budget must be an integer >= 1, got {budget!r}")
    intr = sample.intrinsics
    notes: list[str] = []
    depths: dict[LayerName, tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_]]] = {}
    raw = np.asarray(sample.depth_m, dtype=np.float32)
    depths["raw"] = (raw, sensor_valid(raw))

    panes: list[PaneOverlay] = []
    gt: npt.NDArray[np.float32] | None = None
    if sample.annotation is not None and sample.annotation.instances:
        built = build_ground_truth(raw, sample.mask, intr, sample.annotation)
        gt = built.gt_depth_m
        colours = instance_colors(max(sample.instance_ids + [1]) + 1)
        for fit, inst in zip(built.instances, sample.annotation.instances, strict=True):
            if not fit.usable or fit.plane is None or fit.mask_id is None:
                continue
            has = fit.point_depths_m > 0
            clicks = backproject_pixels(
                intr, fit.points_uv[has, 0], fit.points_uv[has, 1], fit.point_depths_m[has]
            ).astype(np.float32)
            c = colours[fit.mask_id % len(colours)]
            panes.append(PaneOverlay(
                mask_id=fit.mask_id, plane=fit.plane,
                polygon=pane_polygon(fit.plane, sample.mask == fit.mask_id, intr),
                clicks_m=clicks, rms_m=fit.rms_m, color=(int(c[0]), int(c[1]), int(c[2])),
                source=inst.source,
            ))
    elif sample.gt_depth_m is not None:
        gt = np.asarray(sample.gt_depth_m, dtype=np.float32)
    if gt is not None:
        depths["gt"] = (gt, np.isfinite(gt) & (gt > tol.GT_VALID_MIN_M))
    else:
        notes.append("no ground truth: the sample has no annotation and no GT file")

    score: PriorScore | None = None
    if prior is not None:
        try:
            pd, score = _aligned_prior(sample, prior, req, gt, gt_provenance)
            depths["prior"] = (pd, np.isfinite(pd) & (pd > 0))
        except GlassReconError as exc:
            notes.append(f"prior {prior.name}: {exc}")

    fullest = max(depths.values(), key=lambda dv: int(np.count_nonzero(dv[1])))[1]
    stride = budget_stride(fullest, budget=budget)
    raw_clean = np.where(depths["raw"][1], raw, np.float32(0.0))
    clouds = []
    for name in LAYERS:
        if name not in depths:
            continue
        d, valid = depths[name]
        # Error against the GT; the GT layer's error is |raw - GT| (where the sensor is off).
        cloud = depth_cloud(d, intr, select=grid_select(valid, stride=stride), rgb=sample.rgb,
                            reference_m=raw_clean if name == "gt" else gt)
        label = _LABELS[name] if name != "prior" or prior is None else f"prior {prior.name}"
        clouds.append(CloudLayer(name=name, label=label, cloud=cloud))

    all_pts = np.concatenate([c.cloud.points_m for c in clouds]) if clouds else np.zeros((0, 3))
    lo, hi = robust_bounds(all_pts)
    median_z = float(np.median(all_pts[:, 2])) if all_pts.shape[0] else 1.0
    step = max(1, math.ceil(sample.rgb.shape[1] / _THUMB_WIDTH))
    return SampleScene(
        stem=sample.stem, intrinsics=intr, stride=stride, budget=budget, clouds=tuple(clouds),
        panes=tuple(panes), thumbnail=np.ascontiguousarray(sample.rgb[::step, ::step]),
        median_depth_m=median_z if median_z > 0 else 1.0,
        extent_x_m=float(max(hi[0] - lo[0], 0.5)), notes=tuple(notes), prior_score=score,
        uncertainty_m=uncertainty_m if uncertainty_m is not None and uncertainty_m.shape == raw.shape
        else None,
    )


def read_frame_uncertainty(root: Path | None, stem: str,
                           shape: tuple[int, int]) -> npt.NDArray[np.float32] | None:
    """Frame ``stem``'s uncertainty map (H, W) float32 meters of the dataset ``root``: the
    one of the corrected depth the nav page shows
    (:meth:`app.services.nav.NavService.served_uncertainty_path`: beside ``correct --out
    DIR``'s depth when the corrected map was made from it, else ``uncertainty/<stem>.npy``),
    or None when it has none or it does not fit the frame (its points are then grey in the
    ``uncertainty`` colours)."""
    if root is None:
        return None
    try:
        p = NavService(Path(root)).served_uncertainty_path(stem)
        return read_uncertainty_file(p, shape=shape) if p.is_file() else None
    except GlassReconError:
        return None


# ------------------------------------------------------------------------------ viser


@dataclass(frozen=True)
class ViewOptions:
    """How a SampleScene is shown. point_size_m: None = from the sample (about 1.2 point
    spacings at the median depth). error_max_m: the red end of the error colours."""

    layers: Mapping[str, bool] = field(default_factory=lambda: dict.fromkeys(LAYERS, True))
    show_planes: bool = True
    show_clicks: bool = True
    show_camera: bool = True
    color_mode: ColorMode = "rgb"
    error_max_m: float = 0.10
    point_size_m: float | None = None
    layout: Layout = "overlay"

    def __post_init__(self) -> None:
        if self.color_mode not in COLOR_MODES:
            raise GlassReconError(
                f"colour mode must be one of {', '.join(COLOR_MODES)}, got {self.color_mode!r}"
            )
        if self.layout not in LAYOUTS:
            raise GlassReconError(f"layout must be one of {', '.join(LAYOUTS)}, got {self.layout!r}")
        if not (math.isfinite(self.error_max_m) and self.error_max_m > 0):
            raise GlassReconError(f"error colour range must be > 0 m, got {self.error_max_m!r}")
        if self.point_size_m is not None and not (math.isfinite(self.point_size_m) and self.point_size_m > 0):
            raise GlassReconError(f"point size must be > 0 m, got {self.point_size_m!r}")


def default_point_size(scene: SampleScene) -> float:
    """About 1.2 point spacings at the median depth, meters."""
    return 1.2 * scene.stride * scene.median_depth_m / scene.intrinsics.fx


def _colours(layer: CloudLayer, opts: ViewOptions,
             uncertainty_m: npt.NDArray[np.float32] | None = None) -> npt.NDArray[np.uint8]:
    if opts.color_mode == "uncertainty":  # the sigma at each point's pixel; grey without one
        px = layer.cloud.pixels
        sigma = (uncertainty_m[px[:, 1], px[:, 0]] if uncertainty_m is not None
                 else np.zeros(px.shape[0], dtype=np.float32))
        return error_colors(sigma, vmax_m=opts.error_max_m, valid=sigma > 0)
    if opts.color_mode == "error":
        return error_colors(layer.cloud.error_m, vmax_m=opts.error_max_m)
    return layer.cloud.rgb


class SceneView:
    """A SampleScene in one viser scene (``client.scene``); call from one thread at a time."""

    def __init__(self, scene: SceneApi) -> None:
        self.scene = scene
        self.current: SampleScene | None = None
        self.options = ViewOptions()
        self._clouds: dict[str, Any] = {}
        self._groups: dict[str, Any] = {}
        self._nodes: list[Any] = []

    def clear(self) -> None:
        for h in reversed(self._nodes):
            h.remove()
        self._nodes.clear()
        self._clouds.clear()
        self._groups.clear()
        self.current = None

    def show(self, sample_scene: SampleScene, options: ViewOptions | None = None) -> None:
        """Replace what is shown by ``sample_scene``."""
        opts = options or self.options
        self.clear()
        self.current = sample_scene
        self.options = opts
        s = self.scene
        size = opts.point_size_m or default_point_size(sample_scene)
        for key in ("panes", "clicks"):
            self._groups[key] = s.add_frame(f"/{key}", show_axes=False)
            self._nodes.append(self._groups[key])
        r = max(0.004, 0.008 * sample_scene.median_depth_m)
        for pane in sample_scene.panes:
            if not pane.polygon.empty:
                self._nodes.append(s.add_mesh_simple(
                    plane_node(pane.mask_id), pane.polygon.vertices_m, pane.polygon.faces,
                    color=pane.color, opacity=_PLANE_OPACITY, side="double", scale=1.0 - PANE_LIFT,
                    material="toon3", flat_shading=True,
                    cast_shadow=False, receive_shadow=False, visible=opts.show_planes,
                ))
                self._nodes.append(s.add_line_segments(
                    outline_node(pane.mask_id), pane.polygon.edges_m, pane.color,
                    thickness=4.0, thickness_units="screen", scale=1.0 - PANE_LIFT,
                    visible=opts.show_planes,
                ))
            where = (pane.polygon.vertices_m.mean(axis=0) if not pane.polygon.empty
                     else pane.clicks_m.mean(axis=0) if len(pane.clicks_m) else None)
            if where is not None:
                self._nodes.append(s.add_label(
                    label_node(pane.mask_id), f"pane {pane.mask_id}: {pane.source}",
                    position=np.asarray(where, dtype=np.float64) * (1.0 - PANE_LIFT),
                    visible=opts.show_planes,
                ))
            for k, p in enumerate(pane.clicks_m):
                self._nodes.append(s.add_icosphere(
                    click_node(pane.mask_id, k), radius=r, color=(255, 60, 200), subdivisions=2,
                    position=p.astype(np.float64), cast_shadow=False,
                    receive_shadow=False, visible=opts.show_clicks,
                ))
        # the clouds after the panes (a few bytes arrive first); the camera is the last node
        for layer in sample_scene.clouds:
            group = s.add_frame(f"/{layer.name}", show_axes=False)
            self._groups[layer.name] = group
            self._nodes.append(group)
            h = s.add_point_cloud(
                cloud_node(layer.name), layer.cloud.points_m,
                _colours(layer, opts, sample_scene.uncertainty_m),
                point_size=size, point_shape="square", precision="float32",
                point_shading="flat", visible=bool(opts.layers.get(layer.name, True)),
            )
            self._clouds[layer.name] = h
            self._nodes.append(h)
        intr = sample_scene.intrinsics
        fov = 2.0 * math.atan(intr.height / (2.0 * intr.fy))
        self._nodes.append(s.add_camera_frustum(
            CAMERA_NODE, fov=fov, aspect=intr.width / intr.height,
            scale=0.08 * sample_scene.median_depth_m, image=sample_scene.thumbnail,
            format="jpeg", color=(240, 160, 20), thickness=0.003 * sample_scene.median_depth_m,
            cast_shadow=False, receive_shadow=False, visible=opts.show_camera,
        ))
        self._apply_layout(opts)

    def set_options(self, options: ViewOptions) -> None:
        """Apply changed options to what is shown (only the changed properties are sent)."""
        old, self.options = self.options, options
        sc = self.current
        if sc is None:
            return
        for layer in sc.clouds:
            h = self._clouds[layer.name]
            visible = bool(options.layers.get(layer.name, True))
            if h.visible != visible:
                h.visible = visible
            if (old.color_mode, old.error_max_m) != (options.color_mode, options.error_max_m) and (
                options.color_mode != "rgb" or old.color_mode != "rgb"
            ):
                h.colors = _colours(layer, options, sc.uncertainty_m)
        size = options.point_size_m or default_point_size(sc)
        for h in self._clouds.values():
            if abs(h.point_size - size) > 1e-12:
                h.point_size = size
        for h in self._nodes:
            name = h.name
            if name.startswith("/clicks/"):
                want = options.show_clicks
            elif name.startswith("/panes/") and name.endswith(("/plane", "/outline", "/label")):
                want = options.show_planes
            elif name == CAMERA_NODE:
                want = options.show_camera
            else:
                continue
            if h.visible != want:
                h.visible = want
        if old.layout != options.layout:
            self._apply_layout(options)

    def layout_offsets(self, opts: ViewOptions | None = None) -> dict[str, float]:
        """x offset (meters) of each group under ``opts`` (default: the current options):
        all 0 when overlaid; side by side, raw left of the GT (with the panes and clicks)
        and the prior right of it."""
        o = opts or self.options
        sc = self.current
        if sc is None or o.layout != "side_by_side":
            return dict.fromkeys(self._groups, 0.0)
        gap = 1.15 * sc.extent_x_m
        side = {"raw": -gap, "prior": gap}
        return {name: side.get(name, 0.0) for name in self._groups}

    def view_span(self) -> tuple[float, int]:
        """(x centre in meters, number of clouds side by side) of the visible clouds."""
        offsets = self.layout_offsets()
        shown = [offsets[n] for n in self._clouds if self.options.layers.get(n, True)] or [0.0]
        distinct = sorted(set(shown))
        return (min(distinct) + max(distinct)) / 2.0, len(distinct)

    def _apply_layout(self, opts: ViewOptions) -> None:
        for name, x in self.layout_offsets(opts).items():
            self._groups[name].position = (x, 0.0, 0.0)
