"""GlassRecon core: glass-aware depth for RGB-D sensors, as a library.

A relative monocular depth prior is aligned (scale and shift) to the metric sensor depth,
whose glass pixels are missing or see-through; ground truth for glass comes from planes
fitted to clicked frame points. The three-line use::

    import glassrecon_core as gr
    sample = gr.load_sample("data", "synth_0000")
    fit = gr.align(gr.read_prior("data", "synthetic-depth", sample.stem), sample.depth_m, "robust")
    print(gr.depth_metrics(fit.depth, sample.gt_depth_m))

The names below are the public face; everything else lives in one module per concept:

- geometry, flat: :mod:`.camera` (intrinsics, rays, back-projection), :mod:`.planes`,
  :mod:`.rays` (ray-plane depth), :mod:`.matching` (instances, hull matching),
  :mod:`.annotation`, :mod:`.groundtruth` (planes from clicks, GT), :mod:`.pointcloud`,
  :mod:`.conventions` (depth space, validity rules), :mod:`.errors`, :mod:`.tolerances`;
- :mod:`.alignment`: the alignment methods (:func:`align`), registered (:class:`MethodSpec`,
  :func:`register_method`: a new method is one module and one registration), and the one
  request every consumer makes;
- :mod:`.evaluation`: metrics, error and colour maps, the paper's Table I;
- :mod:`.io`: the dataset layout on disk (atomic writes), PLY, importers of recordings;
- :mod:`.priors`: depth-prior presets, the ONNX runner (ONNX Runtime) and its cache;
- :mod:`.masks`: glass masks drawn by hand, proposed by SAM, exchanged as COCO;
- :mod:`.suggest`: suggested frame points and planes per pane (the ``planes`` method that
  uses them is :mod:`.alignment.planes`);
- :mod:`.synthetic`: procedural RGB-D scenes with glass (ray casting, sensor, priors);
- :mod:`.nav`: sequences with poses, depth correction, fused maps (Open3D), planning.

Arrays are numpy (depth in meters, (H, W) float32, 0 = no depth); the library also runs
ONNX Runtime and Open3D (imported where used) and reads and writes files, atomically.
It never imports fastapi, viser, sqlalchemy, starlette, alembic or ``app``.
"""

__version__ = "0.1.0"

from .alignment import (
    METHODS,
    AlignDiagnostics,
    Alignment,
    AlignRequest,
    FitCall,
    LocalOptions,
    Method,
    MethodSpec,
    RobustOptions,
    affine_fit,
    align,
    align_request,
    apply_alignment,
    get_method,
    method_names,
    register_method,
    valid_pixels,
)
from .annotation import Annotation, InstanceAnnotation, load_annotation
from .camera import Intrinsics, backproject, load_intrinsics, pixel_rays
from .conventions import Space
from .errors import (
    AlignmentError,
    DatasetError,
    DegenerateGeometryError,
    GlassReconError,
    IntrinsicsError,
    MaskError,
    MatchError,
    PriorError,
    SegmentationError,
)
from .evaluation import (
    DepthMetrics,
    EvalSummary,
    SampleResult,
    depth_metrics,
    evaluate_arrays,
    evaluate_sample,
    format_table,
    relative_error,
    summarize,
)
from .groundtruth import GroundTruth, InstanceFit, build_ground_truth, fit_instance, write_ground_truth
from .io import (
    PriorInfo,
    Sample,
    list_priors,
    list_stems,
    load_sample,
    read_prior,
    read_prior_info,
    write_prior,
    write_sample,
)
from .planes import Plane, PlaneFit, fit_plane
from .priors import DepthPrior, OnnxDepthPrior, PriorCache, PriorMap
from .rays import ray_plane_depth

__all__ = [
    "METHODS",
    "AlignDiagnostics",
    "AlignRequest",
    "Alignment",
    "AlignmentError",
    "Annotation",
    "DatasetError",
    "DegenerateGeometryError",
    "DepthMetrics",
    "DepthPrior",
    "EvalSummary",
    "FitCall",
    "GlassReconError",
    "GroundTruth",
    "InstanceAnnotation",
    "InstanceFit",
    "Intrinsics",
    "IntrinsicsError",
    "LocalOptions",
    "MaskError",
    "MatchError",
    "Method",
    "MethodSpec",
    "OnnxDepthPrior",
    "Plane",
    "PlaneFit",
    "PriorCache",
    "PriorError",
    "PriorInfo",
    "PriorMap",
    "RobustOptions",
    "Sample",
    "SampleResult",
    "SegmentationError",
    "Space",
    "__version__",
    "affine_fit",
    "align",
    "align_request",
    "apply_alignment",
    "backproject",
    "build_ground_truth",
    "depth_metrics",
    "evaluate_arrays",
    "evaluate_sample",
    "fit_instance",
    "fit_plane",
    "format_table",
    "get_method",
    "list_priors",
    "list_stems",
    "load_annotation",
    "load_intrinsics",
    "load_sample",
    "method_names",
    "pixel_rays",
    "ray_plane_depth",
    "read_prior",
    "read_prior_info",
    "register_method",
    "relative_error",
    "summarize",
    "valid_pixels",
    "write_ground_truth",
    "write_prior",
    "write_sample",
]
