// Renders triangle meshes (bodies, a room) into what a depth camera and its ground truth see:
// depth in metres, a body-part label and an object id per pixel. For the synthetic world
// (docs/rendering.md): the tracker's training data, the paper's experiment, the demo.
#pragma once

#include <cstdint>
#include <mutex>
#include <vector>

#include "mutualmocap/intrinsics.hpp"
#include "mutualmocap/rigid.hpp"

namespace mutualmocap {

// One mesh to draw: vertices (x, y, z per vertex, metres, in the frame that camera_from_mesh
// maps from), triangles as vertex index triples, optional per-vertex labels (null: 0).
struct MeshView {
    const float* vertices = nullptr;
    int vertex_count = 0;
    const std::int32_t* triangles = nullptr;
    int triangle_count = 0;
    const std::uint8_t* vertex_labels = nullptr;
    // A closed mesh whose triangles wind counter-clockwise seen from outside (the OBJ
    // convention): triangles facing away from the camera are skipped, which the z-buffer would
    // hide anyway (not for a room seen from inside, nor for open meshes).
    bool cull_back_faces = false;
};

class MeshRenderer {
public:
    // Surfaces nearer than this to the camera centre are clipped away (a real sensor sees
    // nothing that close either).
    static constexpr double kNearM = 0.05;
    // Projected positions may lie this far outside the image; triangles reaching further are
    // clipped to it in the camera frame, so fixed-point coordinates stay small.
    static constexpr int kGuardBandPx = 4096;

    explicit MeshRenderer(const Intrinsics& camera);

    const Intrinsics& intrinsics() const { return camera_; }

    // Empties the image: no depth, label 0, object id 0.
    void clear();

    // Draws mesh (z-buffered against what is there). object_id marks its pixels (0 is "none",
    // so give meshes ids from 1). A pixel takes the label of the triangle vertex it is nearest
    // to (largest barycentric weight). Throws std::invalid_argument on bad input: a non-rigid
    // pose, a non-finite vertex, a triangle index out of range, negative counts.
    void draw(const MeshView& mesh, const Matrix4& camera_from_mesh, std::uint8_t object_id);

    // Copies the image out: depth (height x width, metres, 0 = nothing), labels and object ids
    // (height x width); any output pointer may be null.
    void read(float* depth_m, std::uint8_t* labels, std::uint8_t* object_ids) const;

private:
    struct ClipVertex {
        double x, y, z;  // camera frame, metres
        std::uint8_t label;
    };
    // A vertex projected into the image: position in 1/256 pixel, 1/z, label.
    struct ScreenVertex {
        std::int64_t x, y;
        double inv_z;
        std::uint8_t label;
    };
    ScreenVertex project(const ClipVertex& v) const;
    void draw_triangle(const ScreenVertex& a, const ScreenVertex& b, const ScreenVertex& c,
                       std::uint8_t object_id, bool cull_back_faces);
    void clip_and_draw(const ClipVertex (&triangle)[3], std::uint8_t object_id, bool cull_back_faces);

    // A renderer belongs to one thread at a time (the glue releases the GIL while drawing);
    // a second thread gets a clear error instead of a race on the buffers.
    std::unique_lock<std::mutex> claim(const char* what) const;

    Intrinsics camera_;
    mutable std::mutex busy_;
    std::vector<float> depth_;  // +inf = nothing
    std::vector<std::uint8_t> labels_;
    std::vector<std::uint8_t> ids_;
    // Per draw call, kept between calls so that drawing allocates only for a bigger mesh.
    std::vector<ClipVertex> points_;
    std::vector<ScreenVertex> screen_;  // valid where the vertex is inside every clipping plane
    std::vector<int> outside_;  // per vertex: the clipping planes it is outside of (bits)
};

}  // namespace mutualmocap
