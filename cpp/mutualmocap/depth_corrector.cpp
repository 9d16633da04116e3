#include "mutualmocap/depth_corrector.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <type_traits>

#include "mutualmocap/cpu_dispatch.hpp"
#include "mutualmocap/thread_pool.hpp"

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#include <immintrin.h>
#define MUTUALMOCAP_AVX512_SCATTER 1
#define MUTUALMOCAP_AVX2_KERNELS 1
#endif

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
    int stores = 0;           // transform_row's store set (kStoreX, kStoreY, kStoreMesh)
    bool spans = true;        // block spans computed (else every block counts as reaching every band)
    bool quad_flags = false;  // the rotation path's quad depth tests computed with the vertices
    // The rotation path on one thread without colour: each row's points go into the output
    // (the points' z-buffer until the pixel kernel runs) as soon as the row is mapped, from a
    // one-row scratch, instead of through two image-sized arrays read back later (after a
    // tracker has run, those come from memory).
    bool points_with_rows = false;
};

struct DepthCorrector::RotationMap {
    float g[9];          // RotationInputs::g
    double g_double[9];  // the same in float64 (grid_columns)
    float hz[3];         // RotationInputs::hz
};

namespace {

constexpr int kSubpixelBits = 8;
constexpr std::int32_t kSubpixel = 1 << kSubpixelBits;
constexpr float kInfinity = std::numeric_limits<float>::infinity();
constexpr float kFloatMax = std::numeric_limits<float>::max();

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
    // Positive orientation by swapping P1 and P2; the depth sums below still add the terms in
    // the original vertex order, as the vectorised window kernel does, so both agree exactly.
    const bool swapped = area < 0;
    if (swapped) {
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
            const float q = swapped ? q0 + q2 + q1 : q0 + q1 + q2;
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

// Whether any of n float32 metres is NaN, infinite or negative: branch-free, so that it
// vectorises (NaN fails both comparisons; +inf fails the second).
MUTUALMOCAP_CLONES int any_bad_depth(const float* __restrict in, std::int64_t n) {
    int any_bad = 0;
    for (std::int64_t p = 0; p < n; ++p) {
        const float d = in[p];
        any_bad |= static_cast<int>(!(d >= 0.0f)) | static_cast<int>(!(d <= kFloatMax));
    }
    return any_bad;
}

// The first such pixel, -1 if none: the scalar search only once one is known to be there.
std::int64_t first_bad_depth(const float* in, std::int64_t n) {
    if (!any_bad_depth(in, n)) return -1;
    for (std::int64_t p = 0; p < n; ++p) {
        if (!(in[p] >= 0.0f) || !(in[p] <= kFloatMax)) return p;
    }
    return -1;
}

// The identity frame's copy (DepthCorrector::copy_identity): out = in where in >= kNearM, else
// 0.
MUTUALMOCAP_CLONES void copy_near_cut(const float* __restrict in, float* __restrict out,
                                      std::int64_t n) {
    for (std::int64_t p = 0; p < n; ++p) out[p] = in[p] >= DepthCorrector::kNearM ? in[p] : 0.0f;
}

// The per-pixel part of step 1 for one row (docs/correction.md). Restrict pointers and
// branch-free code (bitwise & and |, selects) so that it vectorises.

struct RowMap {
    float h00, h10, h20, e0, e1, e2, guard_x, guard_y;
    int base_width, base_height;
};

// What a frame's vertex map stores besides z', the projectable flags and each point's pixel:
// the fixed-point x (the general mesh path's triangles), the fixed-point y (those triangles and
// the block spans), and 1/z' with the input depth (the mesh paths' triangles and depth tests).
constexpr int kStoreX = 1;
constexpr int kStoreY = 2;
constexpr int kStoreMesh = 4;

template <typename Depth, int kStores>
MUTUALMOCAP_ALWAYS_INLINE bool transform_row(
    const Depth* __restrict in, float units_to_m, float* __restrict z_camera,
    std::int32_t* __restrict xs, std::int32_t* __restrict ys, float* __restrict zs,
    float* __restrict izs, std::uint8_t* __restrict drawable, std::int32_t* __restrict targets,
    int width, const RowMap map, float row0, float row1, float row2) {
    const float guard_low = -static_cast<float>(DepthCorrector::kGuardBandPx);
    const float h00 = map.h00, h10 = map.h10, h20 = map.h20;
    const float e0 = map.e0, e1 = map.e1, e2 = map.e2;
    const float guard_x = map.guard_x, guard_y = map.guard_y;
    const float near_m = DepthCorrector::kNearM;
    int any_bad = 0;
    for (int u = 0; u < width; ++u) {
        float d;
        if constexpr (std::is_same_v<Depth, float>) {
            d = in[u];
        } else {
            d = static_cast<float>(in[u]) * units_to_m;
        }
        // NaN fails both comparisons; +inf fails the second.
        const int bad = static_cast<int>(!(d >= 0.0f)) | static_cast<int>(!(d <= kFloatMax));
        const int has_depth = static_cast<int>(d > 0.0f) & (bad ^ 1);
        const float ds = has_depth ? d : 1.0f;
        const float uf = static_cast<float>(u);
        const float h0 = h00 * uf + row0;
        const float h1 = h10 * uf + row1;
        const float h2 = h20 * uf + row2;
        const float inv_d = 1.0f / ds;
        const float den = h2 + e2 * inv_d;
        const float z = ds * h2 + e2;
        const float inv_den = 1.0f / den;
        const float x = (h0 + e0 * inv_d) * inv_den;
        const float y = (h1 + e1 * inv_d) * inv_den;
        const int ok = has_depth & static_cast<int>(z >= near_m) &
                       static_cast<int>(x >= guard_low) & static_cast<int>(x <= guard_x) &
                       static_cast<int>(y >= guard_low) & static_cast<int>(y <= guard_y);
        const float xc = ok ? x : 0.0f;
        const float yc = ok ? y : 0.0f;
        // 256·x is exact in float32 and so is + 0.5 while |x| < 2^15 (the guard band keeps it
        // under 16384 + 4096), so this is round-half-up of the exact value.
        const std::int32_t fixed_x = static_cast<std::int32_t>(std::floor(xc * kSubpixel + 0.5f));
        const std::int32_t fixed_y = static_cast<std::int32_t>(std::floor(yc * kSubpixel + 0.5f));
        // Step 2a: the point's nearest pixel, -1 if it draws none.
        const std::int32_t px = (fixed_x + kSubpixel / 2) >> kSubpixelBits;
        const std::int32_t py = (fixed_y + kSubpixel / 2) >> kSubpixelBits;
        const int inside = ok & static_cast<int>(px >= 0) & static_cast<int>(px < map.base_width) &
                           static_cast<int>(py >= 0) & static_cast<int>(py < map.base_height);
        targets[u] = inside ? py * map.base_width + px : -1;
        if constexpr ((kStores & kStoreX) != 0) xs[u] = fixed_x;
        if constexpr ((kStores & kStoreY) != 0) ys[u] = fixed_y;
        zs[u] = z;
        drawable[u] = static_cast<std::uint8_t>(ok);
        if constexpr ((kStores & kStoreMesh) != 0) {
            izs[u] = inv_d * inv_den;
            z_camera[u] = has_depth ? d : 0.0f;
        }
        any_bad |= bad;
    }
    return any_bad != 0;
}

// The instantiations of the vertex map: float metres and uint16 units, each with the store
// sets that frames use (splat, rotation path, each with or without block spans; general mesh).
template <typename Depth>
MUTUALMOCAP_ALWAYS_INLINE bool transform_row_stores(
    int stores, const Depth* in, float units_to_m, float* z_camera, std::int32_t* xs,
    std::int32_t* ys, float* zs, float* izs, std::uint8_t* drawable, std::int32_t* targets,
    int width, const RowMap map, float row0, float row1, float row2) {
#define MUTUALMOCAP_TRANSFORM_ROW(kStores)                                                    \
    if (stores == (kStores)) {                                                                \
        return transform_row<Depth, (kStores)>(in, units_to_m, z_camera, xs, ys, zs, izs,     \
                                               drawable, targets, width, map, row0, row1,     \
                                               row2);                                         \
    }
    MUTUALMOCAP_TRANSFORM_ROW(0)
    MUTUALMOCAP_TRANSFORM_ROW(kStoreY)
    MUTUALMOCAP_TRANSFORM_ROW(kStoreMesh)
    MUTUALMOCAP_TRANSFORM_ROW(kStoreMesh | kStoreY)
#undef MUTUALMOCAP_TRANSFORM_ROW
    return transform_row<Depth, kStoreX | kStoreY | kStoreMesh>(
        in, units_to_m, z_camera, xs, ys, zs, izs, drawable, targets, width, map, row0, row1,
        row2);
}

MUTUALMOCAP_CLONES bool transform_row_metres(int stores, const float* in, float* z_camera,
                                             std::int32_t* xs, std::int32_t* ys, float* zs,
                                             float* izs, std::uint8_t* drawable,
                                             std::int32_t* targets, int width, const RowMap map,
                                             float row0, float row1, float row2) {
    return transform_row_stores(stores, in, 1.0f, z_camera, xs, ys, zs, izs, drawable, targets,
                                width, map, row0, row1, row2);
}

MUTUALMOCAP_CLONES bool transform_row_units(int stores, const std::uint16_t* in, float units_to_m,
                                            float* z_camera, std::int32_t* xs, std::int32_t* ys,
                                            float* zs, float* izs, std::uint8_t* drawable,
                                            std::int32_t* targets, int width, const RowMap map,
                                            float row0, float row1, float row2) {
    return transform_row_stores(stores, in, units_to_m, z_camera, xs, ys, zs, izs, drawable,
                                targets, width, map, row0, row1, row2);
}

// The smallest and largest fixed-point y of a block's drawable vertices, and their number.
// Unconditional loads and bit operations only, so that it vectorises.
MUTUALMOCAP_CLONES void block_span(const std::int32_t* __restrict ys,
                                   const std::uint8_t* __restrict drawable, int n,
                                   std::int32_t& low_out, std::int32_t& high_out,
                                   std::int32_t& count_out) {
    std::int32_t low = INT_MAX, high = INT_MIN, count = 0;
    for (int u = 0; u < n; ++u) {
        const std::int32_t y = ys[u];
        const std::int32_t on = drawable[u];
        const std::int32_t mask = -on;  // all ones for a drawable vertex (bit ops: no branch)
        low = std::min(low, (y & mask) | (INT_MAX & ~mask));
        high = std::max(high, (y & mask) | (INT_MIN & ~mask));
        count += on;
    }
    low_out = low;
    high_out = high;
    count_out = count;
}

// Points into a z-buffer, nearest wins: the scalar loop. Points outside [band_low, band_high)
// (-1: no pixel) come in long runs, as where a row has no depth, so the branch past them is
// well predicted; a branch-free form that stored them into a scratch cell chained each such
// point to the one before through that cell (1.25x slower on the paper experiment's frames).
inline void scatter_points_scalar(const float* zs, const std::int32_t* targets, int begin, int end,
                                  std::int32_t band_low, std::int32_t band_high,
                                  float* point_depth) {
    for (int k = begin; k < end; ++k) {
        const float z = zs[k];
        const std::int32_t pixel = targets[k];
        if (pixel < band_low || pixel >= band_high) continue;
        float* cell = point_depth + pixel;
        *cell = z < *cell ? z : *cell;
    }
}

#ifdef MUTUALMOCAP_AVX512_SCATTER
// The same, 16 points at a time: gather the cells, keep the nearer, scatter back. Two points of
// a group on one pixel would race in the scatter, so such groups (AVX-512 CD finds them) go to
// the scalar loop; groups run in order, so the result is the scalar loop's, bit for bit.
__attribute__((target("avx512f,avx512cd"))) void scatter_points_avx512(
    const float* zs, const std::int32_t* targets, int n, std::int32_t band_low,
    std::int32_t band_high, float* point_depth) {
    const __m512i low = _mm512_set1_epi32(band_low);
    const __m512i high = _mm512_set1_epi32(band_high);
    const __m512 infinity = _mm512_set1_ps(kInfinity);
    int k = 0;
    for (; k + 16 <= n; k += 16) {
        const __m512i pixel = _mm512_loadu_si512(targets + k);
        const __mmask16 active = static_cast<__mmask16>(
            _mm512_cmpge_epi32_mask(pixel, low) & _mm512_cmplt_epi32_mask(pixel, high));
        if (active == 0) continue;
        // Per lane, the earlier lanes with the same pixel; only active ones matter.
        const __m512i earlier = _mm512_maskz_conflict_epi32(active, pixel);
        if (_mm512_mask_test_epi32_mask(active, earlier, _mm512_set1_epi32(active)) != 0) {
            scatter_points_scalar(zs, targets, k, k + 16, band_low, band_high, point_depth);
            continue;
        }
        const __m512 z = _mm512_loadu_ps(zs + k);
        const __m512 held = _mm512_mask_i32gather_ps(infinity, active, pixel, point_depth, 4);
        const __mmask16 nearer = _mm512_mask_cmp_ps_mask(active, z, held, _CMP_LT_OQ);
        _mm512_mask_i32scatter_ps(point_depth, nearer, pixel, z, 4);
    }
    scatter_points_scalar(zs, targets, k, n, band_low, band_high, point_depth);
}

const bool kHasAvx512Scatter =
    __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512cd");
#endif
#ifdef MUTUALMOCAP_AVX2_KERNELS
// The hand-written AVX2 kernels run where GCC's clones would pick their AVX2 versions.
const bool kUseAvx2Kernels =
    __builtin_cpu_supports("avx2") && !__builtin_cpu_supports("x86-64-v4");

// The same for AVX2 CPUs, which cannot scatter: 8 points at a time are tested against the band,
// and only the points in it go through the scalar step, in order (so the result is the scalar
// loop's, bit for bit). Behind a person most points have no pixel, and whole groups pass.
__attribute__((target("avx2"))) void scatter_points_avx2(const float* zs,
                                                        const std::int32_t* targets, int n,
                                                        std::int32_t band_low,
                                                        std::int32_t band_high,
                                                        float* point_depth) {
    const __m256i below = _mm256_set1_epi32(band_low - 1);
    const __m256i high = _mm256_set1_epi32(band_high);
    int k = 0;
    for (; k + 8 <= n; k += 8) {
        const __m256i pixel = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(targets + k));
        const __m256i in_band = _mm256_and_si256(_mm256_cmpgt_epi32(pixel, below),
                                                 _mm256_cmpgt_epi32(high, pixel));
        unsigned lanes = static_cast<unsigned>(_mm256_movemask_ps(_mm256_castsi256_ps(in_band)));
        for (; lanes != 0; lanes &= lanes - 1) {
            const int point = k + __builtin_ctz(lanes);
            float* cell = point_depth + targets[point];
            *cell = zs[point] < *cell ? zs[point] : *cell;
        }
    }
    scatter_points_scalar(zs, targets, k, n, band_low, band_high, point_depth);
}
#endif

void scatter_points(const float* zs, const std::int32_t* targets, int n, std::int32_t band_low,
                    std::int32_t band_high, float* point_depth, bool avx2) {
#ifdef MUTUALMOCAP_AVX512_SCATTER
    if (kHasAvx512Scatter) {
        scatter_points_avx512(zs, targets, n, band_low, band_high, point_depth);
        return;
    }
#endif
#ifdef MUTUALMOCAP_AVX2_KERNELS
    if (avx2 && kUseAvx2Kernels) {
        scatter_points_avx2(zs, targets, n, band_low, band_high, point_depth);
        return;
    }
#endif
    scatter_points_scalar(zs, targets, 0, n, band_low, band_high, point_depth);
}

// Step 2b for a block of quads, vectorised: most quads cover at most a 2x2 window of pixel
// centres, so each quad's four window pixels are tested against both triangles without branches
// (selects only). Edge functions are evaluated in float on coordinates relative to the window,
// which are small integers (|.| < 2^10, products < 2^21), so they are exact and equal to the
// int64 ones of draw_triangle. Quads whose window is too small come back flagged for it.
//
// Two passes over the block keep each loop small enough to stay in registers (one big loop
// spilled most of its values): the setup pass computes per triangle the edge functions at the
// window's first pixel and their steps, the pixel pass (once per window pixel) tests and shades.
struct QuadCandidates {
    static constexpr int kWindow = 4;  // (0,0), (1,0), (0,1), (1,1)
    static constexpr int kN = DepthCorrector::kBlockColumns;
    alignas(64) float z[kWindow][kN];
    alignas(64) std::int32_t pixel[kWindow][kN];  // -1 = none
    // Bit 0: the window is too small for the quad (draw it with draw_triangle); bits 1 and 2:
    // T1 and T2 pass the depth tests; bit 3: the window is used. int32, not bytes: byte stores
    // stop the vectoriser.
    alignas(64) std::int32_t flags[kN];
    alignas(64) std::int32_t window_x[kN];
    alignas(64) std::int32_t window_y[kN];
    // Per triangle t (T1, T2): edges i = 0, 1, 2 opposite the triangle's vertices P0, P1, P2,
    // sign-normalised so that inside is >= 0: value at the window's first pixel, step per pixel
    // in x and in y, top-left status (0 or 1); twice the area (> 0 if drawable).
    alignas(64) float edge[2][3][kN];
    alignas(64) float edge_dx[2][3][kN];
    alignas(64) float edge_dy[2][3][kN];
    alignas(64) float area[2][kN];
    alignas(64) std::int32_t top_left[2][3][kN];
};

struct QuadInputs {
    const std::int32_t* xs;
    const std::int32_t* ys;
    const float* zs;
    const float* inv_zs;
    const float* z_camera;
    const std::uint8_t* drawable;
    std::int64_t first;  // index of the first quad's top-left vertex
    int count;
    int row_stride;      // input width
    int base_width;
    int band_begin;
    int band_end;
    float threshold_m;
};

// Edge i -> j, sign-normalised: returns E_ij at (0, 0) and stores its steps and top-left bit.
// E_ij(p) = (xj - xi)(py - yi) - (yj - yi)(px - xi). With a negative area the edges run
// backwards in the positive orientation (draw_triangle's view), so the top-left rule is judged
// on the reversed edge.
MUTUALMOCAP_ALWAYS_INLINE float setup_edge(float xi, float yi, float xj, float yj, float sign,
                                           float& step_x, float& step_y, int& top_left) {
    const float ex = xj - xi;
    const float ey = yj - yi;
    step_x = -ey * sign * static_cast<float>(kSubpixel);
    step_y = ex * sign * static_cast<float>(kSubpixel);
    const float dx = ex * sign;
    const float dy = ey * sign;
    top_left = (static_cast<int>(dy == 0.0f) & static_cast<int>(dx > 0.0f)) |
               static_cast<int>(dy < 0.0f);
    return (ex * (0.0f - yi) - ey * (0.0f - xi)) * sign;
}

// Step 2b's depth tests (docs/correction.md) for the quad with corners a, b, c, d (input depths,
// projectable flags): t1 = T1 (a, b, d) is drawn, t2 = T2 (a, d, c) is drawn. Shared by both
// mesh paths so that they drop exactly the same triangles.
MUTUALMOCAP_ALWAYS_INLINE void triangle_tests(float za, float zb, float zc, float zd, int da, int db,
                                              int dc, int dd, float th, int& t1, int& t2) {
    const int paper = static_cast<int>(za > 0.0f) & static_cast<int>(zb > 0.0f) &
                      static_cast<int>(zc > 0.0f) & static_cast<int>(zd > 0.0f);
    const int quad_ok = da & dd & static_cast<int>(std::fabs(za - zd) <= th) &
                        ((paper ^ 1) | static_cast<int>(std::fabs(zb - zc) <= th));
    t1 = quad_ok & db & static_cast<int>(std::fabs(za - zb) <= th) &
         static_cast<int>(std::fabs(zb - zd) <= th);
    t2 = quad_ok & dc & static_cast<int>(std::fabs(zd - zc) <= th) &
         static_cast<int>(std::fabs(zc - za) <= th);
}

// Restrict parameters (GCC honours restrict on parameters, not on locals): without them the
// alias checks between every input and output exceed the vectoriser's limit.
MUTUALMOCAP_CLONES void quad_setup_kernel(const std::int32_t* __restrict xs,
                                          const std::int32_t* __restrict ys,
                                          const float* __restrict zc,
                                          const std::uint8_t* __restrict drawable,
                                          QuadCandidates* __restrict out, const QuadInputs in) {
    const float th = in.threshold_m;
    const int w = in.row_stride;
    // int indices (images are at most 16384^2 < 2^31 pixels): 64-bit lanes stop the vectoriser.
    const int first = static_cast<int>(in.first);
    // Always a whole block (a constant trip count: no scalar epilogue); quads past in.count
    // read the vertex padding or the next row and are ignored by the caller.
    for (int k = 0; k < QuadCandidates::kN; ++k) {
        const int a = first + k, b = a + 1, c = a + w, d = c + 1;
        const float za = zc[a], zb = zc[b], zcc = zc[c], zd = zc[d];
        int t1, t2;
        triangle_tests(za, zb, zcc, zd, drawable[a], drawable[b], drawable[c], drawable[d], th, t1,
                       t2);
        const std::int32_t xa = xs[a], xb = xs[b], xc = xs[c], xd = xs[d];
        const std::int32_t ya = ys[a], yb = ys[b], yc = ys[c], yd = ys[d];
        const std::int32_t min_x = std::min(std::min(xa, xd), std::min(t1 ? xb : xa, t2 ? xc : xa));
        const std::int32_t max_x = std::max(std::max(xa, xd), std::max(t1 ? xb : xa, t2 ? xc : xa));
        const std::int32_t min_y = std::min(std::min(ya, yd), std::min(t1 ? yb : ya, t2 ? yc : ya));
        const std::int32_t max_y = std::max(std::max(ya, yd), std::max(t1 ? yb : ya, t2 ? yc : ya));
        const std::int32_t sx0 = (min_x + kSubpixel - 1) >> kSubpixelBits;
        const std::int32_t sx1 = max_x >> kSubpixelBits;
        const std::int32_t sy0 = (min_y + kSubpixel - 1) >> kSubpixelBits;
        const std::int32_t sy1 = max_y >> kSubpixelBits;
        const int any = (t1 | t2) & static_cast<int>(sx0 <= sx1) & static_cast<int>(sy0 <= sy1);
        const int small = static_cast<int>(sx1 - sx0 <= 1) & static_cast<int>(sy1 - sy0 <= 1);
        const int fits = any & small;
        // Coordinates relative to the window's first pixel; meaningless (but finite and
        // unused) when the window is not used.
        const std::int32_t ox = sx0 * kSubpixel, oy = sy0 * kSubpixel;
        const float fxa = static_cast<float>(fits ? xa - ox : 0), fya = static_cast<float>(fits ? ya - oy : 0);
        const float fxb = static_cast<float>(fits ? xb - ox : 0), fyb = static_cast<float>(fits ? yb - oy : 0);
        const float fxc = static_cast<float>(fits ? xc - ox : 0), fyc = static_cast<float>(fits ? yc - oy : 0);
        const float fxd = static_cast<float>(fits ? xd - ox : 0), fyd = static_cast<float>(fits ? yd - oy : 0);
        // A folded quad (both triangles drawn, facing opposite ways) can cover a pixel twice;
        // it goes to draw_triangle, so that in the window at most one triangle covers a pixel.
        const float area1 = (fxb - fxa) * (fyd - fya) - (fyb - fya) * (fxd - fxa);
        const float area2 = (fxd - fxa) * (fyc - fya) - (fyd - fya) * (fxc - fxa);
        const int folded = t1 & t2 & ((static_cast<int>(area1 > 0.0f) & static_cast<int>(area2 < 0.0f)) |
                                      (static_cast<int>(area1 < 0.0f) & static_cast<int>(area2 > 0.0f)));
        const int use = fits & (folded ^ 1);
        out->flags[k] = ((any & (small ^ 1)) | (fits & folded)) | (t1 << 1) | (t2 << 2) | (use << 3);
        out->window_x[k] = sx0;
        out->window_y[k] = sy0;
        // T1 = (a, b, d), T2 = (a, d, c); edge i is opposite vertex Pi: 12, 20, 01.
        const float v[2][3][2] = {{{fxa, fya}, {fxb, fyb}, {fxd, fyd}},
                                  {{fxa, fya}, {fxd, fyd}, {fxc, fyc}}};
        const int drawn[2] = {t1, t2};
#pragma GCC unroll 2
        for (int t = 0; t < 2; ++t) {
            const float x0 = v[t][0][0], y0 = v[t][0][1];
            const float x1 = v[t][1][0], y1 = v[t][1][1];
            const float x2 = v[t][2][0], y2 = v[t][2][1];
            const float area_signed = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0);
            const float sign = area_signed < 0.0f ? -1.0f : 1.0f;
            out->edge[t][0][k] = setup_edge(x1, y1, x2, y2, sign, out->edge_dx[t][0][k],
                                            out->edge_dy[t][0][k], out->top_left[t][0][k]);
            out->edge[t][1][k] = setup_edge(x2, y2, x0, y0, sign, out->edge_dx[t][1][k],
                                            out->edge_dy[t][1][k], out->top_left[t][1][k]);
            out->edge[t][2][k] = setup_edge(x0, y0, x1, y1, sign, out->edge_dx[t][2][k],
                                            out->edge_dy[t][2][k], out->top_left[t][2][k]);
            out->area[t][k] = drawn[t] ? area_signed * sign : 0.0f;
        }
    }
}

