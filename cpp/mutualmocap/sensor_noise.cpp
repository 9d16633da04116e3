#include "mutualmocap/sensor_noise.hpp"

#include "mutualmocap/cpu_dispatch.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace mutualmocap {

namespace {

constexpr double kPi = 3.14159265358979323846;

// SplitMix64 of (seed, pixel, draw): independent streams per pixel and per draw.
inline std::uint64_t mix(std::uint64_t x) {
    x += 0x9e3779b97f4a7c15ULL;
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
    return x ^ (x >> 31);
}

// One pixel's random numbers: draw k is SplitMix64 of (the pixel's key + k).
struct PixelRandom {
    std::uint64_t key;
    PixelRandom(std::uint64_t seed, std::uint64_t pixel) : key(mix(seed ^ (pixel * 0x100000001b3ULL))) {}
    // Uniform in [0, 1).
    double uniform(std::uint64_t draw) const {
        return static_cast<double>(mix(key + draw) >> 11) * (1.0 / 9007199254740992.0);
    }
    // Nearly standard normal: the sum of four 16-bit uniforms of one draw, centred and scaled
    // to unit variance (Irwin–Hall; tails end at ±3.46 σ, which sensor noise never needs), at
    // a tenth of the cost of Box–Muller's logarithm and cosine.
    double normal(std::uint64_t draw) const {
        const std::uint64_t bits = mix(key + 1000 + draw);
        const double sum = static_cast<double>((bits & 0xffff) + ((bits >> 16) & 0xffff) +
                                               ((bits >> 32) & 0xffff) + (bits >> 48)) + 2.0;
        return (sum * (1.0 / 65536.0) - 2.0) * 1.7320508075688772;
    }
};

// acos(x) for x in [0, 1] within 7e-5 rad (Abramowitz & Stegun 4.4.45): the models need the
// angle only to a fraction of a degree, and libm's acos took a quarter of their time.
inline double fast_acos(double x) {
    return std::sqrt(1.0 - x) * (1.5707288 + x * (-0.2121144 + x * (0.0742610 - 0.0187293 * x)));
}

double grazing(double theta, bool jump, double start_deg, double end_deg) {
    if (jump) return 0.0;  // the edge rules of each model apply there instead
    const double degrees = theta * 180.0 / kPi;
    return std::clamp((degrees - start_deg) / (end_deg - start_deg), 0.0, 1.0);
}

// The projector cannot light a point when a point to its right (the projector's side) lands on
// or before its projector column u - f b / z (mirrored for a projector on the left).
void projector_shadow(const float* depth, const Intrinsics& k, double offset_m,
                      std::vector<std::uint8_t>& shadow) {
    const int w = k.width, h = k.height;
    shadow.assign(static_cast<std::size_t>(w) * h, 0);
    const double fb = k.fx * offset_m;
    for (int v = 0; v < h; ++v) {
        const float* row = depth + static_cast<std::size_t>(v) * w;
        std::uint8_t* out = shadow.data() + static_cast<std::size_t>(v) * w;
        double nearest = std::numeric_limits<double>::infinity();  // min column to the right
        if (offset_m >= 0.0) {
            for (int u = w - 1; u >= 0; --u) {
                if (row[u] <= 0.0f) continue;
                const double column = u - fb / row[u];
                out[u] = column > nearest + 0.5 ? 1 : 0;
                nearest = std::min(nearest, column);
            }
        } else {
            for (int u = 0; u < w; ++u) {  // mirrored: the projector's side is the left
                if (row[u] <= 0.0f) continue;
                const double column = -(u - fb / row[u]);
                out[u] = column > nearest + 0.5 ? 1 : 0;
                nearest = std::min(nearest, column);
            }
        }
    }
}

}  // namespace

