from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glassrecon_core.camera import (
    Intrinsics,
    backproject,
    backproject_pixels,
    load_intrinsics,
    parse_intrinsics,
    parse_matterport_conf,
    pixel_rays,
)
from glassrecon_core.errors import IntrinsicsError

K_LIST = [[500.0, 0.0, 320.0], [0.0, 510.0, 240.0], [0.0, 0.0, 1.0]]
WANT = Intrinsics(500.0, 510.0, 320.0, 240.0, 640, 480)


@pytest.mark.parametrize(
    "data",
    [
        {"fx": 500, "fy": 510, "cx": 320, "cy": 240, "width": 640, "height": 480},
        {"fx": 500, "fy": 510, "cx": 320, "cy": 240},
        {"K": K_LIST},
        {"K": sum(K_LIST, [])},
        {"intrinsic_matrix": K_LIST},
        {"camera_matrix": sum(K_LIST, [])},
    ],
)
def test_parse_every_json_form(data: dict) -> None:
    got = parse_intrinsics(data, width=640, height=480)
    assert got == WANT
    np.testing.assert_allclose(got.K, np.array(K_LIST))


def test_depth_scale_is_kept() -> None:
    got = parse_intrinsics({"K": K_LIST, "width": 640, "height": 480, "depth_scale": 1000})
    assert got.depth_scale == 1000.0


def test_matterport_conf() -> None:
    text = (
        "dataset matterport\nn_images 2\ndepth_directory undistorted_depth_images\n"
        "intrinsics_matrix 1075.1 0 629.7 0 1074.4 522.8 0 0 1\n"
        "scan a_d0_0.png a_i0_0.jpg 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n"
        "intrinsics_matrix 1070.0 0 630.0 0 1071.0 520.0 0 0 1\n"
    )
    k0 = parse_matterport_conf(text)
    assert (k0.fx, k0.fy, k0.cx, k0.cy, k0.width, k0.height) == (1075.1, 1074.4, 629.7, 522.8, 1280, 1024)
    assert parse_matterport_conf(text, index=1).fx == 1070.0


def test_load_intrinsics_file_and_conf(tmp_path: Path) -> None:
    p = tmp_path / "a.json"
    p.write_text(json.dumps({"K": K_LIST}))
    assert load_intrinsics(p, width=640, height=480) == WANT
    c = tmp_path / "a.conf"
    c.write_text("intrinsics_matrix 500 0 320 0 510 240 0 0 1\n")
    assert load_intrinsics(c, width=640, height=480) == WANT


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"fx": 500, "fy": 500, "cx": 1}, "no intrinsics found"),
        ({"fx": -1, "fy": 500, "cx": 1, "cy": 1}, "focal lengths must be positive"),
        ({"fx": "a", "fy": 500, "cx": 1, "cy": 1}, "'fx' must be a number"),
        ({"K": [[1, 2], [3, 4]]}, "3x3"),
        ({"K": [[500, 0, 1], [0, 500, 1], [0, 0, 2]]}, "not a pinhole"),
        ({"K": [[500, 5, 1], [0, 500, 1], [0, 0, 1]]}, "skewed"),
        ({"K": [[float("nan"), 0, 1], [0, 500, 1], [0, 0, 1]]}, "NaN"),
        ([1, 2, 3], "expected a JSON object"),
    ],
)
def test_bad_intrinsics_say_what_is_wrong(data: object, match: str) -> None:
    with pytest.raises(IntrinsicsError, match=match):
        parse_intrinsics(data, width=640, height=480, where="intrinsics/x.json")  # type: ignore[arg-type]


def test_errors_name_the_file(tmp_path: Path) -> None:
    p = tmp_path / "broken.json"
    p.write_text("{not json")
    with pytest.raises(IntrinsicsError, match="broken.json: invalid JSON"):
        load_intrinsics(p, width=4, height=4)
    with pytest.raises(IntrinsicsError, match="missing.json: cannot read"):
        load_intrinsics(tmp_path / "missing.json")
    q = tmp_path / "nosize.json"
    q.write_text(json.dumps({"K": K_LIST}))
    with pytest.raises(IntrinsicsError, match="nosize.json: image width/height unknown"):
        load_intrinsics(q)