// Window pixel (kDx, kDy) of every quad in the block: covered by T1 or T2 (top-left rule),
// perspective-correct depth (exactly the vertex's own at a vertex, as draw_triangle).
template <int kDx, int kDy>
MUTUALMOCAP_ALWAYS_INLINE void quad_pixel(const float* __restrict zs, const float* __restrict izs,
                                          const QuadCandidates* __restrict out,
                                          float* __restrict z_out, std::int32_t* __restrict pixel_out,
                                          const QuadInputs& in) {
    const int w = in.row_stride;
    const int first = static_cast<int>(in.first);
    for (int k = 0; k < QuadCandidates::kN; ++k) {  // a whole block, as quad_setup_kernel
        const int a = first + k, b = a + 1, c = a + w, d = c + 1;
        // Vertex indices of T1 = (a, b, d) and T2 = (a, d, c).
        const int index[2][3] = {{a, b, d}, {a, d, c}};
        int inside[2];
        float q_sum[2];
        float snapped[2];  // the vertex's own depth where the pixel is a vertex, else -1
#pragma GCC unroll 2
        for (int t = 0; t < 2; ++t) {
            float weight[3];
            int zero[3];
            inside[t] = static_cast<int>(out->area[t][k] > 0.0f);
#pragma GCC unroll 3
            for (int i = 0; i < 3; ++i) {
                weight[i] = out->edge[t][i][k] + (kDx ? out->edge_dx[t][i][k] : 0.0f) +
                            (kDy ? out->edge_dy[t][i][k] : 0.0f);
                zero[i] = static_cast<int>(weight[i] == 0.0f);
                inside[t] &= static_cast<int>(weight[i] > 0.0f) | (zero[i] & out->top_left[t][i][k]);
            }
            q_sum[t] = weight[0] * izs[index[t][0]] + weight[1] * izs[index[t][1]] +
                       weight[2] * izs[index[t][2]];
            float z = -1.0f;
            z = (zero[1] & zero[2]) ? zs[index[t][0]] : z;
            z = (zero[0] & zero[2]) ? zs[index[t][1]] : z;
            z = (zero[0] & zero[1]) ? zs[index[t][2]] : z;
            snapped[t] = z;
        }
        // The two triangles of an unfolded quad never cover the same pixel (they lie on either
        // side of the diagonal, whose pixels the top-left rule gives to one), so one division.
        const int t1 = inside[0];
        const float area = t1 ? out->area[0][k] : out->area[1][k];
        const float q = t1 ? q_sum[0] : q_sum[1];
        const float vertex_z = t1 ? snapped[0] : snapped[1];
        const float z = area / (q > 0.0f ? q : 1.0f);
        const float best_z = vertex_z >= 0.0f ? vertex_z : z;
        const int best_hit = inside[0] | inside[1];
        const std::int32_t px = out->window_x[k] + kDx;
        const std::int32_t py = out->window_y[k] + kDy;
        const int in_image = static_cast<int>(px >= 0) & static_cast<int>(px < in.base_width) &
                             static_cast<int>(py >= in.band_begin) &
                             static_cast<int>(py < in.band_end);
        const int hit = ((out->flags[k] >> 3) & 1) & in_image & best_hit;
        z_out[k] = best_z;
        pixel_out[k] = hit ? py * in.base_width + px : -1;
    }
}

