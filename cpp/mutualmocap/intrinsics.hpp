// Pinhole intrinsics of a depth camera, in pixels, OpenCV convention (integer coordinates are
// pixel centres): u = fx * x / z + cx, v = fy * y / z + cy.
#pragma once

#include <string>

namespace mutualmocap {

struct Intrinsics {
    double fx = 0.0;
    double fy = 0.0;
    double cx = 0.0;
    double cy = 0.0;
    int width = 0;
    int height = 0;

    // Largest image side accepted, and the focal-length range: anything outside is a caller bug
    // (a swapped argument, pixels given as millimetres) rather than a real sensor.
    static constexpr int kMaxSide = 16384;
    static constexpr double kMaxFocalPx = 1.0e5;

    // Throws std::invalid_argument naming `name` when a value is not finite, a side is outside
    // [1, kMaxSide], a focal length is outside (0, kMaxFocalPx], or the principal point lies
    // further than one image size outside the image.
    void validate(const std::string& name) const;
};

}  // namespace mutualmocap
