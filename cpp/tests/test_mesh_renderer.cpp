#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <stdexcept>
#include <vector>

#include "mutualmocap/mesh_renderer.hpp"
#include "test_helpers.hpp"

using mutualmocap::Matrix4;
using mutualmocap::MeshRenderer;
using mutualmocap::MeshView;

namespace {

struct Mesh {
    std::vector<float> vertices;
    std::vector<std::int32_t> triangles;
    std::vector<std::uint8_t> labels;

    MeshView view() const {
        MeshView v;
        v.vertices = vertices.data();
        v.vertex_count = static_cast<int>(vertices.size() / 3);
        v.triangles = triangles.data();
        v.triangle_count = static_cast<int>(triangles.size() / 3);
        v.vertex_labels = labels.empty() ? nullptr : labels.data();
        return v;
    }
};

// An n x n grid of squares (two triangles each) on the plane z = depth + slope_x * x, spanning
// [x0, x1] x [y0, y1] in the camera frame; vertex labels 1 left of x = 0, 2 right of it.
Mesh grid_plane(int n, double x0, double x1, double y0, double y1, double depth, double slope_x) {
    Mesh m;
    for (int j = 0; j <= n; ++j) {
        for (int i = 0; i <= n; ++i) {
            const double x = x0 + (x1 - x0) * i / n, y = y0 + (y1 - y0) * j / n;
            m.vertices.push_back(static_cast<float>(x));
            m.vertices.push_back(static_cast<float>(y));
            m.vertices.push_back(static_cast<float>(depth + slope_x * x));
            m.labels.push_back(x < 0 ? 1 : 2);
        }
    }
    for (int j = 0; j < n; ++j) {
        for (int i = 0; i < n; ++i) {
            const int a = j * (n + 1) + i, b = a + 1, c = a + n + 1, d = c + 1;
            m.triangles.insert(m.triangles.end(), {a, b, d, a, d, c});
        }
    }
    return m;
}

struct Image {
    std::vector<float> depth;
    std::vector<std::uint8_t> labels, ids;
};

Image read(const MeshRenderer& r) {
    const auto& k = r.intrinsics();
    const std::size_t n = static_cast<std::size_t>(k.width) * k.height;
    Image im{std::vector<float>(n), std::vector<std::uint8_t>(n), std::vector<std::uint8_t>(n)};
    r.read(im.depth.data(), im.labels.data(), im.ids.data());
    return im;
}

const mutualmocap::Intrinsics kCamera = mmtest::intrinsics(100.0, 100.0, 39.5, 29.5, 80, 60);

}  // namespace

TEST(MeshRenderer, FrontoParallelPlaneAtItsDepthWithoutCracks) {
    MeshRenderer r(kCamera);
    // 2 m away, wider than the view: every pixel is covered exactly by the plane's grid.
    const Mesh plane = grid_plane(37, -3.0, 3.0, -2.5, 2.5, 2.0, 0.0);
    r.draw(plane.view(), mutualmocap::identity4(), 7);
    const Image im = read(r);
    for (std::size_t p = 0; p < im.depth.size(); ++p) {
        ASSERT_NEAR(im.depth[p], 2.0f, 1e-6f) << "pixel " << p;
        ASSERT_EQ(im.ids[p], 7) << "pixel " << p;
        const double x = (static_cast<double>(p % 80) - 39.5) / 100.0 * 2.0;  // the point seen
        if (std::fabs(x) > 0.2) ASSERT_EQ(im.labels[p], x < 0 ? 1 : 2) << "pixel " << p;
    }
}

TEST(MeshRenderer, TiltedPlaneIsPerspectiveCorrect) {
    MeshRenderer r(kCamera);
    const double slope = 0.4;  // z = 2 + 0.4 x
    const Mesh plane = grid_plane(9, -4.0, 4.0, -3.0, 3.0, 2.0, slope);
    r.draw(plane.view(), mutualmocap::identity4(), 1);
    const Image im = read(r);
    for (int v = 0; v < 60; ++v) {
        for (int u = 0; u < 80; ++u) {
            // the ray (a, b, 1) meets z = 2 + slope x at z = 2 / (1 - slope a)
            const double a = (u - 39.5) / 100.0;
            const double expected = 2.0 / (1.0 - slope * a);
            // vertices snap to 1/256 pixel: up to 1/512 pixel of the depth's slope (8 mm/px)
            ASSERT_NEAR(im.depth[v * 80 + u], expected, 3e-5) << u << "," << v;
        }
    }
}

