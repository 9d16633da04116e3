#include "mutualmocap/depth_corrector.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "mutualmocap/thread_pool.hpp"

namespace mutualmocap {

FillMode parse_fill_mode(const std::string& name) {
    if (name == "splat") return FillMode::kSplat;
    if (name == "mesh") return FillMode::kMesh;
    throw std::invalid_argument("fill: expected \"splat\" or \"mesh\", got \"" + name + "\"");
}

struct DepthCorrector::Frame {
    DepthImage depth;
    const std::uint8_t* colour = nullptr;
    // The vertex map of docs/correction.md, step 1, in float32.
    float h[9];
    float e[3];
    float* depth_out = nullptr;
    std::uint8_t* colour_out = nullptr;
    float threshold_m = 0.0f;
};

namespace {

constexpr int kSubpixelBits = 8;
constexpr std::int32_t kSubpixel = 1 << kSubpixelBits;
constexpr float kInfinity = std::numeric_limits<float>::infinity();

// floor(a / 2^8) for negative a too (arithmetic shift, as GCC, Clang and MSVC implement it).
inline std::int64_t floor_pixel(std::int64_t fixed) { return fixed >> kSubpixelBits; }
inline std::int64_t ceil_pixel(std::int64_t fixed) {
    return (fixed + kSubpixel - 1) >> kSubpixelBits;
}

struct Vertex {
    std::int64_t x, y;
    float z, inv_z;
    const std::uint8_t* colour;
};

// The top-left rule: an edge i->j of a triangle with positive area owns the pixels lying exactly
// on it if it is a top edge (horizontal, going right) or a left edge (going up).
inline std::int64_t edge_bias(const Vertex& i, const Vertex& j) {
    const bool top = (j.y == i.y) && (j.x > i.x);
    const bool left = j.y < i.y;
    return (top || left) ? 0 : -1;
}

inline std::int64_t edge_function(const Vertex& i, const Vertex& j, std::int64_t px,
                                  std::int64_t py) {
    return (j.x - i.x) * (py - i.y) - (j.y - i.y) * (px - i.x);
}

template <bool kColour>
inline void store(float z, const std::uint8_t* colour, std::int64_t pixel, float* depth_out,
                  std::uint8_t* colour_out) {
    if (z < depth_out[pixel]) {
        depth_out[pixel] = z;
        if constexpr (kColour) {
            colour_out[3 * pixel + 0] = colour[0];
            colour_out[3 * pixel + 1] = colour[1];
            colour_out[3 * pixel + 2] = colour[2];
        }
    }
}

// Rasterises one triangle into columns [x_begin, x_end) and rows [y_begin, y_end) of the base
// image (docs/correction.md, step 2b).
template <bool kColour>
void draw_triangle(Vertex p0, Vertex p1, Vertex p2, int width, std::int64_t x_begin,
                   std::int64_t x_end, std::int64_t y_begin, std::int64_t y_end,
                   float* depth_out, std::uint8_t* colour_out) {
    std::int64_t area = (p1.x - p0.x) * (p2.y - p0.y) - (p1.y - p0.y) * (p2.x - p0.x);
    if (area == 0) return;
    if (area < 0) {
        std::swap(p1, p2);
        area = -area;
    }
    const std::int64_t x0 = std::max(x_begin, ceil_pixel(std::min({p0.x, p1.x, p2.x})));
    const std::int64_t x1 = std::min(x_end - 1, floor_pixel(std::max({p0.x, p1.x, p2.x})));
    const std::int64_t y0 = std::max(y_begin, ceil_pixel(std::min({p0.y, p1.y, p2.y})));
    const std::int64_t y1 = std::min(y_end - 1, floor_pixel(std::max({p0.y, p1.y, p2.y})));
    if (x0 > x1 || y0 > y1) return;
    const std::int64_t bias12 = edge_bias(p1, p2);
    const std::int64_t bias20 = edge_bias(p2, p0);
    const std::int64_t bias01 = edge_bias(p0, p1);
    const float area_f = static_cast<float>(area);
    for (std::int64_t y = y0; y <= y1; ++y) {
        const std::int64_t py = y << kSubpixelBits;
        for (std::int64_t x = x0; x <= x1; ++x) {
            const std::int64_t px = x << kSubpixelBits;
            const std::int64_t w0 = edge_function(p1, p2, px, py);
            const std::int64_t w1 = edge_function(p2, p0, px, py);
            const std::int64_t w2 = edge_function(p0, p1, px, py);
            if (w0 + bias12 < 0 || w1 + bias20 < 0 || w2 + bias01 < 0) continue;
            const std::int64_t pixel = y * width + x;
            // At a vertex the depth is the vertex's own, exactly (an identity pose is lossless).
            if (w1 == 0 && w2 == 0) {
                store<kColour>(p0.z, p0.colour, pixel, depth_out, colour_out);
                continue;
            }
            if (w0 == 0 && w2 == 0) {
                store<kColour>(p1.z, p1.colour, pixel, depth_out, colour_out);
                continue;
            }
            if (w0 == 0 && w1 == 0) {
                store<kColour>(p2.z, p2.colour, pixel, depth_out, colour_out);
                continue;
            }
            const float q0 = static_cast<float>(w0) * p0.inv_z;
            const float q1 = static_cast<float>(w1) * p1.inv_z;
            const float q2 = static_cast<float>(w2) * p2.inv_z;
            const float q = q0 + q1 + q2;
            const float z = area_f / q;
            if (z < depth_out[pixel]) {
                depth_out[pixel] = z;
                if constexpr (kColour) {
                    const float scale = 1.0f / q;
                    for (int c = 0; c < 3; ++c) {
                        const float mixed = (q0 * p0.colour[c] + q1 * p1.colour[c] +
                                             q2 * p2.colour[c]) * scale;
                        colour_out[3 * pixel + c] =
                            static_cast<std::uint8_t>(std::min(255.0f, mixed + 0.5f));
                    }
                }
            }
        }
    }
}

inline bool within(float a, float b, float threshold) { return std::fabs(a - b) <= threshold; }

}  // namespace

DepthCorrector::DepthCorrector(const Intrinsics& camera, const Intrinsics& base, FillMode fill,
                               double threshold_m, int threads)
    : camera_(camera), base_(base), fill_(fill), threshold_m_(threshold_m) {
    camera_.validate("intrinsics");
    base_.validate("out_intrinsics");
    if (!std::isfinite(threshold_m) || !(threshold_m > 0.0) || threshold_m > 1000.0) {
        std::ostringstream msg;
        msg << "fill_threshold_m: expected a finite depth difference in (0, 1000] metres, got "
            << threshold_m;
        throw std::invalid_argument(msg.str());
    }
    if (threads < 1 || threads > 64) {
        throw std::invalid_argument("threads: expected a thread count in [1, 64], got " +
                                    std::to_string(threads));
    }
    pool_ = std::make_unique<ThreadPool>(threads);
    const std::size_t pixels = static_cast<std::size_t>(camera_.width) * camera_.height;
    x_fixed_.resize(pixels);
    y_fixed_.resize(pixels);
    z_base_.resize(pixels);
    inv_z_base_.resize(pixels);
    z_camera_.resize(pixels);
    drawable_.resize(pixels);
    blocks_per_row_ = (camera_.width + kBlockColumns - 1) / kBlockColumns;
    block_row_min_.resize(static_cast<std::size_t>(blocks_per_row_) * camera_.height);
    block_row_max_.resize(block_row_min_.size());
}

DepthCorrector::~DepthCorrector() = default;

int DepthCorrector::threads() const { return pool_->threads(); }

void DepthCorrector::correct(const DepthImage& depth, const ColourImage& colour,
                             const Matrix4& camera_from_base, float* depth_out,
                             std::uint8_t* colour_out) {
    std::unique_lock<std::mutex> busy(busy_, std::try_to_lock);
    if (!busy.owns_lock()) {
        throw std::logic_error(
            "DepthCorrector.correct: already running in another thread; use one corrector per "
            "thread");
    }
    if ((depth.metres == nullptr) == (depth.units == nullptr)) {
        throw std::invalid_argument("depth: expected exactly one of metres or units data");
    }
    if (depth.width != camera_.width || depth.height != camera_.height) {
        std::ostringstream msg;
        msg << "depth: expected shape (" << camera_.height << ", " << camera_.width
            << ") to match intrinsics, got (" << depth.height << ", " << depth.width << ")";
        throw std::invalid_argument(msg.str());
    }
    if (depth.units != nullptr &&
        (!std::isfinite(depth.units_to_m) || !(depth.units_to_m > 0.0) || depth.units_to_m > 1.0)) {
        std::ostringstream msg;
        msg << "depth_scale_m: expected metres per depth unit in (0, 1], got " << depth.units_to_m;
        throw std::invalid_argument(msg.str());
    }
    if (colour.data != nullptr &&
        (colour.width != camera_.width || colour.height != camera_.height)) {
        std::ostringstream msg;
        msg << "rgb: expected shape (" << camera_.height << ", " << camera_.width
            << ", 3) to match the depth image, got (" << colour.height << ", " << colour.width
            << ", 3)";
        throw std::invalid_argument(msg.str());
    }
    if (depth_out == nullptr) throw std::invalid_argument("out: expected an output buffer");
    validate_rigid(camera_from_base, "camera_from_base");

    // Step 1's map, with H = K_out (R - I) K_in^-1 + K_out K_in^-1 so that an identity pose
    // gives H = I exactly (docs/correction.md).
    const Matrix4 base_from_camera = invert_rigid(camera_from_base);
    const double kin_inv[9] = {1.0 / camera_.fx, 0.0, -camera_.cx / camera_.fx,
                               0.0, 1.0 / camera_.fy, -camera_.cy / camera_.fy,
                               0.0, 0.0, 1.0};
    const double kout[9] = {base_.fx, 0.0, base_.cx, 0.0, base_.fy, base_.cy, 0.0, 0.0, 1.0};
    const double sx = base_.fx / camera_.fx;
    const double sy = base_.fy / camera_.fy;
    const double kout_kin_inv[9] = {sx, 0.0, base_.cx - camera_.cx * sx,
                                    0.0, sy, base_.cy - camera_.cy * sy,
                                    0.0, 0.0, 1.0};
    double rotation_minus_identity[9];
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            rotation_minus_identity[3 * i + j] = base_from_camera[4 * i + j] - (i == j ? 1.0 : 0.0);
        }
    }
    double kout_r[9];
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            double s = 0.0;
            for (int k = 0; k < 3; ++k) s += kout[3 * i + k] * rotation_minus_identity[3 * k + j];
            kout_r[3 * i + j] = s;
        }
    }
    Frame frame;
    frame.depth = depth;
    frame.colour = (colour.data != nullptr && colour_out != nullptr) ? colour.data : nullptr;
    frame.depth_out = depth_out;
    frame.colour_out = frame.colour != nullptr ? colour_out : nullptr;
    frame.threshold_m = static_cast<float>(threshold_m_) + kThresholdAllowanceM;
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            double s = kout_kin_inv[3 * i + j];
            for (int k = 0; k < 3; ++k) s += kout_r[3 * i + k] * kin_inv[3 * k + j];
            frame.h[3 * i + j] = static_cast<float>(s);
        }
        double t = 0.0;
        for (int k = 0; k < 3; ++k) t += kout[3 * i + k] * base_from_camera[4 * k + 3];
        frame.e[i] = static_cast<float>(t);
    }

    const int threads = pool_->threads();
    const int height = camera_.height;
    const int transform_tasks = std::min(height, threads == 1 ? 1 : 4 * threads);
    first_bad_pixel_.assign(static_cast<std::size_t>(transform_tasks), -1);
    pool_->run(transform_tasks, [&](int task) {
        const int begin = static_cast<int>(static_cast<std::int64_t>(height) * task / transform_tasks);
        const int end = static_cast<int>(static_cast<std::int64_t>(height) * (task + 1) / transform_tasks);
        first_bad_pixel_[task] = transform_rows(frame, begin, end);
    });
    for (const std::int64_t bad : first_bad_pixel_) {
        if (bad >= 0) {
            const float value = depth.metres[bad];
            std::ostringstream msg;
            msg << "depth: expected finite, non-negative metres (0 = no measurement), got "
                << value << " at row " << bad / camera_.width << ", column "
                << bad % camera_.width;
            throw std::invalid_argument(msg.str());
        }
    }

    const int bands = threads;
    const int base_height = base_.height;
    pool_->run(bands, [&](int band) {
        const int begin = static_cast<int>(static_cast<std::int64_t>(base_height) * band / bands);
        const int end = static_cast<int>(static_cast<std::int64_t>(base_height) * (band + 1) / bands);
        const bool mesh = fill_ == FillMode::kMesh;
        const bool with_colour = frame.colour != nullptr;
        if (mesh && with_colour) draw_band<true, true>(frame, begin, end);
        else if (mesh) draw_band<true, false>(frame, begin, end);
        else if (with_colour) draw_band<false, true>(frame, begin, end);
        else draw_band<false, false>(frame, begin, end);
    });
}

