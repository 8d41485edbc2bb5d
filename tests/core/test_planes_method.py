"""The ``planes`` method (glassrecon_core.alignment.planes) and its wiring: evaluate's
dispatch, the glass-mask mark in tables, and SceneConfig.prior_see_through."""

from __future__ import annotations

import numpy as np
import pytest

from glassrecon_core.alignment import MASK_NOTE, METHODS, align, method_label, uses_glass_mask
from glassrecon_core.alignment.planes import align_planes, apply_planes
from glassrecon_core.alignment.request import (
    AlignRequest,
    AlignRequestError,
    align_request,
    mask_statement,
    option_names,
)
from glassrecon_core.errors import AlignmentError, GlassReconError
from glassrecon_core.evaluation.metrics import depth_metrics
from glassrecon_core.evaluation.pipeline import evaluate_arrays
from glassrecon_core.evaluation.table import format_table, parse_methods, summarize
from glassrecon_core.suggest import suggest_sample
from glassrecon_core.synthetic import SceneConfig, generate_sample


@pytest.fixture(scope="module")
def see_through() -> object:
    """A sample whose depth prior sees through a pane (320x240)."""
    return generate_sample(3, config=SceneConfig(width=320, height=240, prior_see_through=True,
                                                 n_panes=2, coverage="medium"))


def test_prior_see_through_option_makes_the_prior_wrong_on_glass(see_through: object) -> None:
    s = see_through
    plain = generate_sample(3, config=SceneConfig(width=320, height=240, n_panes=2,
                                                  coverage="medium"))
    np.testing.assert_array_equal(plain.sample.depth_m, s.sample.depth_m)  # same scene
    assert not np.array_equal(plain.prior_depth, s.prior_depth)
    with pytest.raises(GlassReconError, match="prior_see_through"):
        SceneConfig(prior_see_through=1)  # type: ignore[arg-type]


def test_planes_rescues_glass_and_leaves_the_rest_as_robust(see_through: object) -> None:
    s = see_through
    smp = s.sample
    res = align_planes(s.prior_depth, smp.depth_m, smp.mask, smp.intrinsics, seed=0)
    rob = align(s.prior_depth, smp.depth_m, "robust", seed=0)
    a = res.alignment
    assert a.method == "planes" and (a.scale, a.shift) == (rob.scale, rob.shift)
    assert res.used, "some pane must be confident"
    used = np.isin(smp.mask, res.used)
    np.testing.assert_array_equal(a.depth[~used], rob.depth[~used])
    glass = smp.mask > 0
    gt = smp.gt_depth_m
    e_planes = depth_metrics(a.depth, gt, region=glass).absrel
    e_robust = depth_metrics(rob.depth, gt, region=glass).absrel
    assert e_planes < 0.5 * e_robust
    assert depth_metrics(a.depth, gt, region=used).absrel < 0.01


def test_apply_planes_skips_unconfident_suggestions(see_through: object) -> None:
    smp = see_through.sample  # type: ignore[attr-defined]
    sug = suggest_sample(smp.depth_m, smp.mask, smp.intrinsics)
    base = np.full(smp.depth_m.shape, 7.0, np.float32)
    out, used = apply_planes(base, smp.mask, smp.intrinsics, sug, min_confidence=1.01)
    assert used == () and np.array_equal(out, base)
    out, used = apply_planes(base, smp.mask, smp.intrinsics, sug, min_confidence=0.0)
    assert set(used) == {x.mask_id for x in sug.instances if x.plane is not None}
    assert np.all(out[np.isin(smp.mask, used)] != 7.0) and np.all(out[smp.mask == 0] == 7.0)


def test_planes_needs_the_mask_and_intrinsics(see_through: object) -> None:
    s = see_through
    smp = s.sample  # type: ignore[attr-defined]
    with pytest.raises(AlignmentError, match="glass mask and the camera intrinsics"):
        align_planes(s.prior_depth, smp.depth_m, None, smp.intrinsics)  # type: ignore[attr-defined]
    with pytest.raises(AlignmentError, match="glass mask and the camera intrinsics"):
        align_planes(s.prior_depth, smp.depth_m, smp.mask, None)  # type: ignore[attr-defined]
    with pytest.raises(AlignmentError, match="planes"):
        align(s.prior_depth, smp.depth_m, "planes")  # type: ignore[attr-defined]


