// The paper's depth image correction (§3.2): re-render a depth frame from a virtual Base camera,
// by point splatting ("coordinate transformation") or by meshing the depth grid with the
// paper's depth-difference threshold ("hole filling"). docs/correction.md is the specification.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "mutualmocap/intrinsics.hpp"
#include "mutualmocap/rigid.hpp"

namespace mutualmocap {

class ThreadPool;

enum class FillMode { kSplat, kMesh };

FillMode parse_fill_mode(const std::string& name);  // "splat" | "mesh", else invalid_argument

// A depth image in the caller's memory: (height, width), row-major, contiguous. Exactly one of
// metres / units is set; units are uint16 counts of units_to_m metres (0.001 for millimetres).
struct DepthImage {
    const float* metres = nullptr;
    const std::uint16_t* units = nullptr;
    double units_to_m = 0.001;
    int width = 0;
    int height = 0;
};

// A colour image (height, width, 3) uint8, row-major, contiguous; data may be null for none.
struct ColourImage {
    const std::uint8_t* data = nullptr;
    int width = 0;
    int height = 0;
};

class DepthCorrector {
public:
    // Points nearer than this to the Base camera's centre are not drawn: they would project to
    // absurd positions and are never part of a scene a body tracker should see.
    static constexpr float kNearM = 0.01f;
    // Projected vertices may lie this many pixels outside the output image and still take part
    // in triangles; beyond it a triangle is a sliver from a point grazing the Base's image plane.
    static constexpr int kGuardBandPx = 4096;
    // Depth differences are compared in float32; this allowance (1 µm) makes millimetre data
    // lying exactly at the threshold count as within it.
    static constexpr float kThresholdAllowanceM = 1e-6f;
    static constexpr int kBlockColumns = 64;

    // threshold_m: the paper's th (metres, > 0, finite), used by kMesh only. threads in [1, 64].
    DepthCorrector(const Intrinsics& camera, const Intrinsics& base, FillMode fill,
                   double threshold_m, int threads);
    ~DepthCorrector();
    DepthCorrector(const DepthCorrector&) = delete;
    DepthCorrector& operator=(const DepthCorrector&) = delete;

    const Intrinsics& camera_intrinsics() const { return camera_; }
    const Intrinsics& base_intrinsics() const { return base_; }
    FillMode fill() const { return fill_; }
    double threshold_m() const { return threshold_m_; }
    int threads() const;

    // Renders `depth` (seen by the camera) from the Base camera. camera_from_base is the paper's
    // M_CB (Eq. 5). Writes depth_out (base height x width, metres, 0 = none) and, when both
    // colour and colour_out are given, colour_out (base height x width x 3, black = none).
    // Throws std::invalid_argument on bad input (sizes, NaN/inf/negative depth, non-rigid pose)
    // before writing anything.
    // One call at a time per corrector (a concurrent call throws std::logic_error).
    void correct(const DepthImage& depth, const ColourImage& colour,
                 const Matrix4& camera_from_base, float* depth_out,
                 std::uint8_t* colour_out);

    // Mesh frames whose Base sits at the camera (a pure rotation, the default `level` Base) take
    // the rotation path: rasterised in the input image, exact for rays, faster
    // (docs/correction.md, "Pure rotations"). Tests and benchmarks turn it off to compare.
    void set_rotation_path(bool enabled) { rotation_path_enabled_ = enabled; }
    // On AVX2 CPUs without AVX-512, the rotation path's pixel kernel and the points' scatter
    // are written by hand for AVX2 (bit-identical to the compiler's loop and the scalar loop);
    // tests turn them off to compare.
    void set_avx2_kernels(bool enabled) { avx2_kernels_enabled_ = enabled; }
    // Whether this CPU takes those kernels (when enabled).
    static bool avx2_kernels_available();
    // Whether the last successful correct() took the rotation path.
    bool used_rotation_path() const { return used_rotation_path_; }

private:
    struct Frame;
    struct RotationMap;
    [[noreturn]] void throw_bad_depth(const DepthImage& depth, std::int64_t pixel) const;
    bool output_overlaps_input(const DepthImage& depth, const float* depth_out) const;
    bool is_identity(const Matrix4& camera_from_base) const;
    void copy_identity(const DepthImage& depth, const ColourImage& colour, float* depth_out,
                       std::uint8_t* colour_out) const;
    bool rotation_map(const Matrix4& base_from_camera, const Frame& frame,
                      RotationMap& map) const;
    void quad_flag_rows(const Frame& frame, int row_begin, int row_end);
    template <bool kColour>
    void draw_band_rotation(const Frame& frame, const RotationMap& map, int band_begin,
                            int band_end);
    template <bool kColour>
    void draw_points(const Frame& frame, int row, int block, int band_begin, int band_end,
                     float* point_depth, std::uint8_t* point_colour);
    std::int64_t transform_rows(const Frame& frame, int row_begin, int row_end);
    void split_bands(int bands, std::int64_t work_per_row);
    template <bool kMesh, bool kColour>
    void draw_band(const Frame& frame, int band_begin, int band_end);
    template <bool kMesh, bool kColour>
    void draw_block(const Frame& frame, int row, int block, int band_begin, int band_end,
                    float* point_depth, std::uint8_t* point_colour);

    Intrinsics camera_;
    Intrinsics base_;
    FillMode fill_;
    double threshold_m_;
    std::unique_ptr<ThreadPool> pool_;
    std::mutex busy_;

    // Per input pixel (the vertices), reused every frame.
    std::vector<std::int32_t> x_fixed_;   // 1/256 pixel in the base image
    std::vector<std::int32_t> y_fixed_;
    std::vector<float> z_base_;           // depth in the base camera, metres
    std::vector<float> inv_z_base_;
    std::vector<float> z_camera_;         // input depth, metres (0 = none)
    std::vector<std::uint8_t> drawable_;  // 1 = has depth and projects into the guard band
    std::vector<std::int32_t> point_target_;  // the point's pixel in the base image, -1 = none
    std::vector<float> row_z_base_;           // z_base_ and point_target_ of one row (Frame::
    std::vector<std::int32_t> row_targets_;   // points_with_rows)
    // Per input row and block of kBlockColumns vertices: the base rows its vertices reach.
    int blocks_per_row_ = 0;
    std::vector<std::int32_t> block_row_min_;
    std::vector<std::int32_t> block_row_max_;
    std::vector<std::int32_t> block_vertices_;  // drawable vertices per block
    // Rotation path: per quad (indexed by its top-left vertex) bit 0 = T1 drawn, bit 1 = T2.
    std::vector<std::int32_t> quad_flags_;
    bool rotation_path_enabled_ = true;
    bool used_rotation_path_ = false;
    bool avx2_kernels_enabled_ = true;
    // Mesh mode: the points' own z-buffer (base image), merged with the triangles' at the end.
    std::vector<float> point_depth_;
    std::vector<std::uint8_t> point_colour_;
    // The output-row bands of the threads: band i is rows [band_begin_[i], band_begin_[i + 1]).
    std::vector<int> band_begin_;
    std::vector<std::int64_t> row_work_;
    // First bad input pixel found by each transform task (-1 = none).
    std::vector<std::int64_t> first_bad_pixel_;
};

}  // namespace mutualmocap
