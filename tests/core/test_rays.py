from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from glassrecon_core.camera import Intrinsics, backproject_pixels
from glassrecon_core.planes import Plane
from glassrecon_core.rays import ray_plane_depth, ray_plane_depth_pixels

K = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)


def test_fronto_parallel_plane_has_constant_depth() -> None:
    z = ray_plane_depth(K, Plane(np.array([0, 0, -1.0]), 3.0))
    assert z.dtype == np.float32 and z.shape == (480, 640)
    np.testing.assert_allclose(z, 3.0, rtol=1e-6)


def test_tilted_plane_matches_analytic_z() -> None:
    # plane z = 2 + 0.5 x  <=>  -0.5 x + z - 2 = 0
    n = np.array([-0.5, 0.0, 1.0])
    plane = Plane(n, -2.0)
    u, v = np.meshgrid(np.arange(0, 640, 7), np.arange(0, 480, 5))
    x_over_z = (u.ravel() - K.cx) / K.fx
    analytic = 2.0 / (1.0 - 0.5 * x_over_z)  # z = 2 + 0.5 * (x/z) z
    got = ray_plane_depth_pixels(K, plane, u.ravel(), v.ravel())
    np.testing.assert_allclose(got, analytic, rtol=1e-6)


def test_mask_limits_the_output() -> None:
    mask = np.zeros((480, 640), dtype=bool)
    mask[10:20, 30:40] = True
    z = ray_plane_depth(K, Plane(np.array([0, 0, -1.0]), 2.0), mask=mask)
    assert np.all(z[~mask] == 0) and np.allclose(z[mask], 2.0)


def test_parallel_and_behind_camera_give_zero_not_inf() -> None:
    # plane y = 0 through the camera centre: every ray is parallel or hits at lambda = 0
    along = ray_plane_depth(K, Plane(np.array([0, 1.0, 0]), 0.0))
    assert np.all(along == 0)
    # plane behind the camera: z = -2
    behind = ray_plane_depth(K, Plane(np.array([0, 0, 1.0]), 2.0))
    assert np.all(behind == 0)
    # floor plane y = 1.5 (below the camera): rays above the horizon never hit it
    floor = ray_plane_depth(K, Plane(np.array([0, -1.0, 0]), 1.5))
    assert np.all(np.isfinite(floor)) and floor.min() >= 0
    assert np.all(floor[:239] == 0) and np.all(floor[241:] > 0)


@settings(max_examples=60, deadline=None)
@given(
    nx=st.floats(-0.7, 0.7), ny=st.floats(-0.7, 0.7), d=st.floats(0.3, 30),
    u=st.integers(0, 639), v=st.integers(0, 479),
)
def test_hits_lie_on_the_plane(nx: float, ny: float, d: float, u: int, v: int) -> None:
    plane = Plane(np.array([nx, ny, -1.0]), d)
    z = ray_plane_depth_pixels(K, plane, [u], [v])
    if z[0] > 0:
        p = backproject_pixels(K, [u], [v], z)
        assert abs(float(plane.signed_distance(p)[0])) < 1e-9 * max(1.0, float(z[0]))
    else:
        assert z[0] == 0


def test_float32_overflow_gives_zero_not_inf() -> None:
    # a far plane seen at a grazing angle: z = offset / |n . r| beyond float32's 3.4e38
    k = Intrinsics(500.0, 500.0, 320.0, 240.0, 640, 480)
    plane = Plane(np.array([0.0, 1.0, -1e-6]), 1e33)  # row 240: z = 1e39
    for z in (ray_plane_depth(k, plane), ray_plane_depth(k, plane, mask=np.ones((480, 640), bool))):
        assert np.isfinite(z).all() and (z >= 0).all()
        assert (z > 0).any() and (z == 0).any()