def test_pixel_rays_have_unit_z_and_hit_the_principal_point() -> None:
    rays = pixel_rays(WANT)
    assert rays.shape == (480, 640, 3)
    np.testing.assert_allclose(rays[..., 2], 1.0)
    np.testing.assert_allclose(rays[240, 320], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(pixel_rays(WANT, [420], [291]), [[0.2, 0.1, 1.0]])


@settings(max_examples=50, deadline=None)
@given(
    u=st.floats(0, 639), v=st.floats(0, 479), z=st.floats(0.05, 50),
)
def test_backprojection_projects_back_to_the_pixel(u: float, v: float, z: float) -> None:
    p = backproject_pixels(WANT, [u], [v], [z])[0]
    uvw = WANT.K @ p
    np.testing.assert_allclose(uvw[:2] / uvw[2], [u, v], rtol=1e-9, atol=1e-6)
    assert p[2] == pytest.approx(z)


def test_backproject_marks_invalid_pixels() -> None:
    k = Intrinsics(10, 10, 1.5, 1.0, 4, 3)
    depth = np.array([[1, 0, np.nan, 2], [1, 1, 1, -1], [3, 3, 3, 3]], dtype=np.float32)
    pts, valid = backproject(depth, k)
    assert pts.dtype == np.float32 and pts.shape == (3, 4, 3)
    assert valid.tolist() == [[True, False, False, True], [True, True, True, False], [True] * 4]
    assert np.all(pts[~valid] == 0)
    with pytest.raises(ValueError, match="intrinsics are 4x3"):
        backproject(np.ones((4, 4)), k)


def test_scaled_intrinsics_keep_pixel_geometry() -> None:
    half = WANT.scaled(320, 240)
    assert (half.width, half.height) == (320, 240)
    assert half.fx == pytest.approx(250.0)


@pytest.mark.parametrize(
    ("size", "match"),
    [
        ({"width": 640.5, "height": 480}, "'width' must be an integer, got 640.5"),
        ({"width": 640, "height": 480.7}, "'height' must be an integer, got 480.7"),
        ({"width": 640, "height": "abc"}, "'height' must be an integer"),
        ({"width": float("nan"), "height": 480}, "'width' must be an integer"),
        ({"width": float("inf"), "height": 480}, "'width' must be an integer"),
        ({"width": 640, "height": True}, "'height' must be an integer"),
    ],
)
def test_a_bad_image_size_is_an_intrinsics_error_not_truncated(size: dict, match: str) -> None:
    # 640.5 was silently truncated to 640; a string or NaN height crashed in int().
    with pytest.raises(IntrinsicsError, match=f"x.json: {match}"):
        parse_intrinsics({"fx": 500, "fy": 500, "cx": 320, "cy": 240, **size}, where="x.json")


def test_integral_float_sizes_are_accepted() -> None:
    got = parse_intrinsics({"fx": 500, "fy": 510, "cx": 320, "cy": 240, "width": 640.0, "height": 480.0})
    assert got == WANT and isinstance(got.width, int)


@pytest.mark.parametrize(
    "data",
    [
        {"fx": 10**400, "fy": 500, "cx": 320, "cy": 240},
        {"fx": 500, "fy": 500, "cx": 320, "cy": 240, "depth_scale": 10**400},
        {"K": [[10**400, 0, 320], [0, 500, 240], [0, 0, 1]]},
    ],
)
def test_json_integers_beyond_float_range_are_intrinsics_errors(data: dict) -> None:
    with pytest.raises(IntrinsicsError, match="x.json: .*(out of range|3x3 numbers)"):
        parse_intrinsics(data, width=640, height=480, where="x.json")


def test_intrinsics_size_none_is_an_intrinsics_error() -> None:
    with pytest.raises(IntrinsicsError, match="width and height must be integers"):
        Intrinsics(500.0, 500.0, 320.0, 240.0, None, 480)  # type: ignore[arg-type]


def test_matterport_conf_index_and_partial_size() -> None:
    text = "intrinsics_matrix 500 0 320 0 510 240 0 0 1\ndimensions 800 600\n"
    for bad in (-1, -5):  # -1 silently picked the last line; -5 raised IndexError
        with pytest.raises(IntrinsicsError, match="a.conf: intrinsics_matrix index must be"):
            parse_matterport_conf(text, index=bad, where="a.conf")
    # a given width is kept (it was replaced by the file's), the height comes from the file
    got = parse_matterport_conf(text, width=640)
    assert (got.width, got.height) == (640, 600)
    assert parse_matterport_conf(text).shape == (600, 800)
