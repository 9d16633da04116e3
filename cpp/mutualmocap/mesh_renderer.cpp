#include "mutualmocap/mesh_renderer.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

namespace mutualmocap {

namespace {

constexpr int kSubpixelBits = 8;  // fixed point: 1/256 pixel, as the depth corrector
constexpr double kSubpixel = 1 << kSubpixelBits;
constexpr float kInfinity = std::numeric_limits<float>::infinity();

struct Fixed {
    std::int64_t x, y;
};

// The top-left rule (docs/correction.md, step 2b): an edge i -> j of a positively oriented
// triangle owns the pixel centres on it if it is a top edge or a left edge.
std::int64_t edge_bias(const Fixed& i, const Fixed& j) {
    const bool top = (j.y == i.y) && (j.x > i.x);
    const bool left = j.y < i.y;
    return (top || left) ? 0 : -1;
}

std::int64_t edge_function(const Fixed& i, const Fixed& j, std::int64_t px, std::int64_t py) {
    return (j.x - i.x) * (py - i.y) - (j.y - i.y) * (px - i.x);
}

}  // namespace

MeshRenderer::MeshRenderer(const Intrinsics& camera) : camera_(camera) {
    camera_.validate("intrinsics");
    const std::size_t pixels = static_cast<std::size_t>(camera_.width) * camera_.height;
    depth_.assign(pixels, kInfinity);
    labels_.assign(pixels, 0);
    ids_.assign(pixels, 0);
}

std::unique_lock<std::mutex> MeshRenderer::claim(const char* what) const {
    std::unique_lock<std::mutex> busy(busy_, std::try_to_lock);
    if (!busy.owns_lock()) {
        throw std::logic_error(std::string("MeshRenderer.") + what +
                               ": the renderer is in use by another thread; use one renderer per thread");
    }
    return busy;
}

void MeshRenderer::clear() {
    const auto busy = claim("clear");
    std::fill(depth_.begin(), depth_.end(), kInfinity);
    std::fill(labels_.begin(), labels_.end(), std::uint8_t{0});
    std::fill(ids_.begin(), ids_.end(), std::uint8_t{0});
}

void MeshRenderer::read(float* depth_m, std::uint8_t* labels, std::uint8_t* object_ids) const {
    const auto busy = claim("read");
    const std::size_t pixels = depth_.size();
    if (depth_m != nullptr) {
        for (std::size_t p = 0; p < pixels; ++p) {
            depth_m[p] = depth_[p] == kInfinity ? 0.0f : depth_[p];
        }
    }
    if (labels != nullptr) std::copy(labels_.begin(), labels_.end(), labels);
    if (object_ids != nullptr) std::copy(ids_.begin(), ids_.end(), object_ids);
}

namespace {

// The clipping planes, as a·x + b·y + c·z >= 0 in the camera frame: the near plane, then the
// guard band's four sides (u >= -B, u <= W - 1 + B, v alike), which pass through the centre.
struct Planes {
    double a[5], b[5], c[5], d[5];

    Planes(const Intrinsics& k, double near_m, double band) {
        const double w = k.width - 1.0, h = k.height - 1.0;
        const double rows[5][4] = {{0.0, 0.0, 1.0, -near_m},
                                   {k.fx, 0.0, k.cx + band, 0.0},
                                   {-k.fx, 0.0, w + band - k.cx, 0.0},
                                   {0.0, k.fy, k.cy + band, 0.0},
                                   {0.0, -k.fy, h + band - k.cy, 0.0}};
        for (int i = 0; i < 5; ++i) {
            a[i] = rows[i][0];
            b[i] = rows[i][1];
            c[i] = rows[i][2];
            d[i] = rows[i][3];
        }
    }

    double distance(int i, double x, double y, double z) const {
        return a[i] * x + b[i] * y + c[i] * z + d[i];
    }