MUTUALMOCAP_CLONES void surface_angles(const float* depth, const Intrinsics& k, double* theta,
                                       std::uint8_t* jump) {
    const int w = k.width, h = k.height;
    auto at = [&](int u, int v) { return static_cast<double>(depth[static_cast<std::size_t>(v) * w + u]); };
    // Scratch kept per thread between calls: a frame's buffers are large enough that freeing
    // them returns the pages, and faulting them back in cost as much as the work.
    thread_local std::vector<double> inverse_depth, ray_x, ray_y;
    inverse_depth.resize(static_cast<std::size_t>(w) * h);  // 0 where no depth
    for (std::size_t p = 0; p < inverse_depth.size(); ++p) {
        inverse_depth[p] = depth[p] > 0.0f ? 1.0 / depth[p] : 0.0;
    }
    auto inv = [&](int u, int v) { return inverse_depth[static_cast<std::size_t>(v) * w + u]; };
    // Jumps first: a bend of 1/depth across the pixel, or a large step where one side is missing.
    for (int v = 0; v < h; ++v) {
        for (int u = 0; u < w; ++u) {
            const double z = at(u, v);
            bool is_jump = false;
            if (z > 0.0) {
                const double inverse = inv(u, v);
                const int du[2] = {1, 0}, dv[2] = {0, 1};
                for (int axis = 0; axis < 2; ++axis) {
                    const int ub = u - du[axis], vb = v - dv[axis], ua = u + du[axis], va = v + dv[axis];
                    const double before = ub >= 0 && vb >= 0 ? inv(ub, vb) : 0.0;
                    const double after = ua < w && va < h ? inv(ua, va) : 0.0;
                    const bool has_before = before > 0.0, has_after = after > 0.0;
                    if (has_before && has_after) {
                        is_jump |= std::fabs(after - 2.0 * inverse + before) > kJumpInverseDepth;
                    } else if (has_before || has_after) {
                        // a step, unlike a bend, is there on any slanted surface: five times larger
                        const double step = has_before ? std::fabs(inverse - before) : std::fabs(after - inverse);
                        is_jump |= step > 5.0 * kJumpInverseDepth;
                    }
                }
            }
            jump[static_cast<std::size_t>(v) * w + u] = is_jump ? 1 : 0;
        }
    }
    // Normals from central differences of the back-projected points (one-sided at the border).
    ray_x.resize(static_cast<std::size_t>(w));
    ray_y.resize(static_cast<std::size_t>(h));
    for (int u = 0; u < w; ++u) ray_x[u] = (u - k.cx) / k.fx;
    for (int v = 0; v < h; ++v) ray_y[v] = (v - k.cy) / k.fy;
    auto point = [&](int u, int v, double out[3]) {
        const double z = at(u, v);
        out[0] = ray_x[u] * z;
        out[1] = ray_y[v] * z;
        out[2] = z;
    };
    for (int v = 0; v < h; ++v) {
        for (int u = 0; u < w; ++u) {
            const std::size_t p = static_cast<std::size_t>(v) * w + u;
            const int ul = std::max(u - 1, 0), ur = std::min(u + 1, w - 1);
            const int vu = std::max(v - 1, 0), vd = std::min(v + 1, h - 1);
            const bool missing = at(u, v) <= 0.0 || at(ul, v) <= 0.0 || at(ur, v) <= 0.0 ||
                                 at(u, vu) <= 0.0 || at(u, vd) <= 0.0;
            if (missing || jump[p] || ul == ur || vu == vd) {
                theta[p] = kPi / 2;
                continue;
            }
            double left[3], right[3], up[3], down[3];
            point(ul, v, left);
            point(ur, v, right);
            point(u, vu, up);
            point(u, vd, down);
            const double a[3] = {right[0] - left[0], right[1] - left[1], right[2] - left[2]};
            const double b[3] = {down[0] - up[0], down[1] - up[1], down[2] - up[2]};
            const double n[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
            const double ray[3] = {ray_x[u], ray_y[v], 1.0};
            const double norm = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) *
                                std::sqrt(ray[0] * ray[0] + ray[1] * ray[1] + 1.0);
            const double cosine = norm > 0.0 ? std::fabs(n[0] * ray[0] + n[1] * ray[1] + n[2] * ray[2]) / norm : 0.0;
            theta[p] = fast_acos(std::clamp(cosine, 0.0, 1.0));
        }
    }
}

