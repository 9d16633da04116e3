"""mutualmocap.camera: Intrinsics validation, projection and the sensor profiles."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mutualmocap as mm

GOOD = dict(fx=285.0, fy=286.0, cx=159.5, cy=119.5, width=320, height=240)


def make(**changes):
    return mm.Intrinsics(**{**GOOD, **changes})


def test_good_intrinsics_are_normalised():
    K = mm.Intrinsics(fx=np.float32(285), fy=np.int64(286), cx=159, cy=119.5, width=np.int32(320), height=240)
    assert type(K.fx) is float and type(K.fy) is float and type(K.cx) is float
    assert type(K.width) is int and type(K.height) is int
    assert K.shape == (240, 320)
    np.testing.assert_array_equal(K.matrix, [[285, 0, 159], [0, 286, 119.5], [0, 0, 1]])
    assert K.as_tuple() == (285.0, 286.0, 159.0, 119.5, 320, 240)


@pytest.mark.parametrize("field,value,exc", [
    ("fx", 0.0, ValueError),
    ("fx", -1.0, ValueError),
    ("fx", math.nan, ValueError),
    ("fx", math.inf, ValueError),
    ("fx", 2.0e5, ValueError),
    ("fx", "285", TypeError),
    ("fx", True, TypeError),
    ("fx", None, TypeError),
    ("fy", 0.0, ValueError),
    ("fy", math.nan, ValueError),
    ("fy", [1.0], TypeError),
    ("cx", math.nan, ValueError),
    ("cx", -400.0, ValueError),
    ("cx", 700.0, ValueError),
    ("cx", "a", TypeError),
    ("cy", math.inf, ValueError),
    ("cy", -300.0, ValueError),
    ("cy", 500.0, ValueError),
    ("width", 0, ValueError),
    ("width", -5, ValueError),
    ("width", 16385, ValueError),
    ("width", 320.0, TypeError),
    ("width", True, TypeError),
    ("height", 0, ValueError),
    ("height", 240.5, TypeError),
    ("height", "240", TypeError),
])
def test_intrinsics_validation_names_field(field, value, exc):
    with pytest.raises(exc, match=rf"Intrinsics\.{field}"):
        make(**{field: value})


def test_intrinsics_boundaries_accepted():
    make(fx=1.0e5, fy=1e-9)
    make(cx=-320.0, cy=480.0)
    mm.Intrinsics(1.0, 1.0, 0.0, 0.0, 1, 1)
    mm.Intrinsics(1.0, 1.0, 0.0, 0.0, 16384, 1)


def test_intrinsics_frozen():
    K = make()
    with pytest.raises(Exception):
        K.fx = 1.0  # type: ignore[misc]


def test_project_unproject_round_trip():
    K = make()
    rng = np.random.default_rng(5)
    u = rng.uniform(-50, 370, 200)
    v = rng.uniform(-50, 290, 200)
    d = rng.uniform(0.05, 20.0, 200)
    pts = K.unproject_pixel(u, v, d)
    assert pts.shape == (200, 3)
    np.testing.assert_allclose(pts[:, 2], d)
    uv = K.project(pts)
    assert uv.shape == (200, 2)
    np.testing.assert_allclose(uv[:, 0], u, atol=1e-9)
    np.testing.assert_allclose(uv[:, 1], v, atol=1e-9)
    single = K.project(pts[0])
    assert single.shape == (2,)
    np.testing.assert_allclose(single, [u[0], v[0]], atol=1e-9)


def test_project_formula():
    K = make()
    np.testing.assert_allclose(K.project([0.2, -0.1, 2.0]), [285 * 0.1 + 159.5, 286 * -0.05 + 119.5])
    np.testing.assert_allclose(K.project([0.0, 0.0, 1.0]), [159.5, 119.5])


@pytest.mark.parametrize("points", [[0, 0, 0], [0, 0, -1], [[0, 0, 1], [0, 0, np.nan]]])
def test_project_rejects_points_not_in_front(points):
    with pytest.raises(ValueError, match="points_in_camera"):
        make().project(points)


@pytest.mark.parametrize("shape", [(2,), (4, 2), (2, 2, 3)])
def test_project_rejects_bad_shape(shape):
    with pytest.raises(ValueError, match="points_in_camera"):
        make().project(np.ones(shape))


def test_unproject_image():
    K = mm.Intrinsics(100.0, 120.0, 1.5, 0.5, 4, 2)
    depth = np.array([[1, 2, 0, 4], [5, 6, 7, 8]], np.float32)
    pts = K.unproject(depth)
    assert pts.shape == (2, 4, 3)
    np.testing.assert_array_equal(pts[0, 2], [0, 0, 0])  # 0 stays at the origin
    np.testing.assert_allclose(pts[1, 3], [(3 - 1.5) / 100 * 8, (1 - 0.5) / 120 * 8, 8])
    back = K.project(pts[depth > 0])
    v, u = np.nonzero(depth > 0)
    np.testing.assert_allclose(back, np.c_[u, v], atol=1e-9)
    with pytest.raises(ValueError, match="depth_m"):
        K.unproject(np.ones((4, 2)))


def test_from_fov():
    K = mm.Intrinsics.from_fov(320, 240, 58.0)
    assert K.fx == pytest.approx(160 / math.tan(math.radians(29)))
    assert K.fy == K.fx
    assert (K.cx, K.cy) == (159.5, 119.5)
    assert K.fov_deg[0] == pytest.approx(58.0)
    K2 = mm.Intrinsics.from_fov(640, 480, 60.0, 45.0)
    assert K2.fov_deg == pytest.approx((60.0, 45.0))
    assert K2.fy == pytest.approx(240 / math.tan(math.radians(22.5)))


@pytest.mark.parametrize("h,v", [(0.0, None), (180.0, None), (-10.0, None), (60.0, 0.0), (60.0, 180.0)])
def test_from_fov_rejects_bad_fov(h, v):
    with pytest.raises(ValueError, match="fov_deg"):
        mm.Intrinsics.from_fov(320, 240, h, v)


def test_scaled_keeps_fov_and_pixel_centres():
    K = mm.Intrinsics.from_fov(640, 480, 57.0, 43.0)
    S = K.scaled(320, 240)
    assert S.shape == (240, 320)
    assert S.fov_deg == pytest.approx(K.fov_deg)
    assert (S.cx, S.cy) == (159.5, 119.5)
    # the same ray hits corresponding points: pixel edge 0 maps to edge 0, edge W to edge W'
    ray = K.unproject_pixel(-0.5, -0.5, 1.0)
    np.testing.assert_allclose(S.project(ray), [-0.5, -0.5], atol=1e-9)
    # a non-centred camera
    K3 = make(cx=100.0, cy=50.0)
    S3 = K3.scaled(640, 480)
    assert (S3.fx, S3.fy) == (570.0, 572.0)
    assert (S3.cx, S3.cy) == (2 * 100.5 - 0.5, 2 * 50.5 - 0.5)
    assert K3.scaled(320, 240) == K3


def test_scaled_validates():
    with pytest.raises(ValueError, match="Intrinsics.width"):
        make().scaled(0, 240)


@pytest.mark.parametrize("name,width,height", [
    ("xtion-pro-live", 320, 240),
    ("kinect-v1", 640, 480),
    ("kinect-v2", 512, 424),
    ("azure-kinect-nfov", 640, 576),
    ("realsense-d435", 848, 480),
])
def test_sensor_profile_resolutions(name, width, height):
    p = mm.sensor_profile(name)
    assert p is mm.SENSOR_PROFILES[name]
    assert p.name == name
    assert (p.intrinsics.width, p.intrinsics.height) == (width, height)
    assert f"{width}x{height}" in p.description
    assert p.intrinsics.cx == (width - 1) / 2 and p.intrinsics.cy == (height - 1) / 2
    assert 0 < p.min_range_m < p.max_range_m
    assert p.fps > 0
    assert p.technology in ("structured-light", "time-of-flight", "active-stereo")


def test_sensor_profiles_exactly_the_documented_ones():
    assert set(mm.SENSOR_PROFILES) == {"xtion-pro-live", "kinect-v1", "kinect-v2", "azure-kinect-nfov", "realsense-d435"}


def test_xtion_is_the_papers_sensor():
    p = mm.sensor_profile("xtion-pro-live")
    h, v = p.intrinsics.fov_deg
    assert h == pytest.approx(58.0) and v == pytest.approx(45.0)
    assert p.fps == 60.0
    assert (p.min_range_m, p.max_range_m) == (0.5, 3.5)
    assert p.technology == "structured-light"


def test_sensor_profile_unknown_lists_choices():
    with pytest.raises(ValueError) as info:
        mm.sensor_profile("nope")
    message = str(info.value)
    assert "'nope'" in message
    for name in mm.SENSOR_PROFILES:
        assert name in message