// The setup is read through one pointer and the results written through others (disjoint
// members of the same object), so that the vectoriser sees no aliasing.
template <int kDx, int kDy>
MUTUALMOCAP_CLONES void quad_pixel_kernel(const float* __restrict zs, const float* __restrict izs,
                                          const QuadCandidates* __restrict setup,
                                          float* __restrict z_out,
                                          std::int32_t* __restrict pixel_out, const QuadInputs in) {
    quad_pixel<kDx, kDy>(zs, izs, setup, z_out, pixel_out, in);
}

void quad_setup(const QuadInputs& in, QuadCandidates& out) {
    quad_setup_kernel(in.xs, in.ys, in.z_camera, in.drawable, &out, in);
}

void quad_candidates(const QuadInputs& in, QuadCandidates& out) {
    quad_setup(in, out);
    quad_pixel_kernel<0, 0>(in.zs, in.inv_zs, &out, out.z[0], out.pixel[0], in);
    quad_pixel_kernel<1, 0>(in.zs, in.inv_zs, &out, out.z[1], out.pixel[1], in);
    quad_pixel_kernel<0, 1>(in.zs, in.inv_zs, &out, out.z[2], out.pixel[2], in);
    quad_pixel_kernel<1, 1>(in.zs, in.inv_zs, &out, out.z[3], out.pixel[3], in);
}


