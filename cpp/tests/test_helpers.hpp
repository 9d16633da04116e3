// Shared helpers for the mutualmocap GoogleTest suite.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>
#include <vector>

#include "mutualmocap/depth_corrector.hpp"
#include "mutualmocap/intrinsics.hpp"
#include "mutualmocap/rigid.hpp"

namespace mmtest {

using mutualmocap::Matrix4;

constexpr double kPi = 3.14159265358979323846;

inline double deg(double d) { return d * kPi / 180.0; }

// Rotation block from a row-major 3x3 and a translation.
inline Matrix4 make_rigid(const double r[9], double tx, double ty, double tz) {
    return {r[0], r[1], r[2], tx, r[3], r[4], r[5], ty, r[6], r[7], r[8], tz, 0, 0, 0, 1};
}

inline Matrix4 translation(double tx, double ty, double tz) {
    Matrix4 m = mutualmocap::identity4();
    m[3] = tx;
    m[7] = ty;
    m[11] = tz;
    return m;
}

inline Matrix4 rot_x(double a) {
    const double c = std::cos(a), s = std::sin(a);
    const double r[9] = {1, 0, 0, 0, c, -s, 0, s, c};
    return make_rigid(r, 0, 0, 0);
}

inline Matrix4 rot_y(double a) {
    const double c = std::cos(a), s = std::sin(a);
    const double r[9] = {c, 0, s, 0, 1, 0, -s, 0, c};
    return make_rigid(r, 0, 0, 0);
}

inline Matrix4 rot_z(double a) {
    const double c = std::cos(a), s = std::sin(a);
    const double r[9] = {c, -s, 0, s, c, 0, 0, 0, 1};
    return make_rigid(r, 0, 0, 0);
}

// A uniformly random rotation (unit quaternion) with translation up to max_t per axis.
inline Matrix4 random_rigid(std::mt19937& rng, double max_t) {
    std::normal_distribution<double> n(0.0, 1.0);
    double q[4];
    double norm = 0.0;
    do {
        norm = 0.0;
        for (double& x : q) {
            x = n(rng);
            norm += x * x;
        }
    } while (norm < 1e-12);
    norm = std::sqrt(norm);
    for (double& x : q) x /= norm;
    const double w = q[0], x = q[1], y = q[2], z = q[3];
    const double r[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                         2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                         2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)};
    std::uniform_real_distribution<double> t(-max_t, max_t);
    return make_rigid(r, t(rng), t(rng), t(rng));
}

inline mutualmocap::Intrinsics intrinsics(double fx, double fy, double cx, double cy, int w,
                                          int h) {
    mutualmocap::Intrinsics k;
    k.fx = fx;
    k.fy = fy;
    k.cx = cx;
    k.cy = cy;
    k.width = w;
    k.height = h;
    return k;
}

inline mutualmocap::DepthImage metres_image(const std::vector<float>& d, int w, int h) {
    mutualmocap::DepthImage img;
    img.metres = d.data();
    img.width = w;
    img.height = h;
    return img;
}

inline mutualmocap::DepthImage units_image(const std::vector<std::uint16_t>& d, int w, int h,
                                           double units_to_m = 0.001) {
    mutualmocap::DepthImage img;
    img.units = d.data();
    img.units_to_m = units_to_m;
    img.width = w;
    img.height = h;
    return img;
}

inline bool bit_equal(const std::vector<float>& a, const std::vector<float>& b) {
    if (a.size() != b.size()) return false;
    for (std::size_t i = 0; i < a.size(); ++i) {
        std::uint32_t x, y;
        std::memcpy(&x, &a[i], 4);
        std::memcpy(&y, &b[i], 4);
        if (x != y) return false;
    }
    return true;
}

}  // namespace mmtest
