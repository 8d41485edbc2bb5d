"""Numerical tolerances and thresholds, in one place (design convention 6).

Units are in each name or comment. Change a value here, never inline.
"""

from __future__ import annotations

__all__ = [
    "BORDER_RING_PX",
    "COLLINEAR_RATIO",
    "DEPTH_VALID_MAX_M",
    "DEPTH_VALID_MIN_M",
    "DET_EPS",
    "DISPARITY_EPS",
    "EASY_HARD_ABSREL",
    "GT_VALID_MIN_M",
    "MATCH_MIN_RATIO",
    "MIN_PLANE_POINTS",
    "PARALLEL_EPS",
    "POINT_DEPTH_WINDOW_PX",
    "REVIEW_BORDER_JUMP_MM",
    "REVIEW_HULL_RATIO_MIN",
    "REVIEW_RMS_MM",
    "ALIGN_DIAG_INLIER_REL",
    "ALIGN_SCORE_REL_EPS",
    "PRIOR_CONSTANT_REL",
    "ALIGN_IRLS_FLOOR",
]

#: Sensor depth counts as valid in the open interval (min, max), meters (authors' release).
DEPTH_VALID_MIN_M = 0.01
DEPTH_VALID_MAX_M = 100.0
#: Ground truth counts as valid above this, meters (metrics).
GT_VALID_MIN_M = 1e-6
#: 2x2 least squares draws with |det| below this are skipped (authors' release).
DET_EPS = 1e-8
#: Easy / hard split: AbsRel(raw vs GT) <= this is easy.
EASY_HARD_ABSREL = 0.03
#: A plane needs at least this many points.
MIN_PLANE_POINTS = 3
#: Points are (nearly) collinear when sigma_2 / sigma_1 of the centred points is below this:
#: e.g. clicks along one 1 m frame edge that stray by less than 2 cm from the line. Such a set
#: fixes the plane's tilt about that line only through sensor noise.
COLLINEAR_RATIO = 0.02
#: |n . ray| / |ray| below this counts as a ray parallel to the plane.
PARALLEL_EPS = 1e-9
#: Disparity at or below this inverts to 0 (invalid), 1/m.
DISPARITY_EPS = 1e-6
#: Below this intersection-over-hull ratio a pane is not matched.
MATCH_MIN_RATIO = 0.05
#: Half-size of the window (pixels) whose valid sensor depths give a clicked point's depth.
POINT_DEPTH_WINDOW_PX = 2
#: Width (pixels) of the ring just outside a mask where the border depth jump is measured.
BORDER_RING_PX = 3
#: Alignment: a prior whose standard deviation over the valid pixels is below this times
#: its largest |value| counts as constant (scale and shift undetermined).
PRIOR_CONSTANT_REL = 1e-9
#: Alignment (local): relative rounding margin when bounding exact L1 scores; candidates
#: within it of the best are rescored with the reference arithmetic.
ALIGN_SCORE_REL_EPS = 1e-8
#: Alignment diagnostics: |relative residual| at or below this counts as an inlier.
ALIGN_DIAG_INLIER_REL = 0.05
#: Alignment (robust): |relative residual| floor of the L1 reweighting (1 / max(|e|, floor)).
ALIGN_IRLS_FLOOR = 1e-3

# ---- navigation (sequence.py, mapping.py, planning.py)
__all__ += ["KEEP_RAW_BEHIND_REL", "POSE_ORTHONORMAL_TOL", "PLAN_CLEARANCE_EPS_M"]
#: Poses: largest |R^T R - I| entry (and |bottom row - [0 0 0 1]|) accepted before the
#: rotation is re-orthonormalised; text files with 6-7 digits stay well inside it.
POSE_ORTHONORMAL_TOL = 1e-3
#: Corrected depth with keep_raw: the sensor depth is kept unless it lies behind the
#: aligned prior by more than this fraction (glass reads too far, real surfaces do not).
KEEP_RAW_BEHIND_REL = 0.15
#: Planning: a cell is blocked when its centre is closer than radius + this to an obstacle
#: cell's boundary, meters (guards the rounding of the distance transform).
PLAN_CLEARANCE_EPS_M = 1e-6

