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

// One image row of surface_angles: `inverse` and `depth` point at the padded row above it,
// `ray_x` at the padded column -1. Restrict pointers and selects only, so that it vectorises.
MUTUALMOCAP_CLONES void angle_row(const double* __restrict inverse, const double* __restrict depth,
                                  const double* __restrict ray_x, double ry_up, double ry,
                                  double ry_down, int w, int pw, double* __restrict theta,
                                  std::uint8_t* __restrict jump) {
    const double tau = kJumpInverseDepth;
    const double* up = inverse;
    const double* row = inverse + pw;
    const double* down = inverse + 2 * pw;
    const double* zu = depth;
    const double* z0 = depth + pw;
    const double* zd = depth + 2 * pw;
    for (int u = 0; u < w; ++u) {
        // Jumps: a bend of 1/depth across the pixel, or, with one side missing, a step (which
        // any slanted surface has, so it must be five times larger).
        const double c = row[u];
        const double l = row[u - 1], r = row[u + 1], t = up[u], b = down[u];
        const int has_l = static_cast<int>(l > 0.0), has_r = static_cast<int>(r > 0.0);
        const int has_t = static_cast<int>(t > 0.0), has_b = static_cast<int>(b > 0.0);
        const double step_x = has_l ? std::fabs(c - l) : std::fabs(r - c);
        const double step_y = has_t ? std::fabs(c - t) : std::fabs(b - c);
        const int jump_x = (has_l & has_r) ? static_cast<int>(std::fabs(r - 2.0 * c + l) > tau)
                                           : ((has_l | has_r) & static_cast<int>(step_x > 5.0 * tau));
        const int jump_y = (has_t & has_b) ? static_cast<int>(std::fabs(b - 2.0 * c + t) > tau)
                                           : ((has_t | has_b) & static_cast<int>(step_y > 5.0 * tau));
        const int is_jump = (jump_x | jump_y) & static_cast<int>(c > 0.0);
        jump[u] = static_cast<std::uint8_t>(is_jump);
        // Normals from central differences of the back-projected points.
        const double zl = z0[u - 1], zr = z0[u + 1], zt = zu[u], zb = zd[u], zc = z0[u];
        const double ax = ray_x[u + 2] * zr - ray_x[u] * zl, ay = ry * (zr - zl), az = zr - zl;
        const double bx = ray_x[u + 1] * (zb - zt), by = ry_down * zb - ry_up * zt, bz = zb - zt;
        const double nx = ay * bz - az * by, ny = az * bx - ax * bz, nz = ax * by - ay * bx;
        const double rx = ray_x[u + 1];
        const double norm = std::sqrt((nx * nx + ny * ny + nz * nz) * (rx * rx + ry * ry + 1.0));
        const double cosine = std::fabs(nx * rx + ny * ry + nz) / (norm > 0.0 ? norm : 1.0);
        const double angle = fast_acos(std::min(std::max(cosine, 0.0), 1.0));
        const int missing = static_cast<int>(zc <= 0.0) | static_cast<int>(zl <= 0.0) |
                            static_cast<int>(zr <= 0.0) | static_cast<int>(zt <= 0.0) |
                            static_cast<int>(zb <= 0.0) | is_jump | static_cast<int>(norm <= 0.0);
        theta[u] = missing ? kPi / 2 : angle;
    }
}