// ---- The rotation path (docs/correction.md, "Pure rotations") ----
//
// With the Base at the camera (t = 0) a ray of the Base camera is a ray of the camera: output
// pixel p sees what input position s = H⁻¹ p sees. So each output pixel is rasterised in the
// input image, where the triangles are the fixed halves of the pixel grid's squares: s lies in
// exactly one of them (half-open squares, the diagonal to T1), and the depth is the mesh's
// ray-triangle intersection, 1/d interpolated linearly in the input image. No cracks, no double
// cover and no z-buffer by construction; one pass over the output, vectorised.

struct RotationInputs {
    float g[9];  // H⁻¹ (scaled to max |g| = 1): input homogeneous coordinates of output pixels
    float hz[3]; // row 2 of H: h2(u, v) = hz0 u + hz1 v + hz2, z in the Base of a unit-depth ray
    int width;   // input image
    int height;
    int base_width;
    float threshold_m;
};

struct RotationHit {
    int a, v, d;           // the triangle's vertices (a, v, d): v is b for T1, c for T2
    float wa, wv, wd, q;   // perspective weights λi / di and their sum q = 1 / d(s)
};

// The depth in the Base of the mesh triangle that output pixel x of the row sees, +inf if none.
// Shared by the kernel and the colour pass, so that both see the same triangle and depth.
MUTUALMOCAP_ALWAYS_INLINE float rotation_triangle(const RotationInputs& in,
                                                  const float* __restrict izs,
                                                  const std::int32_t* __restrict flags, float xf,
                                                  float row_u, float row_v, float row_w,
                                                  RotationHit& hit) {
    const float wh = in.g[6] * xf + row_w;
    const int ahead = static_cast<int>(wh > 0.0f);  // the ray is in front of the camera
    // Bounded so that s stays finite (|numerators| < 2^17 with max |g| = 1): no NaN below.
    const float inv_w = std::min(1.0f / (ahead ? wh : 1.0f), 1e30f);
    const float su = (in.g[0] * xf + row_u) * inv_w;
    const float sv = (in.g[3] * xf + row_v) * inv_w;
    const float umax = static_cast<float>(in.width - 1), vmax = static_cast<float>(in.height - 1);
    const int in_grid = ahead & static_cast<int>(su >= 0.0f) & static_cast<int>(su <= umax) &
                        static_cast<int>(sv >= 0.0f) & static_cast<int>(sv <= vmax);
    const float cu = std::min(std::max(su, 0.0f), umax);
    const float cv = std::min(std::max(sv, 0.0f), vmax);
    // The square (i, j) holding s: floor, and the last square for s on the grid's far edges.
    const int i = std::min(static_cast<int>(cu), in.width - 2);
    const int j = std::min(static_cast<int>(cv), in.height - 2);
    const float fi = static_cast<float>(i), fj = static_cast<float>(j);
    const float fu = cu - fi, fv = cv - fj;
    // T1 = (a, b, d) above the diagonal (fu >= fv), T2 = (a, d, c) below.
    const int t1 = static_cast<int>(fu >= fv);
    const int t2 = t1 ^ 1;
    const int w = in.width;
    const int a = j * w + i;
    const int d = a + w + 1;
    const int v = a + w - t1 * (w - 1);  // arithmetic, not a select: the vectoriser needs that
    // Barycentric weights of s in the input image.
    const float la = 1.0f - (t1 ? fu : fv);
    const float lv = t1 ? fu - fv : fv - fu;
    const float ld = t1 ? fv : fu;
    // 1 / d_i = h2_i / z'_i: from the stored 1 / z'_i, without a division.
    const float h2a = in.hz[0] * fi + in.hz[1] * fj + in.hz[2];
    const float h2v = h2a + (t1 ? in.hz[0] : in.hz[1]);
    const float h2d = h2a + in.hz[0] + in.hz[1];
    hit.a = a;
    hit.v = v;
    hit.d = d;
    hit.wa = la * (izs[a] * h2a);
    hit.wv = lv * (izs[v] * h2v);
    hit.wd = ld * (izs[d] * h2d);
    hit.q = hit.wa + hit.wv + hit.wd;
    const float h2s = in.hz[0] * cu + in.hz[1] * cv + in.hz[2];
    const float z = h2s / (hit.q > 0.0f ? hit.q : 1.0f);
    const int drawn = in_grid & (flags[a] >> t2) & 1;
    return drawn ? z : kInfinity;
}

// Step 2b's depth tests of `count` quads from vertex `first` (one input row): bit 0 = T1 drawn,
// bit 1 = T2.
MUTUALMOCAP_CLONES void quad_flags_kernel(const float* __restrict zc,
                                          const std::uint8_t* __restrict drawable,
                                          std::int32_t* __restrict flags, int first, int count,
                                          int w, float th) {
    for (int k = 0; k < count; ++k) {
        const int a = first + k, b = a + 1, c = a + w, d = c + 1;
        int t1, t2;
        triangle_tests(zc[a], zc[b], zc[c], zc[d], drawable[a], drawable[b], drawable[c],
                       drawable[d], th, t1, t2);
        flags[k] = t1 | (t2 << 1);
    }
}

// Columns [x_begin, x_end) of output row y, in place: the points' depth there (+inf = none)
// becomes the triangles' depth merged with the points' as step 2a says (0 = none).
MUTUALMOCAP_CLONES void rotation_row_kernel(const std::int32_t* __restrict flags,
                                            const float* __restrict izs,
                                            float* __restrict depth, int y, int x_begin,
                                            int x_end, const RotationInputs in) {
    const float yf = static_cast<float>(y);
    const float row_u = in.g[1] * yf + in.g[2];
    const float row_v = in.g[4] * yf + in.g[5];
    const float row_w = in.g[7] * yf + in.g[8];
    const float th = in.threshold_m;
    for (int x = x_begin; x < x_end; ++x) {
        RotationHit hit;
        const float triangle =
            rotation_triangle(in, izs, flags, static_cast<float>(x), row_u, row_v, row_w, hit);
        const float point = depth[x];
        const float merged = point < triangle - th ? point : triangle;
        depth[x] = merged == kInfinity ? 0.0f : merged;
    }
}