#: Review flags: a pane is suspicious when its plane RMS exceeds this (mm) ...
REVIEW_RMS_MM = 10.0
#: ... or its border depth jump exceeds this (mm) ...
REVIEW_BORDER_JUMP_MM = 30.0
#: ... or its clicks' intersection-over-hull with the pane is below this.
REVIEW_HULL_RATIO_MIN = 0.5

# ---- suggestions (suggest.py) and the planes method (planes_method.py)
__all__ += [
    "SUGGEST_RING_PX_640",
    "SUGGEST_MIN_RING_POINTS",
    "SUGGEST_INLIER_ABS_M",
    "SUGGEST_INLIER_QUAD",
    "SUGGEST_POINTS_AGREE_ABSREL",
    "SUGGEST_CONFIDENT",
]
#: Width (pixels) of the ring outside a glass mask whose sensor depth suggests the pane's
#: plane, at 640x480; scaled with the image's diagonal (25 px at 1280x1024), at least 3.
SUGGEST_RING_PX_640 = 12
#: Fewer valid ring pixels than this (or fewer plane inliers) give no plane / no confidence.
SUGGEST_MIN_RING_POINTS = 30
#: A ring point is on the suggested plane when its point-to-plane distance is at most
#: SUGGEST_INLIER_ABS_M + SUGGEST_INLIER_QUAD * z^2 (meters; z its depth in meters):
#: 6.5 mm at 1 m, 14 mm at 2 m, 44 mm at 4 m: about 3 sigma of a Kinect-like sensor
#: (whose noise grows with z^2) plus a frame's relief.
SUGGEST_INLIER_ABS_M = 0.004
SUGGEST_INLIER_QUAD = 0.0025
#: The suggested points are trusted when the GT they produce (ground-truth pipeline: 5x5
#: window medians, SVD plane) differs from the ring plane by at most this AbsRel on the pane.
SUGGEST_POINTS_AGREE_ABSREL = 0.003
#: A suggestion with at least this confidence is "confident": the annotate page offers it
#: for one-key acceptance without a warning, and the ``planes`` method uses its plane.
SUGGEST_CONFIDENT = 0.8

# ---- alignment range guard (align.py: range_ratio, robust)
__all__ += ["ALIGN_RANGE_QUANTILE", "ALIGN_RANGE_LEVEL_REL", "ALIGN_RANGE_MIN_RATIO",
            "ALIGN_RANGE_SUSPECT_RATIO"]
#: Alignment: the robust range of a quantity over the valid pixels is its (1 - q) quantile
#: minus its q quantile, q = this (1 %: a minority surface of a few % still counts).
ALIGN_RANGE_QUANTILE = 0.01
#: Alignment: the sensor's robust range counts as at least this fraction of its level
#: (the larger |value| of its two order statistics): a flat, noise-free wall still has a
#: positive range, so the scale floor stays positive.
ALIGN_RANGE_LEVEL_REL = 1e-3
#: Alignment (robust): a scale whose aligned prior spans less than this fraction of the
#: sensor's robust range (in the fitting space) is range-collapsing and never returned.
ALIGN_RANGE_MIN_RATIO = 1e-4
#: Alignment (robust): a winner below this range ratio must beat global least squares on the
#: flat-band one-sided cost to be kept (default of RobustOptions.collapse_ratio).
ALIGN_RANGE_SUSPECT_RATIO = 0.1
#: Annotation: points within this distance (pixels, per coordinate) of the suggestion's are
#: the suggestion unchanged (source ``suggested``; see annotation.verified_source).
SOURCE_SAME_POINTS_PX = 1e-6

# ---- phone LiDAR import (io/importers/lidar.py)
__all__ += ["LIDAR_EDGE_REL"]
#: Phone import: a colour pixel whose 2x2 LiDAR neighbours differ by more than this fraction
#: of the nearest one's depth gets no reading (a depth edge: never an average across it).
LIDAR_EDGE_REL = 0.05

# ---- suggestion confidence, calibrated (issue 22; tuned on bench_suggest --seed-offset 50000)
__all__ += ["SUGGEST_COVERAGE_LO", "SUGGEST_COVERAGE_HI"]
#: Suggestions: the confidence's coverage factor ramps from 0 to 1 between these shares of
#: the pane's outline IN VIEW (sides on the image border left out) that have coplanar frame
#: next to them; a frame seen on fewer than 2 sides gives 0 (its tilt is unknown).
SUGGEST_COVERAGE_LO = 0.3
SUGGEST_COVERAGE_HI = 0.6