// Step 1 for rows [row_begin, row_end): vertices, and the base rows each block reaches.
// Returns the index of the first bad input value (NaN, inf, < 0), or -1.
std::int64_t DepthCorrector::transform_rows(const Frame& f, int row_begin, int row_end) {
    const int width = camera_.width;
    const float guard_low = -static_cast<float>(kGuardBandPx);
    const float guard_x = static_cast<float>(base_.width + kGuardBandPx);
    const float guard_y = static_cast<float>(base_.height + kGuardBandPx);
    // Fixed point by truncation of a positive value: guard_low <= u keeps it positive.
    const float offset = static_cast<float>(kGuardBandPx * kSubpixel) + 0.5f;
    const std::int32_t offset_int = kGuardBandPx * kSubpixel;
    const float units_to_m = static_cast<float>(f.depth.units_to_m);
    for (int v = row_begin; v < row_end; ++v) {
        const float vf = static_cast<float>(v);
        const float row0 = f.h[1] * vf + f.h[2];
        const float row1 = f.h[4] * vf + f.h[5];
        const float row2 = f.h[7] * vf + f.h[8];
        const std::int64_t row_start = static_cast<std::int64_t>(v) * width;
        float* z_camera = z_camera_.data() + row_start;
        if (f.depth.metres != nullptr) {
            const float* in = f.depth.metres + row_start;
            for (int u = 0; u < width; ++u) z_camera[u] = in[u];
        } else {
            const std::uint16_t* in = f.depth.units + row_start;
            for (int u = 0; u < width; ++u) z_camera[u] = static_cast<float>(in[u]) * units_to_m;
        }
        std::int32_t* xs = x_fixed_.data() + row_start;
        std::int32_t* ys = y_fixed_.data() + row_start;
        float* zs = z_base_.data() + row_start;
        float* izs = inv_z_base_.data() + row_start;
        std::uint8_t* drawable = drawable_.data() + row_start;
        bool any_bad = false;
        for (int u = 0; u < width; ++u) {
            const float d = z_camera[u];
            // NaN fails both tests; +inf fails the second.
            const bool bad = !(d >= 0.0f) || !(d <= std::numeric_limits<float>::max());
            const bool has_depth = d > 0.0f && !bad;
            const float ds = has_depth ? d : 1.0f;
            const float uf = static_cast<float>(u);
            const float h0 = f.h[0] * uf + row0;
            const float h1 = f.h[3] * uf + row1;
            const float h2 = f.h[6] * uf + row2;
            const float inv_d = 1.0f / ds;
            const float den = h2 + f.e[2] * inv_d;
            const float z = ds * h2 + f.e[2];
            const float inv_den = 1.0f / den;
            const float x = (h0 + f.e[0] * inv_d) * inv_den;
            const float y = (h1 + f.e[1] * inv_d) * inv_den;
            const bool ok = has_depth && z >= kNearM && x >= guard_low && x <= guard_x &&
                            y >= guard_low && y <= guard_y;
            const float xc = ok ? x : 0.0f;
            const float yc = ok ? y : 0.0f;
            xs[u] = static_cast<std::int32_t>(xc * kSubpixel + offset) - offset_int;
            ys[u] = static_cast<std::int32_t>(yc * kSubpixel + offset) - offset_int;
            zs[u] = z;
            izs[u] = inv_d * inv_den;
            drawable[u] = ok ? 1 : 0;
            any_bad |= bad;
            if (!has_depth) z_camera[u] = 0.0f;
        }
        if (any_bad) {
            for (int u = 0; u < width; ++u) {
                const float d = f.depth.metres[row_start + u];
                if (!(d >= 0.0f) || !(d <= std::numeric_limits<float>::max())) return row_start + u;
            }
        }
        // The base rows reached by each block's vertices, one column of the next block included
        // (the block's last quads use it), rounded outwards.
        for (int block = 0; block < blocks_per_row_; ++block) {
            const int begin = block * kBlockColumns;
            const int end = std::min(width, begin + kBlockColumns + 1);
            std::int32_t low = INT_MAX;
            std::int32_t high = INT_MIN;
            for (int u = begin; u < end; ++u) {
                if (drawable[u]) {
                    low = std::min(low, ys[u]);
                    high = std::max(high, ys[u]);
                }
            }
            const std::size_t slot = static_cast<std::size_t>(v) * blocks_per_row_ + block;
            if (low > high) {
                block_row_min_[slot] = INT_MAX;
                block_row_max_[slot] = INT_MIN;
            } else {
                block_row_min_[slot] = static_cast<std::int32_t>(floor_pixel(low));
                block_row_max_[slot] = static_cast<std::int32_t>(ceil_pixel(high));
            }
        }
    }
    return -1;
}