#ifdef MUTUALMOCAP_AVX2_KERNELS
// rotation_row_kernel by hand for AVX2 CPUs, 8 pixels at a time, with the same float operations
// in the same order (bit-identical; std::min/max as min/max_ps with the operands swapped so that
// ties and signed zeros go the same way). The compiler's AVX2 clone gathers all four values of
// every pixel; this one gathers the quads' flags first and skips the rest for groups where no
// triangle is drawn: behind a person most of the corrected image is empty (72 % of the paper
// experiment's input pixels have no depth).
__attribute__((target("avx2"))) void rotation_row_avx2(const std::int32_t* __restrict flags,
                                                      const float* __restrict izs,
                                                      float* __restrict depth, int y,
                                                      int x_begin, int x_end,
                                                      const RotationInputs in) {
    const float yf = static_cast<float>(y);
    const __m256 row_u = _mm256_set1_ps(in.g[1] * yf + in.g[2]);
    const __m256 row_v = _mm256_set1_ps(in.g[4] * yf + in.g[5]);
    const __m256 row_w = _mm256_set1_ps(in.g[7] * yf + in.g[8]);
    const __m256 g0 = _mm256_set1_ps(in.g[0]), g3 = _mm256_set1_ps(in.g[3]);
    const __m256 g6 = _mm256_set1_ps(in.g[6]);
    const __m256 hz0 = _mm256_set1_ps(in.hz[0]), hz1 = _mm256_set1_ps(in.hz[1]);
    const __m256 hz2 = _mm256_set1_ps(in.hz[2]);
    const __m256 zero = _mm256_setzero_ps(), one = _mm256_set1_ps(1.0f);
    const __m256 infinity = _mm256_set1_ps(kInfinity);
    const __m256 umax = _mm256_set1_ps(static_cast<float>(in.width - 1));
    const __m256 vmax = _mm256_set1_ps(static_cast<float>(in.height - 1));
    const __m256 w_limit = _mm256_set1_ps(1e30f);
    const __m256 th = _mm256_set1_ps(in.threshold_m);
    const __m256i last_i = _mm256_set1_epi32(in.width - 2);
    const __m256i last_j = _mm256_set1_epi32(in.height - 2);
    const __m256i width = _mm256_set1_epi32(in.width);
    const __m256i bit = _mm256_set1_epi32(1);
    const __m256i lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    int x = x_begin;
    for (; x + 8 <= x_end; x += 8) {
        const __m256 xf = _mm256_cvtepi32_ps(_mm256_add_epi32(_mm256_set1_epi32(x), lanes));
        const __m256 point = _mm256_loadu_ps(depth + x);
        const __m256 wh = _mm256_add_ps(_mm256_mul_ps(g6, xf), row_w);
        const __m256 ahead = _mm256_cmp_ps(wh, zero, _CMP_GT_OQ);
        const __m256 inv_w =
            _mm256_min_ps(w_limit, _mm256_div_ps(one, _mm256_blendv_ps(one, wh, ahead)));
        const __m256 su = _mm256_mul_ps(_mm256_add_ps(_mm256_mul_ps(g0, xf), row_u), inv_w);
        const __m256 sv = _mm256_mul_ps(_mm256_add_ps(_mm256_mul_ps(g3, xf), row_v), inv_w);
        const __m256 in_grid = _mm256_and_ps(
            _mm256_and_ps(ahead, _mm256_and_ps(_mm256_cmp_ps(su, zero, _CMP_GE_OQ),
                                               _mm256_cmp_ps(su, umax, _CMP_LE_OQ))),
            _mm256_and_ps(_mm256_cmp_ps(sv, zero, _CMP_GE_OQ), _mm256_cmp_ps(sv, vmax, _CMP_LE_OQ)));
        const __m256 cu = _mm256_min_ps(umax, _mm256_max_ps(zero, su));
        const __m256 cv = _mm256_min_ps(vmax, _mm256_max_ps(zero, sv));
        const __m256i i = _mm256_min_epi32(_mm256_cvttps_epi32(cu), last_i);
        const __m256i j = _mm256_min_epi32(_mm256_cvttps_epi32(cv), last_j);
        const __m256 fi = _mm256_cvtepi32_ps(i), fj = _mm256_cvtepi32_ps(j);
        const __m256 fu = _mm256_sub_ps(cu, fi), fv = _mm256_sub_ps(cv, fj);
        const __m256 t1 = _mm256_cmp_ps(fu, fv, _CMP_GE_OQ);
        const __m256i a = _mm256_add_epi32(_mm256_mullo_epi32(j, width), i);
        // bit t2 of the quad's flags: bit 0 (T1) where t1, bit 1 (T2) elsewhere
        const __m256i quad = _mm256_i32gather_epi32(flags, a, 4);
        const __m256i shift = _mm256_andnot_si256(_mm256_castps_si256(t1), bit);
        const __m256i drawn_bit = _mm256_and_si256(_mm256_srlv_epi32(quad, shift), bit);
        const __m256 drawn = _mm256_and_ps(
            in_grid, _mm256_castsi256_ps(_mm256_cmpeq_epi32(drawn_bit, bit)));
        __m256 triangle = infinity;
        if (_mm256_movemask_ps(drawn) != 0) {
            const __m256i d = _mm256_add_epi32(a, _mm256_add_epi32(width, bit));
            const __m256i v = _mm256_blendv_epi8(_mm256_add_epi32(a, width),
                                                 _mm256_add_epi32(a, bit), _mm256_castps_si256(t1));
            const __m256 la = _mm256_sub_ps(one, _mm256_blendv_ps(fv, fu, t1));
            const __m256 lv = _mm256_blendv_ps(_mm256_sub_ps(fv, fu), _mm256_sub_ps(fu, fv), t1);
            const __m256 ld = _mm256_blendv_ps(fu, fv, t1);
            const __m256 h2a = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(hz0, fi),
                                                           _mm256_mul_ps(hz1, fj)), hz2);
            const __m256 h2v = _mm256_add_ps(h2a, _mm256_blendv_ps(hz1, hz0, t1));
            const __m256 h2d = _mm256_add_ps(_mm256_add_ps(h2a, hz0), hz1);
            // Unmasked: a mask would make these gathers wait for the flags'. Every lane's
            // vertices are on the grid (i, j clamped); the undrawn lanes' values are dropped.
            const __m256 iza = _mm256_i32gather_ps(izs, a, 4);
            const __m256 izv = _mm256_i32gather_ps(izs, v, 4);
            const __m256 izd = _mm256_i32gather_ps(izs, d, 4);
            const __m256 wa = _mm256_mul_ps(la, _mm256_mul_ps(iza, h2a));
            const __m256 wv = _mm256_mul_ps(lv, _mm256_mul_ps(izv, h2v));
            const __m256 wd = _mm256_mul_ps(ld, _mm256_mul_ps(izd, h2d));
            const __m256 q = _mm256_add_ps(_mm256_add_ps(wa, wv), wd);
            const __m256 h2s = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(hz0, cu),
                                                           _mm256_mul_ps(hz1, cv)), hz2);
            const __m256 z = _mm256_div_ps(
                h2s, _mm256_blendv_ps(one, q, _mm256_cmp_ps(q, zero, _CMP_GT_OQ)));
            triangle = _mm256_blendv_ps(infinity, z, drawn);
        }
        const __m256 point_wins = _mm256_cmp_ps(point, _mm256_sub_ps(triangle, th), _CMP_LT_OQ);
        const __m256 merged = _mm256_blendv_ps(triangle, point, point_wins);
        const __m256 none = _mm256_cmp_ps(merged, infinity, _CMP_EQ_OQ);
        _mm256_storeu_ps(depth + x, _mm256_andnot_ps(none, merged));
    }
    if (x < x_end) rotation_row_kernel(flags, izs, depth, y, x, x_end, in);
}

#endif

// The output columns of row y whose input position can lie on the vertex grid (step 1 of the
// rotation rule, solved for x in float64: each bound is a linear inequality in x), widened by
// two pixels for the kernel's float32; no other column of the row has a triangle.
void grid_columns(const double g[9], int width, int height, int base_width, int y, int& begin,
                  int& end) {
    double low = 0.0, high = base_width - 1.0;
    const double gu = g[1] * y + g[2], gv = g[4] * y + g[5], gw = g[7] * y + g[8];
    // a x + b >= 0
    auto keep = [&](double a, double b) {
        if (a > 0.0) low = std::max(low, -b / a);
        else if (a < 0.0) high = std::min(high, -b / a);
        else if (b < 0.0) high = -1.0;  // never
    };
    keep(g[6], gw);                                      // in front of the camera
    keep(g[0], gu);                                      // u >= 0
    keep((width - 1.0) * g[6] - g[0], (width - 1.0) * gw - gu);    // u <= W - 1
    keep(g[3], gv);                                      // v >= 0
    keep((height - 1.0) * g[6] - g[3], (height - 1.0) * gw - gv);  // v <= H - 1
    if (!(low <= high)) {
        begin = end = 0;
        return;
    }
    begin = static_cast<int>(std::max(0.0, std::floor(low) - 2.0));
    end = static_cast<int>(std::min(static_cast<double>(base_width), std::ceil(high) + 3.0));
    if (begin > end) begin = end;
}

