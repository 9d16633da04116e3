// Depth sensor models: what a structured-light or time-of-flight camera makes of an ideal
// depth image. The effects, their parameters and sources: mutualmocap/synth/sensor_noise.py.
// Deterministic for a seed: every pixel draws its random numbers from a counter-based
// generator keyed by (seed, pixel, draw), so results do not depend on evaluation order.
#pragma once

#include <cstdint>
#include <vector>

#include "mutualmocap/intrinsics.hpp"

namespace mutualmocap {

struct StructuredLightParams {
    double min_range_m = 0.5;
    double max_range_m = 3.5;
    double projector_offset_m = 0.075;  // projector to the camera's right (+x); < 0: left
    double reference_focal_px = 580.0;  // disparity is resolved at this focal length
    double disparity_step_px = 1.0 / 8.0;
    double grazing_start_deg = 70.0;
    double grazing_end_deg = 85.0;
    double edge_dropout = 0.5;
};

struct TimeOfFlightParams {
    double min_range_m = 0.5;
    double max_range_m = 3.86;
    double noise_m = 0.001;
    double noise_per_m = 0.0015;
    double flying_pixels = 0.5;
    double grazing_start_deg = 80.0;
    double grazing_end_deg = 88.0;
};

// A pixel is beside a depth jump where 1/depth bends by more than this (1/m) across it.
inline constexpr double kJumpInverseDepth = 0.02;

// Per pixel: the angle (radians) between the viewing ray and the surface normal, pi/2 where a
// neighbour is missing or across a depth jump; and whether it is beside a depth jump.
// depth: height x width metres (0 = none), finite and non-negative (the caller checks).
void surface_angles(const float* depth, const Intrinsics& camera, double* theta,
                    std::uint8_t* jump);

void apply_structured_light(const float* depth, const Intrinsics& camera,
                            const StructuredLightParams& params, std::uint64_t seed, float* out);

void apply_time_of_flight(const float* depth, const Intrinsics& camera,
                          const TimeOfFlightParams& params, std::uint64_t seed, float* out);

}  // namespace mutualmocap