# ---- the plane verdict (groundtruth.fit_instance; the sensor model is sensor_noise.sigma_m)
__all__ += ["FIT_POINT_SIGMAS", "FIT_RELIEF_M", "FIT_RMS_SIGMAS", "FIT_RING_BEHIND_MAX",
            "FIT_CONSENSUS_MAX_TRIPLES", "FIT_OFF_PLANE_MARGIN"]
#: A clicked point is off its plane when farther from it than FIT_POINT_SIGMAS * sigma(z)
#: + FIT_RELIEF_M (meters; sigma: sensor_noise.sigma_m at the point's depth). The clicks'
#: depths are 5x5 window medians, so a point on the frame stays well inside 1 sigma
#: (the generator's own clicks: at most 0.7 sigma); a floor or cabinet point is far out.
FIT_POINT_SIGMAS = 3.0
#: A frame's relief and the click window's spread, meters (added to the limits above).
FIT_RELIEF_M = 0.003
#: The points' RMS may be at most FIT_RMS_SIGMAS * sigma(z_median) + FIT_RELIEF_M.
FIT_RMS_SIGMAS = 2.0
#: Border check: at most this share of the valid ring pixels just outside the pane may see a
#: surface *behind* the plane (beyond the point limit): next to a pane there is its frame or
#: an occluder in front of it, never a surface behind it.
FIT_RING_BEHIND_MAX = 0.25
#: The consensus search that names the points off the plane tries every triple of points up
#: to this many triples, else this many drawn with a fixed seed.
FIT_CONSENSUS_MAX_TRIPLES = 4096
#: A point is named off the plane of the other points when farther from it than this times
#: its FIT_POINT_SIGMAS limit (that plane is itself fitted from a few noisy points: a frame
#: point of a 160x120 image can lie 1.25x its limit off the plane of the others).
FIT_OFF_PLANE_MARGIN = 1.5

# ---- uncertainty in the map (issue 24; nav/mapping.py, the consumer of uncertainty/<stem>.npy)
__all__ += ["MAP_SIGMA_RADIUS_M", "MAP_SIGMA_SAFETY"]
#: A depth sample is evidence for the map (fused into the TSDF, and able to make a grid cell
#: occupied or free) only when its one-sigma uncertainty is at most
#: max(grid resolution, MAP_SIGMA_RADIUS_M) / MAP_SIGMA_SAFETY meters (0.1 m at the defaults).
#: Why: the planner inflates every obstacle by the robot radius, so a surface misplaced by less
#: than the radius still keeps the robot off it; a sample whose 2-sigma (95 %) error fits in that
#: margin is safe to map, one whose error does not could put the surface (or the free space in
#: front of it) a robot's width away. Below one cell the grid cannot tell, so the cut never goes
#: under resolution / MAP_SIGMA_SAFETY.
MAP_SIGMA_SAFETY = 2.0
#: The robot radius the cut assumes when the map is made, meters (plan's default --radius).
MAP_SIGMA_RADIUS_M = 0.2

# ---- temporal correction and per-pixel uncertainty (nav/temporal.py, nav/uncertainty.py)
__all__ += ["TEMPORAL_WINDOW", "TEMPORAL_GRID_PX", "TEMPORAL_STRIDE_PX", "TEMPORAL_MIN_SOURCES",
            "TEMPORAL_AGREE_REL", "TEMPORAL_SEE_THROUGH_REL", "TEMPORAL_EDGE_REL",
            "TEMPORAL_MIN_REGION_CELLS",
            "TEMPORAL_PLANE_RMS_REL", "TEMPORAL_PLANE_DRAWS", "TEMPORAL_MAX_PLANES",
            "TEMPORAL_PLANE_SAME_M", "TEMPORAL_REFIT_FRACTION", "TEMPORAL_SCALE_REL",
            "TEMPORAL_JUMP_FACTOR", "TEMPORAL_JUMP_MIN_M", "TEMPORAL_JUMP_MIN_DEG",
            "TEMPORAL_JUMP_RESET", "TEMPORAL_MAX_DEPTH_M",
            "UNC_INLIER_REL", "UNC_MIN_REL", "UNC_WINDOW_PX", "UNC_NO_SENSOR_REL", "UNC_GLASS_REL"]