// Output pixels [begin, end) of a row that no triangle reaches, in place: the points alone.
MUTUALMOCAP_CLONES void points_only(float* __restrict depth, int begin, int end) {
    for (int x = begin; x < end; ++x) depth[x] = depth[x] == kInfinity ? 0.0f : depth[x];
}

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
    // Padding after the last row: the quad kernels always read whole blocks of quads, up to
    // kBlockColumns + 1 vertices past a row's end and one row down. Zero-initialised, never
    // written, so the padding is never drawable.
    const std::size_t pixels = static_cast<std::size_t>(camera_.width) * camera_.height;
    const std::size_t padded = pixels + camera_.width + kBlockColumns + 2;
    x_fixed_.assign(padded, 0);
    y_fixed_.assign(padded, 0);
    z_base_.assign(padded, 1.0f);
    inv_z_base_.assign(padded, 1.0f);
    z_camera_.assign(padded, 0.0f);
    drawable_.assign(padded, 0);
    point_target_.assign(padded, -1);
    if (fill_ == FillMode::kMesh) {
        const std::size_t base_pixels = static_cast<std::size_t>(base_.width) * base_.height;
        point_depth_.assign(base_pixels, 0.0f);
        point_colour_.assign(3 * base_pixels, 0);
        quad_flags_.assign(pixels, 0);
        row_z_base_.assign(static_cast<std::size_t>(camera_.width), 0.0f);
        row_targets_.assign(static_cast<std::size_t>(camera_.width), -1);
    }
    blocks_per_row_ = (camera_.width + kBlockColumns - 1) / kBlockColumns;
    block_row_min_.resize(static_cast<std::size_t>(blocks_per_row_) * camera_.height);
    block_row_max_.resize(block_row_min_.size());
    block_vertices_.resize(block_row_min_.size());
}

DepthCorrector::~DepthCorrector() = default;

bool DepthCorrector::output_overlaps_input(const DepthImage& depth, const float* depth_out) const {
    const std::size_t pixels = static_cast<std::size_t>(camera_.width) * camera_.height;
    const auto in_begin = depth.metres != nullptr
                              ? reinterpret_cast<std::uintptr_t>(depth.metres)
                              : reinterpret_cast<std::uintptr_t>(depth.units);
    const std::uintptr_t in_end =
        in_begin + pixels * (depth.metres != nullptr ? sizeof(float) : sizeof(std::uint16_t));
    const auto out_begin = reinterpret_cast<std::uintptr_t>(depth_out);
    const std::uintptr_t out_end =
        out_begin + static_cast<std::size_t>(base_.width) * base_.height * sizeof(float);
    return out_begin < in_end && in_begin < out_end;
}

void DepthCorrector::throw_bad_depth(const DepthImage& depth, std::int64_t pixel) const {
    std::ostringstream msg;
    msg << "depth: expected finite, non-negative metres (0 = no measurement), got "
        << depth.metres[pixel] << " at row " << pixel / camera_.width << ", column "
        << pixel % camera_.width;
    throw std::invalid_argument(msg.str());
}

bool DepthCorrector::avx2_kernels_available() {
#ifdef MUTUALMOCAP_AVX2_KERNELS
    return kUseAvx2Kernels;
#else
    return false;
#endif
}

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
    used_rotation_path_ = false;
    if (is_identity(camera_from_base)) {
        copy_identity(depth, colour, depth_out, colour_out);
        return;
    }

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
    RotationMap rotation;
    const bool rotation_path = rotation_map(base_from_camera, frame, rotation);
    // Block spans skip blocks that reach no band or have nothing to draw; with one band and
    // points only (splat, rotation path) that saves less than they cost.
    frame.spans = threads > 1 || (fill_ == FillMode::kMesh && !rotation_path);
    frame.stores = fill_ == FillMode::kSplat ? 0
                   : rotation_path           ? kStoreMesh
                                             : kStoreX | kStoreY | kStoreMesh;
    if (frame.spans) frame.stores |= kStoreY;
    frame.quad_flags = rotation_path;
    // (not when the output is the input's memory, as in place: the points would overwrite rows
    // not yet read)
    frame.points_with_rows = rotation_path && threads == 1 && frame.colour == nullptr &&
                             !output_overlaps_input(depth, depth_out);
    if (frame.points_with_rows) {
        // The points go into the output while the rows are mapped, so the depth is checked
        // before: nothing is written on bad input.
        if (depth.metres != nullptr) {
            const std::int64_t bad =
                first_bad_depth(depth.metres, static_cast<std::int64_t>(camera_.width) * height);
            if (bad >= 0) throw_bad_depth(depth, bad);
        }
        std::fill(depth_out, depth_out + static_cast<std::int64_t>(base_.width) * base_.height,
                  kInfinity);
    }
    // One contiguous block of input rows per thread: every row costs the same, and the threads
    // then mostly draw the bands their own rows land in, from their own caches.
    const int transform_tasks = std::min(height, threads);
    first_bad_pixel_.assign(static_cast<std::size_t>(transform_tasks), -1);
    pool_->run(transform_tasks, [&](int task) {
        const int begin = static_cast<int>(static_cast<std::int64_t>(height) * task / transform_tasks);
        const int end = static_cast<int>(static_cast<std::int64_t>(height) * (task + 1) / transform_tasks);
        first_bad_pixel_[task] = transform_rows(frame, begin, end);
    });
    for (const std::int64_t bad : first_bad_pixel_) {
        if (bad >= 0) throw_bad_depth(depth, bad);
    }

    const int bands = threads;
    if (rotation_path) {
        for (int task = 1; task < transform_tasks; ++task) {
            const int begin = static_cast<int>(static_cast<std::int64_t>(height) * task / transform_tasks);
            if (begin > 0) quad_flag_rows(frame, begin - 1, begin);
        }
        // A band's work: every pixel of its rows (the kernel), and the points landing there
        // (about as costly each).
        split_bands(bands, base_.width);
        pool_->run(bands, [&](int band) {
            if (frame.colour != nullptr) {
                draw_band_rotation<true>(frame, rotation, band_begin_[band], band_begin_[band + 1]);
            } else {
                draw_band_rotation<false>(frame, rotation, band_begin_[band], band_begin_[band + 1]);
            }
        });
        used_rotation_path_ = true;
        return;
    }
    split_bands(bands, 0);
    pool_->run(bands, [&](int band) {
        const int begin = band_begin_[band];
        const int end = band_begin_[band + 1];
        const bool mesh = fill_ == FillMode::kMesh;
        const bool with_colour = frame.colour != nullptr;
        if (mesh && with_colour) draw_band<true, true>(frame, begin, end);
        else if (mesh) draw_band<true, false>(frame, begin, end);
        else if (with_colour) draw_band<false, true>(frame, begin, end);
        else draw_band<false, false>(frame, begin, end);
    });
}

// Whether the frame is the identity: the same intrinsics and image size, and camera_from_base
// exactly the identity (a level camera under the `level` Base). Both fill modes then give the
// input back (docs/correction.md, step 1: H = I, e = 0, so every point lands on its own pixel
// with its own depth, and every triangle's pixels are its vertices), which copy_identity writes
// directly: the general rules' result, without drawing 2(W-1)(H-1) triangles.
bool DepthCorrector::is_identity(const Matrix4& camera_from_base) const {
    bool identity = camera_.fx == base_.fx && camera_.fy == base_.fy && camera_.cx == base_.cx &&
                    camera_.cy == base_.cy && camera_.width == base_.width &&
                    camera_.height == base_.height;
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 4; ++c) identity &= camera_from_base[4 * r + c] == (r == c ? 1.0 : 0.0);
    }
    return identity;
}

void DepthCorrector::copy_identity(const DepthImage& depth, const ColourImage& colour,
                                   float* depth_out, std::uint8_t* colour_out) const {
    const std::int64_t pixels = static_cast<std::int64_t>(camera_.width) * camera_.height;
    // as transform_row: the input in float32 metres, kept when at least kNearM away; checked
    // first, so that nothing is written on bad input
    if (depth.metres != nullptr) {
        const std::int64_t bad = first_bad_depth(depth.metres, pixels);
        if (bad >= 0) throw_bad_depth(depth, bad);
        copy_near_cut(depth.metres, depth_out, pixels);
    } else {
        const float units_to_m = static_cast<float>(depth.units_to_m);
        for (std::int64_t p = 0; p < pixels; ++p) {
            const float d = static_cast<float>(depth.units[p]) * units_to_m;
            depth_out[p] = d >= kNearM ? d : 0.0f;
        }
    }
    if (colour.data != nullptr && colour_out != nullptr) {
        for (std::int64_t p = 0; p < pixels; ++p) {
            const std::uint8_t keep = depth_out[p] > 0.0f ? 0xff : 0;
            for (int c = 0; c < 3; ++c) colour_out[3 * p + c] = colour.data[3 * p + c] & keep;
        }
    }
}

