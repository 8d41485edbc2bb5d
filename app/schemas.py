"""Request and response bodies of the REST API (pydantic; they make the OpenAPI schema).

The typed answers of compare, benchmark and navigation are their services' own result
types (:mod:`app.services.compare`, :mod:`app.services.jobs`, :mod:`app.services.nav`).

Request models are strict: no type coercion (``"1"`` is not an integer), no NaN or
infinity, no unknown keys. A violation is a 422 whose ``detail`` names the field.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from glassrecon_core.groundtruth import FIT_WARNING_CODES

__all__ = [
    "INTEGER_FIELDS",
    "USER_NAME_PATTERN",
    "json_integer",
    "AnnotationOut",
    "AnnotationPut",
    "AuditEntryOut",
    "AuditPage",
    "ErrorItemOut",
    "ErrorOut",
    "FitRequest",
    "FitResponse",
    "InstanceFitOut",
    "InstanceIn",
    "InstanceOut",
    "IntrinsicsOut",
    "LoginRequest",
    "EditSessionOut",
    "EditSessionsOut",
    "NextSampleOut",
    "MetaOut",
    "PlaneOut",
    "ReindexOut",
    "ReviewOut",
    "ReviewRequest",
    "ReviewResult",
    "SampleDetail",
    "SampleList",
    "SampleSummary",
    "UserCreate",
    "UserOut",
    "UserPatch",
    "UserWithToken",
]

Role = Literal["annotator", "reviewer", "admin"]
Source = Literal["suggested", "edited", "manual"]
Status = Literal["unlabeled", "in_progress", "labeled", "accepted", "rejected"]


def json_integer(v: Any) -> Any:
    """86146.0 -> 86146 (also inside a list): JSON Schema's ``integer`` is any number
    without a fraction, so a strict model takes those too (86146.5, "86146" and true stay
    refused). A ``mode="before"`` validator of the integer fields of strict bodies."""
    if isinstance(v, float) and v.is_integer() and abs(v) < 2**63:
        return int(v)
    if isinstance(v, list):
        return [json_integer(x) if isinstance(x, float) else x for x in v]
    return v


#: The integer fields of the strict bodies (ids, versions, kept ids).
INTEGER_FIELDS = ("mask_id", "version", "id", "keep")


class _Strict(BaseModel):
    model_config = ConfigDict(strict=True, allow_inf_nan=False, extra="forbid")

    _integers = field_validator(*INTEGER_FIELDS, mode="before", check_fields=False)(
        classmethod(lambda cls, v: json_integer(v)))
#: The user-name rule of :mod:`app.services.users` (its ``_NAME_RE``), for the schema.
USER_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._@-]{0,63}$"


Point = Annotated[list[float], Field(min_length=2, max_length=2, description="[u, v] pixels")]


class InstanceIn(_Strict):
    """Clicked points of one glass instance."""

    mask_id: int | None = Field(
        default=None, ge=0, le=65535,
        description="instance id in the mask (1..K); null or 0: the best hull match",
    )
    points: list[Point] = Field(
        max_length=4096, description="[[u, v], ...] pixels; u = column, v = row"
    )
    source: Source = Field(
        default="manual",
        description="where the points came from: suggested (a suggestion accepted unchanged), "
        "edited (a suggestion then changed) or manual",
    )


class FitRequest(_Strict):
    instances: list[InstanceIn] = Field(max_length=1024)


class AnnotationPut(FitRequest):
    version: int = Field(ge=0, description="the version this edit started from")
    submit: bool = Field(
        default=False, description="true: status labeled (ready for review); false: in_progress"
    )


class ReviewRequest(_Strict):
    # a rejection needs a reason with a non-space character: said in the schema too
    model_config = ConfigDict(json_schema_extra={
        "if": {"properties": {"decision": {"const": "reject"}}, "required": ["decision"]},
        "then": {"required": ["reason"],
                 "properties": {"reason": {"type": "string", "pattern": r"\S"}}}})

    decision: Literal["accept", "reject"]
    reason: str | None = Field(default=None, max_length=200,
                               description="required to reject (not only spaces)")
    comment: str | None = Field(default=None, max_length=4000)
    version: int | None = Field(
        default=None, ge=0, description="the version reviewed (409 if it changed meanwhile)"
    )


class LoginRequest(_Strict):
    token: str = Field(min_length=1, max_length=256)


class UserCreate(_Strict):
    name: str = Field(min_length=1, max_length=64, pattern=USER_NAME_PATTERN,
                      description="1-64 letters, digits, '.', '_', '-', '@' (a letter or digit first)")
    role: Role


class UserPatch(_Strict):
    role: Role | None = None
    active: bool | None = None


# ---------------------------------------------------------------------- responses


class ErrorItemOut(BaseModel):
    """One of several invalid values of a request (422)."""

    field: str = Field(description="where: ``instances[0].points[2]``, ``body``, a parameter")
    message: str
    type: str | None = Field(default=None, description="pydantic's error type")


class ErrorOut(BaseModel):
    """The body of every error answer (4xx, 5xx): ``detail`` always, the rest when they apply;
    more keys may follow (e.g. ``name`` of a user that exists)."""

    model_config = ConfigDict(extra="allow")

    detail: str = Field(description="one readable sentence (the pages show it as is)")
    field: str | None = Field(default=None, description="the offending value (422, 413)")
    errors: list[ErrorItemOut] | None = Field(default=None, description="every invalid value (422)")
    current_version: int | None = Field(default=None, description="the sample's version now (409)")
    status: Status | None = Field(default=None, description="the sample's status now (409)")
    role: Role | None = Field(default=None, description="your role (403)")
    required: list[Role] | None = Field(default=None, description="the roles that may (403)")


class UserOut(BaseModel):
    id: int
    name: str
    role: Role
    active: bool


class UserWithToken(UserOut):
    token: str = Field(description="shown once; only its hash is stored")


class PlaneOut(BaseModel):
    normal: list[float] = Field(description="unit normal (3,), camera frame")
    offset: float = Field(description="meters; n . P + offset = 0")


class FitWarningOut(BaseModel):
    code: str = Field(description=", ".join(FIT_WARNING_CODES))
    message: str
    point_index: int | None = None
    value_m: float | None = Field(default=None, description="the plane verdict's measured "
                                  "distance, meters (point_off_plane, not_planar, border_jump)")
    limit_m: float | None = Field(default=None, description="the largest distance the sensor's "
                                  "noise explains there, meters")


class InstanceFitOut(BaseModel):
    index: int
    mask_id: int | None = Field(description="the instance the plane applies to")
    matched_id: int | None = Field(description="best intersection-over-hull instance")
    hull_ratio: float | None
    points: list[list[float]]
    point_depths_m: list[float | None] | None = None
    plane: PlaneOut | None
    residuals_mm: list[float | None] | None = Field(description="per point; null = not used")
    rms_mm: float | None
    border_jump_mm: float | None = Field(
        description="median |plane - sensor| just outside the pane"
    )
    residual_limits_mm: list[float | None] | None = Field(
        default=None, description="per point: the largest |residual| the sensor's noise "
        "explains at its depth (3 sigma(z) + 3 mm; docs/design.md), mm; null = not used")
    warnings: list[FitWarningOut]
    ok: bool = Field(description="the verdict: a plane for a known instance and no warning")
    source: Source | None = Field(default=None, description="saved instances: suggested, "
                                  "edited or manual")


class FitResponse(BaseModel):
    stem: str
    instances: list[InstanceFitOut]


class AnnotationOut(BaseModel):
    stem: str
    version: int
    status: Status
    updated_at: str | None
    updated_by: str | None
    instances: list[InstanceFitOut]


class ReviewOut(BaseModel):
    id: int
    version: int
    decision: Literal["accept", "reject"]
    reason: str | None
    comment: str | None
    reviewer: str | None
    created_at: str


class ReviewResult(BaseModel):
    stem: str
    status: Status
    version: int
    review: ReviewOut


class SampleSummary(BaseModel):
    stem: str
    status: Status
    version: int
    width: int | None
    height: int | None
    instance_count: int | None
    updated_at: str | None
    updated_by: str | None
    last_review: ReviewOut | None


class SampleList(BaseModel):
    total: int
    offset: int
    limit: int
    counts: dict[str, int] = Field(description="samples per status (whole dataset)")
    items: list[SampleSummary]


class InstanceOut(BaseModel):
    mask_id: int
    pixel_count: int
    bbox: list[int] = Field(description="[x0, y0, x1, y1] pixels, x1/y1 exclusive")


class IntrinsicsOut(BaseModel):
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int


class SampleDetail(SampleSummary):
    intrinsics: IntrinsicsOut
    depth_scale: float
    instances: list[InstanceOut]
    has_gt: bool
    has_completed: bool
    priors: list[str]
    urls: dict[str, str]


class AuditEntryOut(BaseModel):
    id: int
    at: str
    user: str | None
    action: str
    target: str | None
    before: Any
    after: Any


class AuditPage(BaseModel):
    total: int
    offset: int
    limit: int
    items: list[AuditEntryOut]


class ReindexOut(BaseModel):
    added: int = Field(description="samples new to the index")


class MethodOut(BaseModel):
    """A registered alignment method (:func:`glassrecon_core.alignment.request.describe_methods`)."""

    name: str
    label: str = Field(description="its name in pickers and tables")
    description: str
    needs_mask: bool = Field(description="always uses the glass mask (marked †)")
    needs_intrinsics: bool = Field(description="needs the sample's camera intrinsics")
    default: bool = Field(description="in the default method set (compare page, eval, benchmark)")
    metric_only: bool = Field(description="only for a prior marked metric (none)")
    fits: bool = Field(default=True, description="false: it fits nothing (none), the glass "
                       "mask takes no part")
    mask_statements: dict[str, str] = Field(description="how it states its glass mask use: "
                                            "blind, used, ignored")
    options: dict[str, Any] = Field(description="its options as a JSON Schema object (defaults, "
                                    "bounds, descriptions)")


class MetaOut(BaseModel):
    dataset: str
    statuses: list[str]
    roles: list[str]
    depth_kinds: list[str]
    priors: list[str]
    reject_reasons: list[str]
    limits: dict[str, int]
    review_thresholds: dict[str, float]
    version: str
    segmentation: bool = False
    methods: list[MethodOut] = Field(default_factory=list, description="the registered alignment "
                                     "methods, in order")
    default_method: str = Field(default="", description="the method of a request that names none")
    mask_note: str = Field(default="", description="the note under a table with a method marked †")
    mask_statements: dict[str, str] = Field(default_factory=dict, description="how the glass "
                                            "mask took part, for no particular method: blind, "
                                            "used, ignored")
    option_prefix: str = Field(default="opt.", description="query prefix of an option")


class NextSampleOut(BaseModel):
    after: str = Field(description="the sample the search started after")
    stem: str | None = Field(description="the next sample that still needs this user's work "
                             "(stem order, wrapping round); null: none is left")
    status: Status | None
    remaining: int = Field(description="samples that still need this user's work, besides `after`")


class EditSessionOut(BaseModel):
    user: str | None
    started_at: str
    ended_at: str
    saves: int = Field(description="saves (autosaves, explicit saves and mask saves) in the session")
    from_version: int
    to_version: int
    submitted: bool = Field(description="the session ended with a submit for review")


class EditSessionsOut(BaseModel):
    stem: str
    saves: int = Field(description="every save of the sample: each one is a version")
    submits: int
    gap_s: int = Field(description="a pause longer than this (or another user, a submit or a "
                       "review) starts a new session")
    sessions: list[EditSessionOut] = Field(description="newest first")