TEST(MeshRenderer, NearerSurfaceWinsAndClearEmpties) {
    MeshRenderer r(kCamera);
    const Mesh far = grid_plane(4, -3.0, 3.0, -3.0, 3.0, 3.0, 0.0);
    const Mesh near = grid_plane(4, -0.2, 0.2, -0.2, 0.2, 1.0, 0.0);
    r.draw(near.view(), mutualmocap::identity4(), 2);
    r.draw(far.view(), mutualmocap::identity4(), 1);  // drawn after, hidden where near is
    Image im = read(r);
    EXPECT_FLOAT_EQ(im.depth[30 * 80 + 40], 1.0f);
    EXPECT_EQ(im.ids[30 * 80 + 40], 2);
    EXPECT_FLOAT_EQ(im.depth[5 * 80 + 5], 3.0f);
    EXPECT_EQ(im.ids[5 * 80 + 5], 1);
    r.clear();
    im = read(r);
    for (std::size_t p = 0; p < im.depth.size(); ++p) {
        ASSERT_EQ(im.depth[p], 0.0f);
        ASSERT_EQ(im.ids[p], 0);
    }
}

TEST(MeshRenderer, FloorThroughTheNearPlaneIsClipped) {
    // A floor 1.5 m below a camera looking level along +z (camera y down): y = +1.5, from
    // behind the camera to 20 m ahead. Pixels below the horizon see it at z = 1.5 fy / (v - cy).
    MeshRenderer r(kCamera);
    Mesh floor;
    floor.vertices = {-20.0f, 1.5f, -5.0f, 20.0f, 1.5f, -5.0f, 20.0f, 1.5f, 20.0f, -20.0f, 1.5f, 20.0f};
    floor.triangles = {0, 1, 2, 0, 2, 3};
    r.draw(floor.view(), mutualmocap::identity4(), 3);
    const Image im = read(r);
    for (int v = 0; v < 60; ++v) {
        for (int u = 0; u < 80; ++u) {
            const float z = im.depth[v * 80 + u];
            const double expected = v > 29.5 ? 1.5 * 100.0 / (v - 29.5) : 0.0;
            if (expected > 0.0 && expected < 19.0) {
                ASSERT_NEAR(z, expected, 1e-4 * expected) << u << "," << v;
            } else if (expected == 0.0) {
                ASSERT_EQ(z, 0.0f) << u << "," << v;
            }
        }
    }
}

TEST(MeshRenderer, PoseMovesTheMesh) {
    MeshRenderer r(kCamera);
    const Mesh plane = grid_plane(6, -3.0, 3.0, -3.0, 3.0, 0.0, 0.0);  // z = 0 in its own frame
    r.draw(plane.view(), mmtest::translation(0.0, 0.0, 2.5), 1);
    EXPECT_NEAR(read(r).depth[30 * 80 + 40], 2.5f, 1e-6f);
}

TEST(MeshRenderer, BadInputThrowsAndDrawsNothing) {
    MeshRenderer r(kCamera);
    Mesh plane = grid_plane(2, -1.0, 1.0, -1.0, 1.0, 2.0, 0.0);
    plane.triangles.back() = 99;
    EXPECT_THROW(r.draw(plane.view(), mutualmocap::identity4(), 1), std::invalid_argument);
    plane = grid_plane(2, -1.0, 1.0, -1.0, 1.0, 2.0, 0.0);
    plane.vertices[4] = std::nanf("");
    try {
        r.draw(plane.view(), mutualmocap::identity4(), 1);
        FAIL() << "no throw";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("vertex 1"), std::string::npos) << e.what();
    }
    Matrix4 scaled = mutualmocap::identity4();
    scaled[0] = 2.0;
    plane = grid_plane(2, -1.0, 1.0, -1.0, 1.0, 2.0, 0.0);
    EXPECT_THROW(r.draw(plane.view(), scaled, 1), std::invalid_argument);
    for (float z : read(r).depth) ASSERT_EQ(z, 0.0f);  // nothing was drawn
}

TEST(MeshRenderer, FuzzedTrianglesStayFinite) {
    std::mt19937 rng(3u);
    std::uniform_real_distribution<double> coordinate(-1.0, 1.0);
    MeshRenderer r(mmtest::intrinsics(40.0, 55.0, 20.0, 14.0, 41, 31));
    for (int round = 0; round < 300; ++round) {
        Mesh m;
        const double scale = std::pow(10.0, std::uniform_real_distribution<double>(-3.0, 4.0)(rng));
        for (int i = 0; i < 30; ++i) {
            for (int c = 0; c < 3; ++c) m.vertices.push_back(static_cast<float>(scale * coordinate(rng)));
            m.labels.push_back(static_cast<std::uint8_t>(i));
        }
        std::uniform_int_distribution<int> index(0, 29);
        for (int t = 0; t < 40; ++t) {
            for (int c = 0; c < 3; ++c) m.triangles.push_back(index(rng));
        }
        r.clear();
        ASSERT_NO_THROW(r.draw(m.view(), mmtest::random_rigid(rng, scale), 1)) << "round " << round;
        for (float z : read(r).depth) {
            ASSERT_TRUE(std::isfinite(z) && z >= 0.0f) << "round " << round;
            if (z > 0.0f) ASSERT_GE(z, 0.99f * MeshRenderer::kNearM) << "round " << round;
        }
    }
}