#: Frames kept in the fused store (the earlier frames a frame is checked against).
TEMPORAL_WINDOW = 8
#: The fused scene is reprojected into a frame on cells of this many pixels a side.
TEMPORAL_GRID_PX = 4
#: Every this-many-th pixel (each way) of a stored frame goes into the fused store.
TEMPORAL_STRIDE_PX = 3
#: A cell of the reprojected scene is confident when at least this many stored frames see
#: it and agree (within TEMPORAL_AGREE_REL of their median).
TEMPORAL_MIN_SOURCES = 2
#: Relative depth difference under which two depths agree: twice the ~4 % a robust fit of a
#: typical prior leaves on clean surfaces (docs/navigation.md), well above the sensor noise.
TEMPORAL_AGREE_REL = 0.08
#: A region grows into cells no stored frame saw only where the frame reads this much
#: (relative) behind the region's plane: a prior that sees through a pane reads the room
#: behind it, not a surface a few centimetres off the plane (an extrapolated plane tilts).
TEMPORAL_SEE_THROUGH_REL = 0.25
#: Stored frames drop pixels on depth discontinuities (an 8-neighbour this much nearer or
#: farther, relative): a prior's blurred edges float in mid-air.
TEMPORAL_EDGE_REL = 0.1
#: A disagreeing region (see-through cells) smaller than this many cells is left alone.
TEMPORAL_MIN_REGION_CELLS = 6
#: A region's fused points are taken as one plane (ray-plane depth) when at least half of
#: them lie within this times their median depth of it; else the fused depth itself is used.
TEMPORAL_PLANE_RMS_REL = 0.02
#: Triples drawn (fixed seed) to find the plane of a disagreeing region's fused points.
TEMPORAL_PLANE_DRAWS = 64
#: Planes found by the fusion are kept in world coordinates, at most this many; two are the
#: same pane when their normals are within 5 degrees and their offsets within this (meters).
TEMPORAL_MAX_PLANES = 32
TEMPORAL_PLANE_SAME_M = 0.05
#: A frame is re-fitted (its sensor depth restricted to the pixels that agree with the
#: fused scene) when more than this share of its confident cells disagree (cells it sees
#: TEMPORAL_SEE_THROUGH_REL behind the scene left out: those are replaced, not re-fitted):
#: a quarter is a frame-wide fit problem; less is the prior's local error (edges, bumps),
#: which a re-fit does not mend (on development walks, seeds 1 and 2, re-fits triggered at
#: 10 % were kept in 2 of 11 frames).
TEMPORAL_REFIT_FRACTION = 0.25
#: ... or when the median ratio fused / corrected over agreeing-or-not confident cells is
#: off 1 by more than this (its whole scale is wrong).
TEMPORAL_SCALE_REL = 0.05
#: A step between posed frames is a jump when its translation exceeds TEMPORAL_JUMP_FACTOR
#: times the median step so far (and TEMPORAL_JUMP_MIN_M), or its rotation TEMPORAL_JUMP_FACTOR
#: times the median turn so far (and TEMPORAL_JUMP_MIN_DEG): derived from the walk's own
#: motion, per frame gap.
TEMPORAL_JUMP_FACTOR = 5.0
TEMPORAL_JUMP_MIN_M = 0.25
TEMPORAL_JUMP_MIN_DEG = 15.0
#: After this many frames in a row corrected alone for a jump, the store is restarted from
#: the next frame (the trajectory was re-localised, not one bad pose).
TEMPORAL_JUMP_RESET = 3
#: Depth beyond this (meters) does not go into the fused store.
TEMPORAL_MAX_DEPTH_M = 10.0
#: Uncertainty: the alignment's residual sigma is taken over pixels whose relative residual
#: is within this (the alignment's own inlier threshold).
UNC_INLIER_REL = 0.05
#: ... and never below this relative sigma (the prior's own error on clean surfaces).
UNC_MIN_REL = 0.01
#: Window (pixels a side) of the local disagreement between the aligned prior and the sensor.
UNC_WINDOW_PX = 9
#: Relative sigma of depth that no sensor reading in the window checks (the prior alone).
UNC_NO_SENSOR_REL = 0.05
#: Relative sigma added on pixels of a known glass mask.
UNC_GLASS_REL = 0.03