template <bool kMesh, bool kColour>
void DepthCorrector::draw_band(const Frame& f, int band_begin, int band_end) {
    const std::int64_t base_width = base_.width;
    float* depth_out = f.depth_out;
    std::fill(depth_out + band_begin * base_width, depth_out + band_end * base_width, kInfinity);
    if constexpr (kColour) {
        std::fill(f.colour_out + 3 * band_begin * base_width,
                  f.colour_out + 3 * band_end * base_width, std::uint8_t{0});
    }
    const int height = camera_.height;
    for (int row = 0; row < height; ++row) {
        for (int block = 0; block < blocks_per_row_; ++block) {
            const std::size_t slot = static_cast<std::size_t>(row) * blocks_per_row_ + block;
            std::int32_t low = block_row_min_[slot];
            std::int32_t high = block_row_max_[slot];
            if (kMesh && row + 1 < height) {
                low = std::min(low, block_row_min_[slot + blocks_per_row_]);
                high = std::max(high, block_row_max_[slot + blocks_per_row_]);
            }
            if (high < band_begin || low >= band_end) continue;
            draw_block<kMesh, kColour>(f, row, block, band_begin, band_end);
        }
    }
    for (std::int64_t p = band_begin * base_width; p < band_end * base_width; ++p) {
        if (depth_out[p] == kInfinity) depth_out[p] = 0.0f;
    }
}