    // Bit i set: the point is outside plane i.
    int outside(double x, double y, double z) const {
        int mask = 0;
        for (int i = 0; i < 5; ++i) mask |= (distance(i, x, y, z) < 0.0 ? 1 : 0) << i;
        return mask;
    }
};

}  // namespace

void MeshRenderer::draw(const MeshView& mesh, const Matrix4& camera_from_mesh,
                        std::uint8_t object_id) {
    const auto busy = claim("draw");
    validate_rigid(camera_from_mesh, "camera_from_mesh");
    if (mesh.vertex_count < 0 || mesh.triangle_count < 0) {
        throw std::invalid_argument("mesh: expected non-negative vertex and triangle counts");
    }
    // 3 * count indexes the flat arrays as int: keep it from overflowing
    if (mesh.vertex_count > std::numeric_limits<int>::max() / 3 ||
        mesh.triangle_count > std::numeric_limits<int>::max() / 3) {
        throw std::invalid_argument("mesh: expected fewer than 715 million vertices and triangles");
    }
    if ((mesh.vertex_count > 0 && mesh.vertices == nullptr) ||
        (mesh.triangle_count > 0 && mesh.triangles == nullptr)) {
        throw std::invalid_argument("mesh: expected vertex and triangle data for the counts given");
    }
    // Check everything before drawing anything: a bad mesh leaves the image as it was.
    for (int i = 0; i < 3 * mesh.vertex_count; ++i) {
        if (!std::isfinite(mesh.vertices[i])) {
            std::ostringstream msg;
            msg << "vertices: expected finite coordinates, got " << mesh.vertices[i]
                << " at vertex " << i / 3;
            throw std::invalid_argument(msg.str());
        }
    }
    for (int i = 0; i < 3 * mesh.triangle_count; ++i) {
        const std::int32_t index = mesh.triangles[i];
        if (index < 0 || index >= mesh.vertex_count) {
            std::ostringstream msg;
            msg << "triangles: expected vertex indices in [0, " << mesh.vertex_count
                << "), got " << index << " in triangle " << i / 3;
            throw std::invalid_argument(msg.str());
        }
    }
    const Matrix4& m = camera_from_mesh;
    const Planes planes(camera_, kNearM, kGuardBandPx);
    std::vector<ClipVertex>& points = points_;
    std::vector<int>& outside = outside_;
    points.resize(static_cast<std::size_t>(mesh.vertex_count));
    outside.resize(points.size());
    screen_.resize(points.size());
    for (int i = 0; i < mesh.vertex_count; ++i) {
        const double x = mesh.vertices[3 * i], y = mesh.vertices[3 * i + 1],
                     z = mesh.vertices[3 * i + 2];
        ClipVertex& p = points[static_cast<std::size_t>(i)];
        p.x = m[0] * x + m[1] * y + m[2] * z + m[3];
        p.y = m[4] * x + m[5] * y + m[6] * z + m[7];
        p.z = m[8] * x + m[9] * y + m[10] * z + m[11];
        p.label = mesh.vertex_labels != nullptr ? mesh.vertex_labels[i] : 0;
        outside[static_cast<std::size_t>(i)] = planes.outside(p.x, p.y, p.z);
        if (outside[static_cast<std::size_t>(i)] == 0) screen_[static_cast<std::size_t>(i)] = project(p);
    }
    for (int t = 0; t < mesh.triangle_count; ++t) {
        const std::int32_t* tri = mesh.triangles + 3 * t;
        const int oa = outside[tri[0]], ob = outside[tri[1]], oc = outside[tri[2]];
        if ((oa & ob & oc) != 0) continue;  // all beyond one plane
        if ((oa | ob | oc) == 0) {
            draw_triangle(screen_[tri[0]], screen_[tri[1]], screen_[tri[2]], object_id, mesh.cull_back_faces);
        } else {
            const ClipVertex corners[3] = {points[tri[0]], points[tri[1]], points[tri[2]]};
            clip_and_draw(corners, object_id, mesh.cull_back_faces);
        }
    }
}

// Sutherland–Hodgman against the five planes, then a fan of triangles. A vertex made on an edge
// takes the label of the edge's nearer end.
void MeshRenderer::clip_and_draw(const ClipVertex (&triangle)[3], std::uint8_t object_id,
                                 bool cull_back_faces) {
    const Planes planes(camera_, kNearM, kGuardBandPx);
    ClipVertex polygon[8], next[8];
    int count = 3;
    std::copy(triangle, triangle + 3, polygon);
    for (int plane = 0; plane < 5 && count > 0; ++plane) {
        int kept = 0;
        for (int i = 0; i < count; ++i) {
            const ClipVertex& p = polygon[i];
            const ClipVertex& q = polygon[(i + 1) % count];
            const double dp = planes.distance(plane, p.x, p.y, p.z);
            const double dq = planes.distance(plane, q.x, q.y, q.z);
            if (dp >= 0.0) next[kept++] = p;
            if ((dp >= 0.0) != (dq >= 0.0)) {
                const double t = dp / (dp - dq);
                ClipVertex r;
                r.x = p.x + t * (q.x - p.x);
                r.y = p.y + t * (q.y - p.y);
                r.z = p.z + t * (q.z - p.z);
                r.label = t < 0.5 ? p.label : q.label;
                next[kept++] = r;
            }
        }
        count = kept;
        std::copy(next, next + count, polygon);
    }
    for (int i = 1; i + 1 < count; ++i) {
        draw_triangle(project(polygon[0]), project(polygon[i]), project(polygon[i + 1]), object_id,
                      cull_back_faces);
    }
}

MeshRenderer::ScreenVertex MeshRenderer::project(const ClipVertex& v) const {
    const double inv_z = 1.0 / v.z;
    const double u = camera_.fx * v.x * inv_z + camera_.cx;
    const double w = camera_.fy * v.y * inv_z + camera_.cy;
    return ScreenVertex{static_cast<std::int64_t>(std::floor(u * kSubpixel + 0.5)),
                        static_cast<std::int64_t>(std::floor(w * kSubpixel + 0.5)), inv_z, v.label};
}

// Rasterises one triangle in front of the camera and inside the guard band: pixel centres,
// top-left rule on positions snapped to 1/256 pixel, perspective-correct depth.
void MeshRenderer::draw_triangle(const ScreenVertex& a, const ScreenVertex& b,
                                 const ScreenVertex& c, std::uint8_t object_id, bool cull_back_faces) {
    const ScreenVertex* v[3] = {&a, &b, &c};
    std::int64_t area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    // Counter-clockwise seen from outside and facing the camera (OpenCV axes: y down) gives a
    // negative area in the image, so a positive one faces away.
    if (area == 0 || (cull_back_faces && area > 0)) return;
    if (area < 0) {  // both windings are drawn; the z-buffer keeps the visible side
        std::swap(v[1], v[2]);
        area = -area;
    }
    const Fixed p[3] = {{v[0]->x, v[0]->y}, {v[1]->x, v[1]->y}, {v[2]->x, v[2]->y}};
    const auto ceil_pixel = [](std::int64_t f) { return (f + (1 << kSubpixelBits) - 1) >> kSubpixelBits; };
    const std::int64_t x0 = std::max<std::int64_t>(0, ceil_pixel(std::min({p[0].x, p[1].x, p[2].x})));
    const std::int64_t x1 = std::min<std::int64_t>(camera_.width - 1, std::max({p[0].x, p[1].x, p[2].x}) >> kSubpixelBits);
    const std::int64_t y0 = std::max<std::int64_t>(0, ceil_pixel(std::min({p[0].y, p[1].y, p[2].y})));
    const std::int64_t y1 = std::min<std::int64_t>(camera_.height - 1, std::max({p[0].y, p[1].y, p[2].y}) >> kSubpixelBits);
    if (x0 > x1 || y0 > y1) return;  // most small triangles of a body cover no pixel centre
    const std::int64_t bias0 = edge_bias(p[1], p[2]);
    const std::int64_t bias1 = edge_bias(p[2], p[0]);
    const std::int64_t bias2 = edge_bias(p[0], p[1]);
    const float area_f = static_cast<float>(area);
    const float inv_z0 = static_cast<float>(v[0]->inv_z), inv_z1 = static_cast<float>(v[1]->inv_z),
                inv_z2 = static_cast<float>(v[2]->inv_z);
    // Edge functions step by a constant per pixel: E_ij(x + 1) = E_ij(x) − 256 (y_j − y_i).
    // (a multiplication: shifting a negative value left is undefined in C++17)
    constexpr std::int64_t kPixel = std::int64_t{1} << kSubpixelBits;
    const std::int64_t step0 = -(p[2].y - p[1].y) * kPixel;
    const std::int64_t step1 = -(p[0].y - p[2].y) * kPixel;
    const std::int64_t step2 = -(p[1].y - p[0].y) * kPixel;
    for (std::int64_t y = y0; y <= y1; ++y) {
        const std::int64_t py = y << kSubpixelBits;
        const std::int64_t px0 = x0 << kSubpixelBits;
        std::int64_t w0 = edge_function(p[1], p[2], px0, py) - step0;
        std::int64_t w1 = edge_function(p[2], p[0], px0, py) - step1;
        std::int64_t w2 = edge_function(p[0], p[1], px0, py) - step2;
        for (std::int64_t x = x0; x <= x1; ++x) {
            w0 += step0;
            w1 += step1;
            w2 += step2;
            if (w0 + bias0 < 0 || w1 + bias1 < 0 || w2 + bias2 < 0) continue;
            // In float: the weights' relative rounding (2^-24) moves z by far less than a micrometre.
            const float q = static_cast<float>(w0) * inv_z0 + static_cast<float>(w1) * inv_z1 +
                            static_cast<float>(w2) * inv_z2;
            const float z = area_f / q;
            const std::size_t pixel = static_cast<std::size_t>(y * camera_.width + x);
            if (!(z < depth_[pixel])) continue;
            depth_[pixel] = z;
            ids_[pixel] = object_id;
            const int nearest = w0 >= w1 ? (w0 >= w2 ? 0 : 2) : (w1 >= w2 ? 1 : 2);
            labels_[pixel] = v[nearest]->label;
        }
    }
}

}  // namespace mutualmocap
