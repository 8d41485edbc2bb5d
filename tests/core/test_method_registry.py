"""The alignment method registry: a toy method registered in-process (this file is all it
takes: no other file changes) shows up in the core's names, requests, bounds and dispatch.
The same toy in the CLI's choices and runs, the OpenAPI schema of a freshly created app,
``GET /api/meta``, the align route and a benchmark job: tests/app/test_method_registry_app.py;
on the compare page in Chromium: tests/e2e/test_toy_method_e2e.py."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import pytest

from glassrecon_core.alignment import (
    METHODS,
    AlignDiagnostics,
    Alignment,
    FitCall,
    MethodSpec,
    affine_fit,
    align,
    get_method,
    method_names,
    option_field,
    register_method,
    unregister_method,
)
from glassrecon_core.alignment.common import Prepared
from glassrecon_core.alignment.request import (
    AlignRequest,
    AlignRequestError,
    align_request,
    describe_methods,
    option_schema,
    request_work,
    requests_for,
)
from glassrecon_core.errors import AlignmentError, GlassReconError

TOY = "toy"


@dataclass(frozen=True)
class ToyOptions:
    """Options with nothing in common with local's or robust's (no rows, cols, iterations,
    sample_size, screen_pixels)."""

    quantile: float = option_field(0.5, minimum=0.0, maximum=1.0,
                                   description="the quantile of depth over prior that is the scale")
    steps: int = option_field(3, minimum=1, maximum=50, description="how many times to say so")


def _solve(prep: Prepared, call: FitCall, _unit: float) -> tuple[float, float, AlignDiagnostics]:
    q = float(call.options.quantile)
    s = float(np.quantile(prep.y / prep.p, q))
    return s, 0.0, AlignDiagnostics(n_valid=int(prep.p.size), score=float(call.options.steps))


def fit_toy(call: FitCall) -> Alignment:
    """scale = a quantile of raw / prior, shift 0."""
    return affine_fit(call, _solve, method=TOY)


def toy_cost(opts: ToyOptions, n_pixels: int | None) -> float:
    return 1e6 * opts.steps  # 1 ms per step: 50 steps is far below the bound


TOY_SPEC = MethodSpec(TOY, fit_toy, options=ToyOptions, cost=toy_cost, label="Toy quantile",
                      description="a toy: scale = a quantile of raw / prior")


@contextmanager
def toy_method() -> Iterator[MethodSpec]:
    """The toy registered for the block (and removed after it)."""
    spec = register_method(TOY_SPEC)
    try:
        yield spec
    finally:
        unregister_method(TOY)


@pytest.fixture
def toy() -> Iterator[MethodSpec]:
    with toy_method() as spec:
        yield spec


def _images(scale: float = 2.5) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    prior = rng.uniform(0.5, 2.0, (24, 32)).astype(np.float32)
    return prior, (scale * prior).astype(np.float32)


# ----------------------------------------------------------------------------- core


def test_the_toy_is_a_method_of_the_core_while_registered(toy: MethodSpec) -> None:
    assert TOY in METHODS and method_names()[-1] == TOY and get_method(TOY) is toy
    prior, raw = _images()
    a = align(prior, raw, TOY, quantile=0.5)  # the dispatch: no chain to extend
    assert a.method == TOY and a.scale == pytest.approx(2.5) and a.shift == 0.0
    assert a.diagnostics.score == 3.0 and 0.99 < a.diagnostics.inlier_fraction <= 1.0
    req = AlignRequest(TOY, seed=1, options={"quantile": 0.25, "steps": 7})
    assert align_request(prior, raw, req, prior_space="depth").scale == pytest.approx(2.5)
    assert AlignRequest.from_query(req.to_query()) == req == AlignRequest.from_dict(req.to_dict())
    assert AlignRequest.from_path(TOY) == AlignRequest(TOY)
    assert request_work(req) == 7e6
    assert requests_for([TOY, "global"], options={TOY: {"steps": 2}})[0].options == {"steps": 2}
    # its own options and bounds: nothing assumes rows / cols / iterations
    for options, field in (({"iterations": 3}, "options.iterations"),
                           ({"quantile": 1.5}, "options.quantile"),
                           ({"quantile": -0.1}, "options.quantile"),
                           ({"steps": 0}, "options.steps"), ({"steps": 51}, "options.steps"),
                           ({"steps": 2.5}, "options.steps")):
        with pytest.raises(AlignRequestError) as info:
            AlignRequest(TOY, options=options)
        assert info.value.field == field, (options, info.value)
    with pytest.raises(AlignmentError, match="unknown option"):
        align(prior, raw, TOY, rows=2)
    schema = option_schema(TOY)
    assert schema["quantile"] == {"default": 0.5, "nullable": False, "type": "number",
                                  "minimum": 0.0, "exclusiveMinimum": False, "maximum": 1.0,
                                  "description": "the quantile of depth over prior that is the scale"}
    assert schema["steps"]["maximum"] == 50 and schema["steps"]["minimum"] == 1
    meta = next(m for m in describe_methods() if m["name"] == TOY)
    assert meta["label"] == "Toy quantile" and not meta["needs_mask"] and not meta["default"]
    assert set(meta["options"]["properties"]) == {"quantile", "steps"}


def test_the_builtin_methods_are_registered_in_their_order() -> None:
    from typing import get_args

    from glassrecon_core.alignment.registry import BuiltinMethod, default_methods, mask_methods

    assert method_names()[:5] == get_args(BuiltinMethod)
    assert default_methods() == ("global", "local", "robust")
    assert default_methods(metric=True) == ("global", "local", "robust", "none")
    assert mask_methods() == {"planes"}
    assert get_method("planes").needs_intrinsics and not get_method("robust").needs_mask
    assert get_method("local").options is not None and get_method("global").options is None
    with pytest.raises(AlignmentError, match="needs a sample's glass mask and camera intrinsics"):
        align(*_images(), "planes")


def test_a_method_is_registered_once_and_gone_when_removed() -> None:
    with toy_method():
        with pytest.raises(GlassReconError, match="registered already"):
            register_method(TOY_SPEC)
    assert TOY not in METHODS and TOY not in method_names()
    with pytest.raises(AlignRequestError) as info:
        AlignRequest(TOY)
    assert info.value.field == "method"
    with pytest.raises(AlignmentError, match="unknown method 'toy'"):
        align(*_images(), TOY)
    with pytest.raises(GlassReconError, match="method name"):
        MethodSpec("no spaces", fit_toy)