// One output row of the structured-light model; restrict pointers and selects, so that it
// vectorises (the jittered read is a gather).
MUTUALMOCAP_CLONES void structured_light_row(const float* __restrict depth,
                                             const double* __restrict theta,
                                             const std::uint8_t* __restrict jump,
                                             const std::uint8_t* __restrict shadow, int v, int w,
                                             int h, const StructuredLightParams params,
                                             std::uint64_t seed, float* __restrict out) {
    const double fb = params.reference_focal_px * std::fabs(params.projector_offset_m);
    const double step = params.disparity_step_px;
    const double cap_lateral = 80.0 * kPi / 180.0, cap_axial = 89.0 * kPi / 180.0;
    const double graze_scale = 180.0 / kPi / (params.grazing_end_deg - params.grazing_start_deg);
    const double graze_start = params.grazing_start_deg / (params.grazing_end_deg - params.grazing_start_deg);
    for (int u = 0; u < w; ++u) {
        const std::uint64_t p = static_cast<std::uint64_t>(v) * static_cast<std::uint64_t>(w) + u;
        const PixelRandom random(seed, p);
        // lateral noise: the depth read at a jittered position (Nguyen et al. 2012)
        const double lateral = std::min(theta[u], cap_lateral);
        const double sigma_px = 0.8 + 0.035 * lateral / (kPi / 2 - lateral);
        const double su = std::floor(u + random.normal(0) * sigma_px + 0.5);
        const double sv = std::floor(v + random.normal(1) * sigma_px + 0.5);
        const int ju = static_cast<int>(std::min(std::max(su, 0.0), w - 1.0));
        const int jv = static_cast<int>(std::min(std::max(sv, 0.0), h - 1.0));
        const double read = depth[jv * w + ju];
        const double safe = read > 0.0 ? read : 1.0;
        const double axial = std::min(theta[u], cap_axial);
        const double sigma_z = 0.0012 + 0.0019 * (safe - 0.4) * (safe - 0.4) +
                               0.0001 / std::sqrt(safe) * axial * axial /
                                   ((kPi / 2 - axial) * (kPi / 2 - axial));
        const double noisy = safe + random.normal(2) * sigma_z;
        // disparity resolved to `step` at the reference focal length (Khoshelham & Elberink)
        const double disparity = std::nearbyint(fb / std::max(noisy, 1e-3) / step) * step;
        const double z = fb / std::max(disparity, step);
        const double graze = jump[u] ? 0.0 : std::min(std::max(theta[u] * graze_scale - graze_start, 0.0), 1.0);
        const int keep = static_cast<int>(read > 0.0) & static_cast<int>(shadow[u] == 0) &
                         static_cast<int>(z >= params.min_range_m) & static_cast<int>(z <= params.max_range_m) &
                         static_cast<int>(random.uniform(3) >= graze) &
                         (static_cast<int>(jump[u] == 0) | static_cast<int>(random.uniform(4) >= params.edge_dropout));
        out[u] = keep ? static_cast<float>(z) : 0.0f;
    }
}

}  // namespace

MUTUALMOCAP_CLONES void surface_angles(const float* depth, const Intrinsics& k, double* theta,
                                       std::uint8_t* jump) {
    const int w = k.width, h = k.height, pw = w + 2;
    // Images padded by one pixel, so that every pixel has four neighbours in memory and the
    // loops below run without branches (they vectorise): 1/depth with 0 (no depth) beyond the
    // image, and depth with the edge repeated (one-sided differences at the border). Kept per
    // thread between calls: freeing them returns the pages, and faulting them back in cost as
    // much as the work.
    thread_local std::vector<double> inverse, edge_depth, ray_x, ray_y;
    inverse.assign(static_cast<std::size_t>(h + 2) * pw, 0.0);
    edge_depth.resize(inverse.size());
    ray_x.resize(static_cast<std::size_t>(pw));
    ray_y.resize(static_cast<std::size_t>(h + 2));
    for (int vv = 0; vv < h + 2; ++vv) {
        const int v = std::clamp(vv - 1, 0, h - 1);
        for (int uu = 0; uu < pw; ++uu) {
            const int u = std::clamp(uu - 1, 0, w - 1);
            const double z = depth[static_cast<std::size_t>(v) * w + u];
            edge_depth[static_cast<std::size_t>(vv) * pw + uu] = z;
            const bool inside = vv == v + 1 && uu == u + 1;
            if (inside && z > 0.0) inverse[static_cast<std::size_t>(vv) * pw + uu] = 1.0 / z;
        }
        ray_y[vv] = (vv - 1 - k.cy) / k.fy;
    }
    for (int uu = 0; uu < pw; ++uu) ray_x[uu] = (uu - 1 - k.cx) / k.fx;
    for (int v = 0; v < h; ++v) {
        const std::size_t top = static_cast<std::size_t>(v) * pw + 1;
        angle_row(inverse.data() + top, edge_depth.data() + top, ray_x.data(), ray_y[v], ray_y[v + 1],
                  ray_y[v + 2], w, pw, theta + static_cast<std::size_t>(v) * w,
                  jump + static_cast<std::size_t>(v) * w);
    }
    // One-pixel-wide images have no differences to take: every pixel counts as an edge.
    if (w == 1 || h == 1) std::fill(theta, theta + static_cast<std::size_t>(w) * h, kPi / 2);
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
    for (int v = 0; v < h; ++v) {
        const std::size_t row = static_cast<std::size_t>(v) * w;
        structured_light_row(depth, theta.data() + row, jump.data() + row, shadow.data() + row, v, w, h,
                             params, seed, out + row);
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