MUTUALMOCAP_CLONES void apply_structured_light(const float* depth, const Intrinsics& k,
                                               const StructuredLightParams& params,
                                               std::uint64_t seed, float* out) {
    const int w = k.width, h = k.height;
    const std::size_t pixels = static_cast<std::size_t>(w) * h;
    thread_local std::vector<double> theta;  // see surface_angles: kept between calls
    thread_local std::vector<std::uint8_t> jump, shadow;
    theta.resize(pixels);
    jump.resize(pixels);
    surface_angles(depth, k, theta.data(), jump.data());
    projector_shadow(depth, k, params.projector_offset_m, shadow);
    const double fb = params.reference_focal_px * std::fabs(params.projector_offset_m);
    const double step = params.disparity_step_px;
    const double cap_lateral = 80.0 * kPi / 180.0, cap_axial = 89.0 * kPi / 180.0;
    for (int v = 0; v < h; ++v) {
        for (int u = 0; u < w; ++u) {
            const std::size_t p = static_cast<std::size_t>(v) * w + u;
            const PixelRandom random(seed, p);
            // lateral noise: the depth read at a jittered position (Nguyen et al. 2012)
            const double lateral = std::min(theta[p], cap_lateral);
            const double sigma_px = 0.8 + 0.035 * lateral / (kPi / 2 - lateral);
            const long su = std::lround(u + random.normal(0) * sigma_px);
            const long sv = std::lround(v + random.normal(1) * sigma_px);
            const int ju = static_cast<int>(std::clamp<long>(su, 0, w - 1));
            const int jv = static_cast<int>(std::clamp<long>(sv, 0, h - 1));
            const double read = depth[static_cast<std::size_t>(jv) * w + ju];
            if (!(read > 0.0) || shadow[p]) {
                out[p] = 0.0f;
                continue;
            }
            const double axial = std::min(theta[p], cap_axial);
            const double sigma_z = 0.0012 + 0.0019 * (read - 0.4) * (read - 0.4) +
                                   0.0001 / std::sqrt(read) * axial * axial / ((kPi / 2 - axial) * (kPi / 2 - axial));
            double z = read + random.normal(2) * sigma_z;
            // disparity resolved to `step` at the reference focal length (Khoshelham & Elberink)
            const double disparity = std::nearbyint(fb / std::max(z, 1e-3) / step) * step;
            z = fb / std::max(disparity, step);
            bool keep = z >= params.min_range_m && z <= params.max_range_m;
            keep = keep && random.uniform(3) >= grazing(theta[p], jump[p] != 0, params.grazing_start_deg,
                                                           params.grazing_end_deg);
            keep = keep && !(jump[p] && random.uniform(4) < params.edge_dropout);
            out[p] = keep ? static_cast<float>(z) : 0.0f;
        }
    }
}

MUTUALMOCAP_CLONES void apply_time_of_flight(const float* depth, const Intrinsics& k,
                                             const TimeOfFlightParams& params,
                                             std::uint64_t seed, float* out) {
    const int w = k.width, h = k.height;
    const std::size_t pixels = static_cast<std::size_t>(w) * h;
    thread_local std::vector<double> theta;  // see surface_angles: kept between calls
    thread_local std::vector<std::uint8_t> jump;
    theta.resize(pixels);
    jump.resize(pixels);
    surface_angles(depth, k, theta.data(), jump.data());
    for (int v = 0; v < h; ++v) {
        for (int u = 0; u < w; ++u) {
            const std::size_t p = static_cast<std::size_t>(v) * w + u;
            const double d = depth[p];
            if (!(d > 0.0)) {
                out[p] = 0.0f;
                continue;
            }
            const PixelRandom random(seed, p);
            double z = d + random.normal(0) * (params.noise_m + params.noise_per_m * d);
            if (jump[p] && random.uniform(1) < params.flying_pixels) {
                // a flying pixel: somewhere between this surface and the farthest neighbour's
                double other = 0.0;
                if (u > 0) other = std::max(other, static_cast<double>(depth[p - 1]));
                if (u + 1 < w) other = std::max(other, static_cast<double>(depth[p + 1]));
                if (v > 0) other = std::max(other, static_cast<double>(depth[p - w]));
                if (v + 1 < h) other = std::max(other, static_cast<double>(depth[p + w]));
                if (other > 0.0) z = d + random.uniform(2) * (other - d);
            }
            bool keep = z >= params.min_range_m && z <= params.max_range_m;
            keep = keep && random.uniform(3) >= grazing(theta[p], jump[p] != 0, params.grazing_start_deg,
                                                           params.grazing_end_deg);
            out[p] = keep ? static_cast<float>(z) : 0.0f;
        }
    }
}

}  // namespace mutualmocap
