"""``GET /api/meta``: what the pages need to know about this server and dataset."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from app.auth import CurrentUser
from app.deps import ServicesDep
from app.models import ROLES, STATUSES
from app.schemas import MetaOut
from app.services.images import DEPTH_KINDS
from app.services.reviews import REJECT_REASONS
from glassrecon_core import __version__
from glassrecon_core import tolerances as tol
from glassrecon_core.alignment import MASK_NOTE
from glassrecon_core.alignment.registry import DEFAULT_METHOD
from glassrecon_core.alignment.request import MAX_WORK, OPTION_PREFIX, describe_methods, mask_statement
from glassrecon_core.io import dataset

__all__ = ["router"]

router = APIRouter(prefix="/api", tags=["meta"])


@router.get("/meta", response_model=MetaOut)
def meta(services: ServicesDep, _user: CurrentUser) -> dict[str, Any]:
    st = services.settings
    priors = dataset.list_priors(st.dataset)
    return {
        "dataset": st.dataset.name,
        "statuses": list(STATUSES),
        "roles": list(ROLES),
        "depth_kinds": [*DEPTH_KINDS, *(f"prior-{p}" for p in priors)],
        "priors": priors,
        "reject_reasons": list(REJECT_REASONS),
        "limits": {"max_body_bytes": st.max_body_bytes,
                   "max_points_per_instance": st.max_points_per_instance,
                   "max_instances": st.max_instances,
                   "max_points_total": st.max_points_total,
                   # work units of one alignment request (align, values, benchmark per sample)
                   "max_align_work": MAX_WORK},
        "review_thresholds": {"rms_mm": tol.REVIEW_RMS_MM,
                              "border_jump_mm": tol.REVIEW_BORDER_JUMP_MM,
                              "hull_ratio_min": tol.REVIEW_HULL_RATIO_MIN},
        "version": __version__,
        "segmentation": st.segmentation_enabled,  # POST /api/samples/{stem}/segment works
        # the registered alignment methods: the pages' pickers, labels and mask statements
        "methods": describe_methods(),
        "default_method": DEFAULT_METHOD,  # what a request without a method gets
        "mask_note": MASK_NOTE,
        "mask_statements": {"blind": mask_statement(False), "used": mask_statement(True),
                            "ignored": mask_statement(True, False)},
        "option_prefix": OPTION_PREFIX,
    }