// Whether this frame takes the rotation path (docs/correction.md, "Pure rotations"), and its
// inverse map.
bool DepthCorrector::rotation_map(const Matrix4& base_from_camera, const Frame& frame,
                                  RotationMap& map) const {
    if (fill_ != FillMode::kMesh || !rotation_path_enabled_) return false;
    if (camera_.width < 2 || camera_.height < 2) return false;
    if (base_from_camera[3] != 0.0 || base_from_camera[7] != 0.0 || base_from_camera[11] != 0.0) {
        return false;
    }
    // The identity rotation onto the same camera matrix but another image size stays on the
    // general rules too, which keep every vertex's depth exactly.
    bool identity = camera_.fx == base_.fx && camera_.fy == base_.fy && camera_.cx == base_.cx &&
                    camera_.cy == base_.cy;
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) identity &= base_from_camera[4 * r + c] == (r == c ? 1.0 : 0.0);
    }
    if (identity) return false;
    // H = K_out R K_in⁻¹ in float64, inverted by the adjugate, scaled to max |g| = 1 (a
    // homogeneous map keeps its meaning under a positive scale).
    const double kin_inv[9] = {1.0 / camera_.fx, 0.0, -camera_.cx / camera_.fx,
                               0.0, 1.0 / camera_.fy, -camera_.cy / camera_.fy,
                               0.0, 0.0, 1.0};
    const double kout[9] = {base_.fx, 0.0, base_.cx, 0.0, base_.fy, base_.cy, 0.0, 0.0, 1.0};
    double kr[9], h[9];
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) {
            double sum = 0.0;
            for (int k = 0; k < 3; ++k) sum += kout[3 * r + k] * base_from_camera[4 * k + c];
            kr[3 * r + c] = sum;
        }
    }
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) {
            double sum = 0.0;
            for (int k = 0; k < 3; ++k) sum += kr[3 * r + k] * kin_inv[3 * k + c];
            h[3 * r + c] = sum;
        }
    }
    const double adj[9] = {h[4] * h[8] - h[5] * h[7], h[2] * h[7] - h[1] * h[8],
                           h[1] * h[5] - h[2] * h[4], h[5] * h[6] - h[3] * h[8],
                           h[0] * h[8] - h[2] * h[6], h[2] * h[3] - h[0] * h[5],
                           h[3] * h[7] - h[4] * h[6], h[1] * h[6] - h[0] * h[7],
                           h[0] * h[4] - h[1] * h[3]};
    const double det = h[0] * adj[0] + h[1] * adj[3] + h[2] * adj[6];
    double largest = 0.0;
    for (const double x : adj) largest = std::max(largest, std::fabs(x / det));
    if (!(det != 0.0) || !std::isfinite(largest) || !(largest > 0.0)) return false;
    for (int k = 0; k < 9; ++k) {
        map.g_double[k] = adj[k] / det / largest;
        map.g[k] = static_cast<float>(map.g_double[k]);
    }
    for (int k = 0; k < 3; ++k) map.hz[k] = frame.h[6 + k];
    return true;
}

void DepthCorrector::quad_flag_rows(const Frame& f, int row_begin, int row_end) {
    const int width = camera_.width;
    for (int v = row_begin; v < std::min(row_end, camera_.height - 1); ++v) {
        const int first = v * width;
        quad_flags_kernel(z_camera_.data(), drawable_.data(), quad_flags_.data() + first, first,
                          width - 1, width, f.threshold_m);
    }
}

template <bool kColour>
void DepthCorrector::draw_band_rotation(const Frame& f, const RotationMap& map, int band_begin,
                                        int band_end) {
    const int base_width = base_.width;
    const std::int64_t first = static_cast<std::int64_t>(band_begin) * base_width;
    const std::int64_t last = static_cast<std::int64_t>(band_end) * base_width;
    // The points' z-buffer is the output itself, which the pixel kernel then turns into the
    // result in place; with colour, a buffer of its own that the colour pass reads again.
    float* point_depth = kColour ? point_depth_.data() : f.depth_out;
    std::uint8_t* point_colour = kColour ? point_colour_.data() : nullptr;
    if (!f.points_with_rows) std::fill(point_depth + first, point_depth + last, kInfinity);
    for (int row = 0; row < camera_.height && !f.points_with_rows; ++row) {
        for (int block = 0; block < blocks_per_row_; ++block) {
            const std::size_t slot = static_cast<std::size_t>(row) * blocks_per_row_ + block;
            if (f.spans && (block_row_max_[slot] < band_begin || block_row_min_[slot] >= band_end)) {
                continue;
            }
            draw_points<kColour>(f, row, block, band_begin, band_end, point_depth, point_colour);
        }
    }
    RotationInputs in;
    std::copy(map.g, map.g + 9, in.g);
    std::copy(map.hz, map.hz + 3, in.hz);
    in.width = camera_.width;
    in.height = camera_.height;
    in.base_width = base_width;
    in.threshold_m = f.threshold_m;
    const float* izs = inv_z_base_.data();
    const std::int32_t* flags = quad_flags_.data();
    for (int y = band_begin; y < band_end; ++y) {
        const std::int64_t row_start = static_cast<std::int64_t>(y) * base_width;
        int x_begin, x_end;
        grid_columns(map.g_double, in.width, in.height, base_width, y, x_begin, x_end);
        float* row_out = f.depth_out + row_start;
        if constexpr (kColour) {
            std::copy(point_depth + row_start, point_depth + row_start + base_width, row_out);
        }
        points_only(row_out, 0, x_begin);
#ifdef MUTUALMOCAP_AVX2_KERNELS
        if (kUseAvx2Kernels && avx2_kernels_enabled_) {
            rotation_row_avx2(flags, izs, row_out, y, x_begin, x_end, in);
        } else {
            rotation_row_kernel(flags, izs, row_out, y, x_begin, x_end, in);
        }
#else
        rotation_row_kernel(flags, izs, row_out, y, x_begin, x_end, in);
#endif
        points_only(row_out, x_end, base_width);
        if constexpr (kColour) {
            // The colour of what won each pixel: the triangle's perspective-correct mix, the
            // point's colour, or black.
            const float yf = static_cast<float>(y);
            const float row_u = in.g[1] * yf + in.g[2];
            const float row_v = in.g[4] * yf + in.g[5];
            const float row_w = in.g[7] * yf + in.g[8];
            for (int x = 0; x < base_width; ++x) {
                const std::int64_t pixel = row_start + x;
                std::uint8_t* out = f.colour_out + 3 * pixel;
                const float z = f.depth_out[pixel];
                if (z == 0.0f) {
                    out[0] = out[1] = out[2] = 0;
                    continue;
                }
                RotationHit hit;
                const float triangle = rotation_triangle(in, izs, flags, static_cast<float>(x),
                                                         row_u, row_v, row_w, hit);
                if (point_depth[pixel] < triangle - in.threshold_m) {  // the kernel's choice
                    for (int c = 0; c < 3; ++c) out[c] = point_colour[3 * pixel + c];
                    continue;
                }
                const std::uint8_t* ca = f.colour + 3 * static_cast<std::int64_t>(hit.a);
                const std::uint8_t* cv = f.colour + 3 * static_cast<std::int64_t>(hit.v);
                const std::uint8_t* cd = f.colour + 3 * static_cast<std::int64_t>(hit.d);
                const float scale = 1.0f / hit.q;
                for (int c = 0; c < 3; ++c) {
                    const float mixed = (hit.wa * ca[c] + hit.wv * cv[c] + hit.wd * cd[c]) * scale;
                    out[c] = static_cast<std::uint8_t>(std::min(255.0f, mixed + 0.5f));
                }
            }
        }
    }
}

// Output-row bands of about equal work, one per thread: each row costs work_per_row, and each
// block's drawable vertices count at the middle of the base rows the block reaches (the
// corrected image is often emptier at the top or the bottom, so equal numbers of rows would
// leave one thread idle). Any split gives the same output.
void DepthCorrector::split_bands(int bands, std::int64_t work_per_row) {
    const int base_height = base_.height;
    band_begin_.assign(static_cast<std::size_t>(bands) + 1, base_height);
    band_begin_[0] = 0;
    if (bands == 1) return;
    row_work_.assign(static_cast<std::size_t>(base_height), work_per_row);
    std::int64_t total = work_per_row * base_height;
    for (std::size_t slot = 0; slot < block_row_min_.size(); ++slot) {
        const std::int64_t low = block_row_min_[slot], high = block_row_max_[slot];
        if (low > high || high < 0 || low >= base_height) continue;
        const std::int64_t middle = std::min<std::int64_t>(std::max<std::int64_t>((low + high) / 2, 0), base_height - 1);
        row_work_[middle] += block_vertices_[slot];
        total += block_vertices_[slot];
    }
    std::int64_t seen = 0;
    int band = 1;
    for (int row = 0; row < base_height && band < bands; ++row) {
        seen += row_work_[row];
        while (band < bands && seen * bands >= total * band) band_begin_[band++] = row + 1;
    }
}