def test_evaluate_dispatches_planes_and_tables_mark_it(see_through: object) -> None:
    s = see_through
    smp = s.sample  # type: ignore[attr-defined]
    assert "planes" in METHODS and parse_methods("robust,planes") == ("robust", "planes")
    r = evaluate_arrays(s.prior_depth, smp.depth_m, smp.gt_depth_m, smp.mask,  # type: ignore[attr-defined]
                        methods=("robust", "planes"), space="depth", intrinsics=smp.intrinsics)
    assert r.methods["planes"].glass.absrel < r.methods["robust"].glass.absrel
    with pytest.raises(AlignmentError, match="planes"):
        evaluate_arrays(s.prior_depth, smp.depth_m, smp.gt_depth_m, smp.mask,  # type: ignore[attr-defined]
                        methods=("planes",), space="depth")
    table = format_table(summarize([r], ["robust", "planes"]))
    assert "| planes † |" in table and "| robust |" in table and f"\n\n{MASK_NOTE}\n" in table
    assert "†" not in format_table(summarize([r], ["robust"]))
    assert uses_glass_mask("planes") and not uses_glass_mask("robust")
    assert method_label("planes") == "planes †" and method_label("local") == "local"


def test_planes_is_a_method_of_the_align_request(see_through: object) -> None:
    s = see_through
    smp = s.sample  # type: ignore[attr-defined]
    # options: robust's (use_mask aside: the request's own field) plus min_confidence
    assert set(option_names("planes")) == set(option_names("robust")) | {"min_confidence"}
    req = AlignRequest("planes", seed=2, options={"min_confidence": 0.5, "iterations": 8})
    assert AlignRequest.from_query(req.query_string()) == req
    assert AlignRequest.from_path(req.query_string()).options == {"iterations": 8, "min_confidence": 0.5}
    for bad, field in (({"min_confidence": 1.5}, "options.min_confidence"),
                       ({"min_confidence": True}, "options.min_confidence"),
                       ({"use_mask": True}, "options.use_mask"), ({"bogus": 1}, "options.bogus")):
        with pytest.raises(AlignRequestError) as info:
            AlignRequest("planes", options=bad)
        assert info.value.field == field
    # the request's call is align_planes: robust with the request's seed, options and mask use
    a = align_request(s.prior_depth, smp.depth_m, req, glass_mask=smp.mask,  # type: ignore[attr-defined]
                      prior_space="depth", intrinsics=smp.intrinsics)
    b = align_planes(s.prior_depth, smp.depth_m, smp.mask, smp.intrinsics,  # type: ignore[attr-defined]
                     seed=2, iterations=8, min_confidence=0.5).alignment
    assert a.method == "planes" and (a.scale, a.shift) == (b.scale, b.shift)
    np.testing.assert_array_equal(a.depth, b.depth)
    # use_mask decides only the robust fit; the pane planes use the mask either way
    masked = align_request(s.prior_depth, smp.depth_m, AlignRequest("planes", use_mask=True),  # type: ignore[attr-defined]
                           glass_mask=smp.mask, prior_space="depth", intrinsics=smp.intrinsics)
    rob = align(s.prior_depth, smp.depth_m, "robust", mask=smp.mask)  # type: ignore[attr-defined]
    assert (masked.scale, masked.shift) == (rob.scale, rob.shift) and masked.diagnostics.mask_used
    assert not a.diagnostics.mask_used
    glass = smp.mask > 0
    assert not np.array_equal(a.depth[glass], align(s.prior_depth, smp.depth_m,  # type: ignore[attr-defined]
                                                    "robust", seed=2, iterations=8).depth[glass])
    with pytest.raises(AlignmentError, match="glass mask and the camera intrinsics"):
        align_request(s.prior_depth, smp.depth_m, AlignRequest("planes"), glass_mask=smp.mask,  # type: ignore[attr-defined]
                      prior_space="depth")
    with pytest.raises(AlignmentError, match="glass mask and the camera intrinsics"):
        align_request(s.prior_depth, smp.depth_m, AlignRequest("planes"),  # type: ignore[attr-defined]
                      prior_space="depth", intrinsics=smp.intrinsics)
    with pytest.raises(AlignmentError, match="min_confidence"):
        align_planes(s.prior_depth, smp.depth_m, smp.mask, smp.intrinsics, min_confidence=2.0)  # type: ignore[attr-defined]


def test_every_statement_says_planes_uses_the_glass_mask() -> None:
    for use_mask, used in ((False, None), (True, None), (True, True), (True, False), (False, False)):
        text = mask_statement(use_mask, used, method="planes")
        assert text.startswith("† glass mask used by the pane planes"), text
        assert "not used (blind" not in text
    assert "robust fit blind" in mask_statement(False, method="planes")
    assert "mask given but not used" in mask_statement(True, False, method="planes")
    assert mask_statement(False, method="robust") == mask_statement(False)
    assert "† glass mask used by the pane planes" in AlignRequest("planes").describe()
    assert "blind, as published" in AlignRequest("robust").describe()
