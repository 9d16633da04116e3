"""Depth sensor models (mutualmocap.synth.sensor_noise): the effects their sources describe."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mutualmocap as mm
from mutualmocap.synth.sensor_noise import (
    SENSOR_MODELS,
    StructuredLight,
    TimeOfFlight,
    sensor_model,
    surface_angles,
)

K = mm.sensor_profile("xtion-pro-live").intrinsics  # 320x240
XTION = sensor_model("xtion-pro-live")
AZURE = sensor_model("azure-kinect-nfov")


def wall(z, intrinsics=K):
    return np.full((intrinsics.height, intrinsics.width), z, np.float32)


def box_before_wall(near=1.0, far=3.0):
    depth = wall(far)
    depth[80:160, 130:190] = near
    return depth


def test_same_seed_same_image_other_seed_other_image():
    ideal = box_before_wall()
    a = XTION.apply(ideal, K, np.random.default_rng(5))
    b = XTION.apply(ideal, K, np.random.default_rng(5))
    c = XTION.apply(ideal, K, np.random.default_rng(6))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.mark.parametrize("z", [1.0, 2.0, 3.0])
def test_structured_light_depth_comes_in_disparity_steps(z):
    out = XTION.apply(wall(z), K, np.random.default_rng(0))
    values = np.unique(out[out > 0])
    fb = XTION.reference_focal_px * XTION.projector_offset_m
    steps = fb / values / XTION.disparity_step_px  # integers: the disparity grid
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-3)
    # the step between neighbouring levels grows as z²: Δz ≈ z² · (1/8) / (f b)
    spacing = np.diff(values).min() if values.size > 1 else None
    expected = z * z * XTION.disparity_step_px / fb
    assert spacing is None or 0.7 * expected < spacing < 1.3 * expected


def test_structured_light_noise_grows_with_distance():
    spread = []
    for z in (1.0, 3.0):
        out = XTION.apply(wall(z), K, np.random.default_rng(1))
        spread.append(np.std(out[out > 0] - z))
    assert spread[0] < 0.006 < spread[1] < 0.05


def test_range_limits():
    assert not XTION.apply(wall(4.0), K, np.random.default_rng(0)).any()   # beyond 3.5 m
    assert not XTION.apply(wall(0.3), K, np.random.default_rng(0)).any()   # nearer than 0.5 m
    assert not AZURE.apply(wall(4.5, AZURE_K), AZURE_K, np.random.default_rng(0)).any()


AZURE_K = mm.sensor_profile("azure-kinect-nfov").intrinsics


def test_projector_shadow_left_of_a_near_object():
    ideal = box_before_wall(1.0, 3.0)
    out = XTION.apply(ideal, K, np.random.default_rng(2))
    rows = slice(95, 145)
    width = K.fx * XTION.projector_offset_m * (1 / 1.0 - 1 / 3.0)  # pixels of shadow
    left = out[rows, int(130 - 0.8 * width):127]                  # the band left of the box
    right = out[rows, 193:193 + int(0.8 * width)]                 # the same width on the right
    assert (left == 0).mean() > 0.9
    assert (right > 0).mean() > 0.9
    assert (out[rows, 140:180] > 0).mean() > 0.95                 # the box itself is seen
    mirrored = StructuredLight(0.5, 3.5, projector_offset_m=-0.075).apply(ideal, K, np.random.default_rng(2))
    assert (mirrored[rows, 193:193 + int(0.8 * width)] == 0).mean() > 0.9


def test_grazing_surfaces_drop_out():
    # the plane (0, cos γ, sin γ) · X = 0.15 m, γ = 25°: met at 43° at the image's bottom and
    # ever more obliquely upwards (87° at the top); range limits out of the way
    gamma = math.radians(25)
    t = ((np.arange(K.height) - K.cy) / K.fy)[:, None] * np.ones((1, K.width))
    plane = (0.15 / (math.cos(gamma) * t + math.sin(gamma))).astype(np.float32)
    theta = surface_angles(plane, K)
    model = StructuredLight(min_range_m=0.01, max_range_m=100.0)
    out = model.apply(plane, K, np.random.default_rng(3))
    floor = plane
    steep = (floor > 0) & (np.degrees(theta) < 60)
    grazing = (floor > 0) & (np.degrees(theta) > 86)
    assert steep.any() and grazing.any()
    assert (out[steep] > 0).mean() > 0.8
    assert (out[grazing] > 0).mean() < 0.05


def test_surface_angles_of_planes():
    np.testing.assert_allclose(surface_angles(wall(2.0), K)[120, 160], 0.0, atol=0.005)  # 0.5 px off-axis
    # a plane turned 40° about the vertical axis, seen at the image centre
    u = (np.arange(K.width) - K.cx) / K.fx
    tilt = math.tan(math.radians(40))
    plane = (2.0 / (1 - tilt * u))[None, :] * np.ones((K.height, 1))
    assert abs(math.degrees(surface_angles(plane.astype(np.float32), K)[120, 160]) - 40) < 0.5


def test_time_of_flight_flying_pixels_between_the_surfaces():
    ideal = wall(3.0, AZURE_K)
    ideal[200:380, 250:390] = 1.0
    out = AZURE.apply(ideal, AZURE_K, np.random.default_rng(4))
    flat = out[250:330, 280:360]
    assert abs(np.median(flat) - 1.0) < 0.005 and np.std(flat) < 0.01
    edge = out[200:380, 249:251]
    between = (edge > 1.1) & (edge < 2.9)
    assert between.mean() > 0.2  # mixed depths at the silhouette
    assert (out[100:150, 100:150] > 0).all()  # no shadows, nothing dropped on the wall


def test_every_structured_light_and_tof_profile_has_a_model():
    for name, profile in mm.SENSOR_PROFILES.items():
        if profile.technology in ("structured-light", "time-of-flight"):
            assert name in SENSOR_MODELS
            assert isinstance(SENSOR_MODELS[name], StructuredLight if profile.technology == "structured-light" else TimeOfFlight)


@pytest.mark.parametrize(
    "depth, error, match",
    [
        (np.zeros((10, 10), np.float32), ValueError, r"depth_m: expected shape \(240, 320\)"),
        (np.zeros((240, 320), np.uint16), TypeError, "depth_m: expected float metres"),
        (np.full((240, 320), np.nan, np.float32), ValueError, "finite"),
        (np.full((240, 320), -1.0, np.float32), ValueError, "non-negative"),
    ],
)
def test_bad_input(depth, error, match):
    with pytest.raises(error, match=match):
        XTION.apply(depth, K, np.random.default_rng(0))


def test_unknown_sensor_lists_the_choices():
    with pytest.raises(ValueError, match="xtion-pro-live"):
        sensor_model("realsense-d435")


@pytest.mark.parametrize("model, match", [
    (lambda: StructuredLight(0.5, 3.5, disparity_step_px=0), "disparity_step_px: expected a value > 0"),
    (lambda: StructuredLight(0.5, 3.5, reference_focal_px=0), "reference_focal_px"),
    (lambda: StructuredLight(3.5, 0.5), "min_range_m, max_range_m"),
    (lambda: StructuredLight(float("nan"), 3.5), "min_range_m: expected a finite number"),
    (lambda: StructuredLight("a", 3.5), "min_range_m: expected a finite number"),
    (lambda: StructuredLight(0.5, 3.5, grazing_start_deg=80, grazing_end_deg=80), "grazing_start_deg"),
    (lambda: StructuredLight(0.5, 3.5, edge_dropout=1.5), "edge_dropout"),
    (lambda: TimeOfFlight(0.5, 3.5, noise_m=-1), "noise_m: expected a value >= 0"),
    (lambda: TimeOfFlight(0.5, 3.5, noise_m=float("nan")), "noise_m"),
])
def test_bad_model_parameters_name_themselves(model, match):
    with pytest.raises(ValueError, match=match):
        model()