// Step 1 for rows [row_begin, row_end): vertices, and the base rows each block reaches.
// Returns the index of the first bad input value (NaN, inf, < 0), or -1.
std::int64_t DepthCorrector::transform_rows(const Frame& f, int row_begin, int row_end) {
    const int width = camera_.width;
    const float units_to_m = static_cast<float>(f.depth.units_to_m);
    RowMap map;
    map.h00 = f.h[0];
    map.h10 = f.h[3];
    map.h20 = f.h[6];
    map.e0 = f.e[0];
    map.e1 = f.e[1];
    map.e2 = f.e[2];
    map.guard_x = static_cast<float>(base_.width + kGuardBandPx);
    map.guard_y = static_cast<float>(base_.height + kGuardBandPx);
    map.base_width = base_.width;
    map.base_height = base_.height;
    for (int v = row_begin; v < row_end; ++v) {
        const float vf = static_cast<float>(v);
        const float row0 = f.h[1] * vf + f.h[2];
        const float row1 = f.h[4] * vf + f.h[5];
        const float row2 = f.h[7] * vf + f.h[8];
        const std::int64_t row_start = static_cast<std::int64_t>(v) * width;
        float* z_camera = z_camera_.data() + row_start;
        std::int32_t* xs = x_fixed_.data() + row_start;
        std::int32_t* ys = y_fixed_.data() + row_start;
        float* zs = f.points_with_rows ? row_z_base_.data() : z_base_.data() + row_start;
        float* izs = inv_z_base_.data() + row_start;
        std::uint8_t* drawable = drawable_.data() + row_start;
        std::int32_t* targets =
            f.points_with_rows ? row_targets_.data() : point_target_.data() + row_start;
        const bool any_bad =
            f.depth.metres != nullptr
                ? transform_row_metres(f.stores, f.depth.metres + row_start, z_camera, xs, ys,
                                       zs, izs, drawable, targets, width, map, row0, row1, row2)
                : transform_row_units(f.stores, f.depth.units + row_start, units_to_m, z_camera,
                                      xs, ys, zs, izs, drawable, targets, width, map, row0, row1,
                                      row2);
        if (any_bad && f.depth.metres != nullptr) {  // uint16 depth is never bad
            for (int u = 0; u < width; ++u) {
                const float d = f.depth.metres[row_start + u];
                if (!(d >= 0.0f) || !(d <= kFloatMax)) return row_start + u;
            }
        }
        if (f.points_with_rows) {
            scatter_points(zs, targets, width, 0, base_.width * base_.height, f.depth_out,
                           avx2_kernels_enabled_);
        }
        // The quads above this row, while both rows are in cache; those above a task's first
        // row wait for the neighbouring task (correct() does them).
        if (f.quad_flags && v > row_begin) quad_flag_rows(f, v - 1, v);
        // The base rows reached by each block's vertices, one column of the next block included
        // (the block's last quads use it), rounded outwards.
        for (int block = 0; f.spans && block < blocks_per_row_; ++block) {
            const int begin = block * kBlockColumns;
            const int end = std::min(width, begin + kBlockColumns + 1);
            std::int32_t low, high, count;
            block_span(ys + begin, drawable + begin, end - begin, low, high, count);
            const std::size_t slot = static_cast<std::size_t>(v) * blocks_per_row_ + block;
            block_vertices_[slot] = count;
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
    // In mesh mode points go to buffers of their own and are merged at the end: a point takes
    // the pixel if no triangle covers it or if it is nearer than the triangles' depth by more
    // than the threshold (docs/correction.md). The same result as drawing every point after
    // every triangle, but each block's points are drawn while the block is in cache.
    float* point_depth = kMesh ? point_depth_.data() : depth_out;
    std::uint8_t* point_colour = kMesh ? point_colour_.data() : f.colour_out;
    if constexpr (kMesh) {
        std::fill(point_depth + band_begin * base_width, point_depth + band_end * base_width,
                  kInfinity);
    }
    const int height = camera_.height;
    for (int row = 0; row < height; ++row) {
        for (int block = 0; block < blocks_per_row_; ++block) {
            const std::size_t slot = static_cast<std::size_t>(row) * blocks_per_row_ + block;
            std::int32_t low = block_row_min_[slot];
            std::int32_t high = block_row_max_[slot];
            const bool quads = kMesh && row + 1 < height;
            if (quads) {
                low = std::min(low, block_row_min_[slot + blocks_per_row_]);
                high = std::max(high, block_row_max_[slot + blocks_per_row_]);
            }
            if (f.spans && (high < band_begin || low >= band_end)) continue;
            draw_block<kMesh, kColour>(f, row, block, band_begin, band_end, point_depth,
                                       point_colour);
        }
    }
    const float th = f.threshold_m;
    for (std::int64_t p = band_begin * base_width; p < band_end * base_width; ++p) {
        float z = depth_out[p];
        if constexpr (kMesh) {
            const float point = point_depth[p];
            if (point < z - th) {
                z = point;
                if constexpr (kColour) {
                    for (int c = 0; c < 3; ++c) f.colour_out[3 * p + c] = point_colour[3 * p + c];
                }
            }
        }
        depth_out[p] = z == kInfinity ? 0.0f : z;
    }
}

// Step 2 for one block of input row `row`: its quads' triangles (mesh) into f.depth_out, then its
// points into point_depth / point_colour (the output itself in splat mode).
template <bool kMesh, bool kColour>
void DepthCorrector::draw_block(const Frame& f, int row, int block, int band_begin, int band_end,
                                float* point_depth, std::uint8_t* point_colour) {
    const int width = camera_.width;
    const int base_width = base_.width;
    const int column_begin = block * kBlockColumns;
    const int column_end = std::min(width, column_begin + kBlockColumns);
    const std::int64_t row_start = static_cast<std::int64_t>(row) * width;
    const std::int32_t* xs = x_fixed_.data();
    const std::int32_t* ys = y_fixed_.data();
    const float* zs = z_base_.data();
    const std::uint8_t* drawable = drawable_.data();

    // Step 2b: the quads whose top-left corner is in this block.
    const int quad_end = std::min(column_end, width - 1);
    if (kMesh && row + 1 < camera_.height && quad_end > column_begin) {
        const float* inv_zs = inv_z_base_.data();
        float* depth_out = f.depth_out;
        auto vertex = [&](std::int64_t i) {
            return Vertex{xs[i], ys[i], zs[i], inv_zs[i], kColour ? f.colour + 3 * i : nullptr};
        };
        // Draws quad u's triangles one by one (draw_triangle clips to the band and the image).
        auto draw_quad = [&](int u, bool draw1, bool draw2) {
            const std::int64_t a = row_start + u;
            const Vertex va = vertex(a), vd = vertex(a + width + 1);
            if (draw1) {
                draw_triangle<kColour>(va, vertex(a + 1), vd, base_width, 0, base_width,
                                       band_begin, band_end, depth_out, f.colour_out);
            }
            if (draw2) {
                draw_triangle<kColour>(va, vd, vertex(a + width), base_width, 0, base_width,
                                       band_begin, band_end, depth_out, f.colour_out);
            }
        };
        QuadInputs in{xs, ys, zs, inv_zs, z_camera_.data(), drawable, row_start + column_begin,
                      quad_end - column_begin, width, base_width, band_begin, band_end,
                      f.threshold_m};
        QuadCandidates candidates;
        if constexpr (kColour) {
            // Colour is interpolated by draw_triangle only; the setup pass gives the depth tests.
            quad_setup(in, candidates);
            for (int k = 0; k < in.count; ++k) {
                const std::int32_t flags = candidates.flags[k];
                draw_quad(column_begin + k, (flags & 2) != 0, (flags & 4) != 0);
            }
        } else {
            quad_candidates(in, candidates);
            // The hits, in visiting order, compacted without branches (whether a window pixel
            // is hit is unpredictable); then the z-buffer updates for hits only.
            std::int32_t hit_pixel[QuadCandidates::kWindow * kBlockColumns];
            float hit_z[QuadCandidates::kWindow * kBlockColumns];
            int hits = 0;
            auto flush = [&] {
                for (int h = 0; h < hits; ++h) {
                    if (hit_z[h] < depth_out[hit_pixel[h]]) depth_out[hit_pixel[h]] = hit_z[h];
                }
                hits = 0;
            };
            for (int k = 0; k < in.count; ++k) {
                const std::int32_t flags = candidates.flags[k];
                if (flags & 1) {
                    // Rare: drawn now, so flush the hits before it to keep the visiting order.
                    flush();
                    draw_quad(column_begin + k, (flags & 2) != 0, (flags & 4) != 0);
                    continue;
                }
                for (int q = 0; q < QuadCandidates::kWindow; ++q) {
                    const std::int32_t pixel = candidates.pixel[q][k];
                    hit_pixel[hits] = pixel;
                    hit_z[hits] = candidates.z[q][k];
                    hits += static_cast<int>(pixel >= 0);
                }
            }
            flush();
        }
    }

    draw_points<kColour>(f, row, block, band_begin, band_end, point_depth, point_colour);
}

// Step 2a for one block of input row `row`: its points into point_depth / point_colour.
template <bool kColour>
void DepthCorrector::draw_points(const Frame& f, int row, int block, int band_begin,
                                 int band_end, float* point_depth, std::uint8_t* point_colour) {
    // Step 2a: points, to their nearest pixel (found by the vertex map), nearest wins.
    const int width = camera_.width;
    const int base_width = base_.width;
    const int column_begin = block * kBlockColumns;
    const int n = std::min(width, column_begin + kBlockColumns) - column_begin;
    const std::int64_t first = static_cast<std::int64_t>(row) * width + column_begin;
    const float* zs = z_base_.data();
    const std::int32_t* target = point_target_.data() + first;
    const std::int32_t band_low = band_begin * base_width, band_high = band_end * base_width;
    if constexpr (!kColour) {
        scatter_points(zs + first, target, n, band_low, band_high, point_depth,
                       avx2_kernels_enabled_);
    } else {
        for (int k = 0; k < n; ++k) {
            const float z = zs[first + k];
            const std::int32_t pixel = target[k];
            const bool in_band = pixel >= band_low && pixel < band_high;  // -1 (no pixel) is not
            if (!in_band || !(z < point_depth[pixel])) continue;
            point_depth[pixel] = z;
            for (int c = 0; c < 3; ++c) point_colour[3 * pixel + c] = f.colour[3 * (first + k) + c];
        }
    }
}

}  // namespace mutualmocap