template <bool kMesh, bool kColour>
void DepthCorrector::draw_block(const Frame& f, int row, int block, int band_begin,
                                int band_end) {
    const int width = camera_.width;
    const int base_width = base_.width;
    const int column_begin = block * kBlockColumns;
    const int column_end = std::min(width, column_begin + kBlockColumns);
    const std::int64_t row_start = static_cast<std::int64_t>(row) * width;
    const std::int32_t* xs = x_fixed_.data();
    const std::int32_t* ys = y_fixed_.data();
    const float* zs = z_base_.data();
    const std::uint8_t* drawable = drawable_.data();
    float* depth_out = f.depth_out;
    std::uint8_t* colour_out = f.colour_out;

    // Step 2a: points, to their nearest pixel.
    for (int u = column_begin; u < column_end; ++u) {
        const std::int64_t i = row_start + u;
        if (!drawable[i]) continue;
        const std::int64_t x = floor_pixel(xs[i] + kSubpixel / 2);
        const std::int64_t y = floor_pixel(ys[i] + kSubpixel / 2);
        if (x < 0 || x >= base_width || y < band_begin || y >= band_end) continue;
        store<kColour>(zs[i], kColour ? f.colour + 3 * i : nullptr, y * base_width + x,
                       depth_out, colour_out);
    }
    if constexpr (!kMesh) return;
    if (row + 1 >= camera_.height) return;

    // Step 2b: the quads whose top-left corner is in this block.
    const float* z_camera = z_camera_.data();
    const float* inv_zs = inv_z_base_.data();
    const float th = f.threshold_m;
    const int quad_end = std::min(column_end, width - 1);
    for (int u = column_begin; u < quad_end; ++u) {
        const std::int64_t a = row_start + u;
        const std::int64_t b = a + 1;
        const std::int64_t c = a + width;
        const std::int64_t d = c + 1;
        // a-d is an edge of both triangles.
        if (!drawable[a] || !drawable[d]) continue;
        const float za = z_camera[a], zb = z_camera[b], zc = z_camera[c], zd = z_camera[d];
        if (!within(za, zd, th)) continue;
        const bool paper_test = za > 0.0f && zb > 0.0f && zc > 0.0f && zd > 0.0f;
        if (paper_test && !within(zb, zc, th)) continue;
        const bool draw1 = drawable[b] && within(za, zb, th) && within(zb, zd, th);
        const bool draw2 = drawable[c] && within(zd, zc, th) && within(zc, za, th);
        if (!draw1 && !draw2) continue;
        // Quick rejection: the bounding box of the drawn corners holds no pixel centre of the band.
        std::int64_t min_x = std::min(xs[a], xs[d]), max_x = std::max(xs[a], xs[d]);
        std::int64_t min_y = std::min(ys[a], ys[d]), max_y = std::max(ys[a], ys[d]);
        if (draw1) {
            min_x = std::min<std::int64_t>(min_x, xs[b]);
            max_x = std::max<std::int64_t>(max_x, xs[b]);
            min_y = std::min<std::int64_t>(min_y, ys[b]);
            max_y = std::max<std::int64_t>(max_y, ys[b]);
        }
        if (draw2) {
            min_x = std::min<std::int64_t>(min_x, xs[c]);
            max_x = std::max<std::int64_t>(max_x, xs[c]);
            min_y = std::min<std::int64_t>(min_y, ys[c]);
            max_y = std::max<std::int64_t>(max_y, ys[c]);
        }
        const std::int64_t x0 = std::max<std::int64_t>(0, ceil_pixel(min_x));
        const std::int64_t x1 = std::min<std::int64_t>(base_width - 1, floor_pixel(max_x));
        const std::int64_t y0 = std::max<std::int64_t>(band_begin, ceil_pixel(min_y));
        const std::int64_t y1 = std::min<std::int64_t>(band_end - 1, floor_pixel(max_y));
        if (x0 > x1 || y0 > y1) continue;
        auto vertex = [&](std::int64_t i) {
            return Vertex{xs[i], ys[i], zs[i], inv_zs[i], kColour ? f.colour + 3 * i : nullptr};
        };
        const Vertex va = vertex(a), vd = vertex(d);
        if (draw1) {
            draw_triangle<kColour>(va, vertex(b), vd, base_width, x0, x1 + 1, y0, y1 + 1,
                                   depth_out, colour_out);
        }
        if (draw2) {
            draw_triangle<kColour>(va, vd, vertex(c), base_width, x0, x1 + 1, y0, y1 + 1,
                                   depth_out, colour_out);
        }
    }
}

}  // namespace mutualmocap
