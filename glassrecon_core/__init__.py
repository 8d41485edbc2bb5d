"""GlassRecon core library: pure functions on numpy arrays.

Modules: camera, planes, rays, matching, annotation, groundtruth, align, priors, metrics,
dataset, synthetic, export. Never imports fastapi, viser, sqlalchemy or ``app``.
"""

__version__ = "0.1.0"
