"""DepthCorrector.correct: argument checking, output handling, determinism and a fuzz test."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mutualmocap as mm

K = mm.Intrinsics(fx=60.0, fy=62.0, cx=15.5, cy=11.5, width=32, height=24)
CAM = mm.camera_pose((0.0, 1.6, 0.0), pitch_rad=0.2, roll_rad=0.3)
BASE = mm.base_pose("level", CAM)


def scene(rng=None, shape=(24, 32)):
    rng = rng or np.random.default_rng(0)
    d = rng.uniform(1.0, 3.0, shape).astype(np.float32)
    d[rng.random(shape) < 0.1] = 0.0
    return d


@pytest.fixture
def corrector():
    return mm.DepthCorrector(K)


@pytest.mark.parametrize("dtype", [np.float64, np.int32, np.float16, np.uint8, np.int16, bool])
def test_depth_wrong_dtype(corrector, dtype):
    with pytest.raises(TypeError, match="depth"):
        corrector.correct(np.ones(K.shape, dtype), CAM, BASE)


def test_depth_not_array(corrector):
    with pytest.raises(TypeError, match="depth"):
        corrector.correct(np.ones(K.shape, np.float32).tolist(), CAM, BASE)


@pytest.mark.parametrize("shape", [(32, 24), (24, 31), (24, 32, 1), (24 * 32,), (0, 32), (24, 0), (0, 0)])
def test_depth_wrong_shape(corrector, shape):
    with pytest.raises(ValueError, match="depth"):
        corrector.correct(np.ones(shape, np.float32), CAM, BASE)


def test_depth_non_contiguous(corrector):
    big = np.ones((48, 32), np.float32)
    with pytest.raises(ValueError, match="depth"):
        corrector.correct(big[::2], CAM, BASE)
    with pytest.raises(ValueError, match="depth"):
        corrector.correct(np.asfortranarray(np.ones((24, 32), np.float32)), CAM, BASE)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, -1.0, -1e-30])
@pytest.mark.parametrize("fill", ["mesh", "splat"])
def test_depth_bad_values_name_pixel(bad, fill):
    c = mm.DepthCorrector(K, fill=fill)
    d = scene()
    d[7, 19] = bad
    out = np.full(K.shape, 42.0, np.float32)
    with pytest.raises(ValueError, match=r"depth.*row 7, column 19"):
        c.correct(d, CAM, BASE, out=out)


def test_negative_zero_is_allowed(corrector):
    d = scene()
    d[3, 4] = -0.0
    corrector.correct(d, CAM, BASE)


def _bad_poses():
    nan = CAM.copy()
    nan[0, 3] = np.nan
    scaled = CAM.copy()
    scaled[:3, :3] *= 2
    reflect = CAM @ np.diag([1.0, 1.0, -1.0, 1.0])
    projective = CAM.copy()
    projective[3, 2] = 0.1
    return [nan, scaled, reflect, projective, np.eye(3)]


@pytest.mark.parametrize("index", range(5))
def test_bad_poses_named(corrector, index):
    bad = _bad_poses()[index]
    d = scene()
    with pytest.raises(ValueError, match="world_from_camera"):
        corrector.correct(d, bad, BASE)
    with pytest.raises(ValueError, match="world_from_base"):
        corrector.correct(d, CAM, bad)


@pytest.mark.parametrize("th,exc", [(0.0, ValueError), (-0.1, ValueError), (math.nan, ValueError),
                                     (math.inf, ValueError), (1001.0, ValueError), ("0.1", TypeError),
                                     (None, TypeError)])
def test_bad_threshold(th, exc):
    with pytest.raises(exc, match="fill_threshold_m"):
        mm.DepthCorrector(K, fill_threshold_m=th)


def test_bad_fill():
    with pytest.raises(ValueError, match="fill"):
        mm.DepthCorrector(K, fill="bogus")


@pytest.mark.parametrize("threads,exc", [(0, ValueError), (-1, ValueError), (1.5, TypeError), (True, TypeError),
                                         ("2", TypeError)])
def test_bad_threads(threads, exc):
    with pytest.raises(exc, match="threads"):
        mm.DepthCorrector(K, threads=threads)


@pytest.mark.parametrize("scale", [0.0, -0.001, 2.0, math.nan])
def test_bad_depth_scale(scale):
    with pytest.raises(ValueError, match="depth_scale_m"):
        mm.DepthCorrector(K, depth_scale_m=scale)


def test_bad_intrinsics_type():
    with pytest.raises(TypeError, match="intrinsics"):
        mm.DepthCorrector(K.as_tuple())
    with pytest.raises(TypeError, match="out_intrinsics"):
        mm.DepthCorrector(K, out_intrinsics=(1, 2))


@pytest.mark.parametrize("out,exc", [
    (np.zeros((24, 31), np.float32), ValueError),
    (np.zeros((24, 32), np.float64), TypeError),
    (np.zeros((24, 32), np.uint16), TypeError),
    (np.zeros((48, 32), np.float32)[::2], ValueError),
    ([[0.0] * 32] * 24, TypeError),
])
def test_bad_out(corrector, out, exc):
    with pytest.raises(exc, match="out"):
        corrector.correct(scene(), CAM, BASE, out=out)


def test_out_not_writeable(corrector):
    out = np.zeros(K.shape, np.float32)
    out.setflags(write=False)
    with pytest.raises(ValueError, match="out"):
        corrector.correct(scene(), CAM, BASE, out=out)
    assert np.all(out == 0)


@pytest.mark.parametrize("rgb,exc", [
    (np.zeros((24, 32), np.uint8), ValueError),
    (np.zeros((24, 32, 4), np.uint8), ValueError),
    (np.zeros((32, 24, 3), np.uint8), ValueError),
    (np.zeros((24, 32, 3), np.float32), TypeError),
    (np.zeros((24, 32, 6), np.uint8)[:, :, ::2], ValueError),
])
def test_bad_rgb(corrector, rgb, exc):
    with pytest.raises(exc, match="rgb"):
        corrector.correct(scene(), CAM, BASE, rgb=rgb)


def test_rgb_out_without_rgb(corrector):
    with pytest.raises(ValueError, match="rgb_out"):
        corrector.correct(scene(), CAM, BASE, rgb_out=np.zeros((24, 32, 3), np.uint8))


def test_bad_rgb_out(corrector):
    rgb = np.zeros((24, 32, 3), np.uint8)
    with pytest.raises(ValueError, match="rgb_out"):
        corrector.correct(scene(), CAM, BASE, rgb=rgb, rgb_out=np.zeros((24, 32), np.uint8))
    with pytest.raises(TypeError, match="rgb_out"):
        corrector.correct(scene(), CAM, BASE, rgb=rgb, rgb_out=np.zeros((24, 32, 3), np.int8))


@pytest.mark.parametrize("fill", ["mesh", "splat"])
def test_out_written_in_place_and_returned(fill):
    c = mm.DepthCorrector(K, fill=fill)
    d = scene()
    rgb = np.random.default_rng(1).integers(0, 256, (24, 32, 3), dtype=np.uint8)
    expected = c.correct(d, CAM, BASE, rgb=rgb)
    out = np.full(K.shape, 123.0, np.float32)
    rgb_out = np.full((24, 32, 3), 7, np.uint8)
    frame = c.correct(d, CAM, BASE, rgb=rgb, out=out, rgb_out=rgb_out)
    assert frame.depth_m is out
    assert frame.rgb is rgb_out
    np.testing.assert_array_equal(out, expected.depth_m)
    np.testing.assert_array_equal(rgb_out, expected.rgb)
    assert not np.any(out == 123.0)
    assert expected.rgb.dtype == np.uint8 and expected.rgb.shape == (24, 32, 3)
    assert c.correct(d, CAM, BASE).rgb is None


def test_out_shape_follows_out_intrinsics():
    K_out = mm.Intrinsics(40.0, 40.0, 9.5, 7.5, 20, 16)
    c = mm.DepthCorrector(K, out_intrinsics=K_out)
    frame = c.correct(scene(), CAM, BASE)
    assert frame.depth_m.shape == (16, 20)
    with pytest.raises(ValueError, match="out"):
        c.correct(scene(), CAM, BASE, out=np.zeros(K.shape, np.float32))


def test_frame_poses():
    c = mm.DepthCorrector(K)
    frame = c.correct(scene(), CAM, BASE)
    np.testing.assert_allclose(frame.camera_from_base, np.linalg.inv(CAM) @ BASE, atol=1e-12)
    np.testing.assert_array_equal(frame.world_from_base, BASE)
    same = c.correct(scene(), CAM, CAM)
    np.testing.assert_array_equal(same.camera_from_base, np.eye(4))


def test_identity_pose_keeps_the_image():
    c = mm.DepthCorrector(K, fill="splat")
    d = scene()
    frame = c.correct(d, CAM, CAM)
    np.testing.assert_allclose(frame.depth_m, d, atol=1e-6)


def test_deterministic_across_threads():
    rng = np.random.default_rng(2)
    big = mm.Intrinsics(150.0, 150.0, 79.5, 59.5, 160, 120)
    d = scene(rng, big.shape)
    rgb = rng.integers(0, 256, big.shape + (3,), dtype=np.uint8)
    cam = mm.camera_pose((0, 1.6, 0), pitch_rad=0.4, roll_rad=-0.35, yaw_rad=0.2)
    base = mm.base_pose("level", cam)
    for fill in ("mesh", "splat"):
        results = []
        for threads in (1, 2, 3, 4):
            c = mm.DepthCorrector(big, fill=fill, threads=threads)
            assert c.threads == threads
            f = c.correct(d, cam, base, rgb=rgb)
            results.append((f.depth_m.tobytes(), f.rgb.tobytes()))
        assert all(r == results[0] for r in results[1:]), fill
        assert np.count_nonzero(np.frombuffer(results[0][0], np.float32)) > 0


@pytest.mark.parametrize("fill", ["mesh", "splat"])
def test_uint16_path_equals_float_path(fill):
    rng = np.random.default_rng(3)
    units = rng.integers(500, 4000, K.shape).astype(np.uint16)
    units[rng.random(K.shape) < 0.1] = 0
    c = mm.DepthCorrector(K, fill=fill, depth_scale_m=0.001)
    a = c.correct(units, CAM, BASE).depth_m
    b = c.correct((units * 0.001).astype(np.float32), CAM, BASE).depth_m
    assert np.count_nonzero(a) > 0
    np.testing.assert_array_equal(a == 0, b == 0)
    np.testing.assert_allclose(a, b, atol=1e-6, rtol=0)


def test_uint16_depth_scale_is_used():
    units = np.full(K.shape, 2000, np.uint16)
    c1 = mm.DepthCorrector(K, fill="splat", depth_scale_m=0.001)
    c2 = mm.DepthCorrector(K, fill="splat", depth_scale_m=0.0005)
    a = c1.correct(units, CAM, CAM).depth_m
    b = c2.correct(units, CAM, CAM).depth_m
    np.testing.assert_allclose(a, 2.0, atol=1e-6)
    np.testing.assert_allclose(b, 1.0, atol=1e-6)


def _random_intrinsics(rng):
    w = int(rng.integers(1, 24))
    h = int(rng.integers(1, 24))
    f_choices = [1e-3, 0.5, 1.0, 10.0, 50.0, 1e3, 1e5]
    fx = float(rng.choice(f_choices) if rng.random() < 0.3 else rng.uniform(1, 200))
    fy = float(rng.choice(f_choices) if rng.random() < 0.3 else rng.uniform(1, 200))
    cx = float(rng.uniform(-w, 2 * w))
    cy = float(rng.uniform(-h, 2 * h))
    return mm.Intrinsics(fx, fy, cx, cy, w, h)


def _random_pose(rng):
    kind = rng.integers(0, 4)
    if kind == 0:
        return np.eye(4)
    t = rng.normal(size=3) * float(rng.choice([1e-6, 1.0, 10.0, 1e4]))
    angles = rng.uniform(-math.pi, math.pi, 3)
    if kind == 1:
        angles[1] = math.copysign(math.pi / 2, angles[1])  # gimbal lock
    return mm.camera_pose(t, pitch_rad=angles[0], yaw_rad=angles[1], roll_rad=angles[2])


def _random_depth(rng, shape):
    kind = rng.integers(0, 5)
    if kind == 0:
        d = np.zeros(shape, np.float32)
    elif kind == 1:
        d = rng.uniform(0, 5, shape).astype(np.float32)
    elif kind == 2:
        d = (10.0 ** rng.uniform(-30, 30, shape)).astype(np.float32)
    elif kind == 3:
        d = np.full(shape, float(rng.choice([1e-38, 1e-7, 1e7, 3e38])), np.float32)
    else:
        d = rng.uniform(0.5, 3, shape).astype(np.float32)
        d[rng.random(shape) < 0.5] = 0
    return d


def test_fuzz_never_crashes():
    rng = np.random.default_rng(12345)
    for i in range(2000):
        K_in = _random_intrinsics(rng)
        K_out = _random_intrinsics(rng) if rng.random() < 0.5 else None
        fill = "mesh" if rng.random() < 0.5 else "splat"
        th = float(rng.choice([1e-9, 0.1, 10.0, 1000.0]))  # the core caps th at 1000 m
        c = mm.DepthCorrector(K_in, fill=fill, fill_threshold_m=th, threads=int(rng.integers(1, 4)),
                              out_intrinsics=K_out)
        cam = _random_pose(rng)
        base = mm.base_pose("level", cam) if rng.random() < 0.5 else _random_pose(rng)
        rgb = rng.integers(0, 256, K_in.shape + (3,), dtype=np.uint8) if rng.random() < 0.3 else None
        if rng.random() < 0.3:
            depth = rng.integers(0, 65536, K_in.shape).astype(np.uint16)
        else:
            depth = _random_depth(rng, K_in.shape)
        frame = c.correct(depth, cam, base, rgb=rgb)
        shape_out = c.out_intrinsics.shape
        ctx = f"case {i}: {K_in}, {K_out}, {fill}, th={th}"
        assert frame.depth_m.dtype == np.float32, ctx
        assert frame.depth_m.shape == shape_out, ctx
        assert np.all(np.isfinite(frame.depth_m)), ctx
        assert np.all(frame.depth_m >= 0), ctx
        if rgb is not None:
            assert frame.rgb.shape == shape_out + (3,) and frame.rgb.dtype == np.uint8, ctx


def test_fuzz_bad_inputs_raise_cleanly():
    """Bad input raises TypeError/ValueError (never crashes) and leaves a given ``out`` untouched."""
    rng = np.random.default_rng(7)
    c = mm.DepthCorrector(K)
    for _ in range(200):
        d = scene(rng)
        cam, base = CAM, BASE
        kind = rng.integers(0, 4)
        if kind == 0:
            d[rng.integers(0, 24), rng.integers(0, 32)] = rng.choice([np.nan, np.inf, -np.inf, -1.0])
        elif kind == 1:
            cam = CAM.copy()  # a rotation or last-row entry (a translation change stays rigid)
            cam[rng.integers(0, 4), rng.integers(0, 3)] += rng.choice([np.nan, 0.5, -3.0])
        elif kind == 2:
            base = BASE.copy()
            base[rng.integers(0, 4), rng.integers(0, 3)] += rng.choice([np.nan, 0.5, -3.0])
        else:
            d = d.astype(rng.choice([np.float64, np.int32, np.int64]))
        out = np.full(K.shape, 9.0, np.float32)
        with pytest.raises((TypeError, ValueError)):
            c.correct(d, cam, base, out=out)
        assert np.all(out == 9.0)  # validation happens before any write
