#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "mutualmocap/depth_corrector.hpp"
#include "test_helpers.hpp"

using mutualmocap::ColourImage;
using mutualmocap::DepthCorrector;
using mutualmocap::DepthImage;
using mutualmocap::FillMode;
using mutualmocap::Intrinsics;
using mutualmocap::Matrix4;
using mutualmocap::compose;
using mutualmocap::identity4;
using mutualmocap::invert_rigid;

namespace {

const FillMode kModes[] = {FillMode::kSplat, FillMode::kMesh};

const char* mode_name(FillMode m) { return m == FillMode::kMesh ? "mesh" : "splat"; }

std::vector<float> random_depth(std::mt19937& rng, int w, int h, double zero_fraction,
                                float lo, float hi) {
    std::uniform_real_distribution<float> depth(lo, hi);
    std::bernoulli_distribution zero(zero_fraction);
    std::vector<float> d(static_cast<std::size_t>(w) * h);
    for (float& x : d) x = zero(rng) ? 0.0f : depth(rng);
    return d;
}

// A 48x36 scene and one pose for each path: the identity copy, the rotation path (a Base at
// the camera) and the general path (a Base 5 cm away).
struct EveryPath {
    static constexpr int kWidth = 48, kHeight = 36;
    Intrinsics k = mmtest::intrinsics(40, 40, 23.5, 17.5, kWidth, kHeight);
    std::vector<float> depth;
    std::vector<Matrix4> poses;
};

EveryPath every_path(unsigned seed) {
    EveryPath e;
    std::mt19937 rng(seed);
    e.depth = random_depth(rng, EveryPath::kWidth, EveryPath::kHeight, 0.2, 1.0f, 3.0f);
    Matrix4 moved = mmtest::rot_z(mmtest::deg(12));
    moved[3] = 0.05;
    e.poses = {identity4(), mmtest::rot_z(mmtest::deg(12)), moved};
    return e;
}

std::vector<std::uint8_t> random_colour(std::mt19937& rng, int w, int h) {
    std::uniform_int_distribution<int> c(0, 255);
    std::vector<std::uint8_t> rgb(static_cast<std::size_t>(w) * h * 3);
    for (auto& x : rgb) x = static_cast<std::uint8_t>(c(rng));
    return rgb;
}

// Renders with the given base_from_camera (the tests think in that direction; the API takes
// camera_from_base).
std::vector<float> render(DepthCorrector& c, const DepthImage& depth,
                          const Matrix4& base_from_camera, const ColourImage& colour = {},
                          std::vector<std::uint8_t>* colour_out = nullptr) {
    const Intrinsics& k = c.base_intrinsics();
    std::vector<float> out(static_cast<std::size_t>(k.width) * k.height, -123.0f);
    std::uint8_t* rgb = nullptr;
    if (colour_out != nullptr) {
        colour_out->assign(out.size() * 3, 77);
        rgb = colour_out->data();
    }
    c.correct(depth, colour, invert_rigid(base_from_camera), out.data(), rgb);
    return out;
}

template <typename F>
void expect_invalid(F&& f, const std::string& fragment) {
    try {
        f();
        ADD_FAILURE() << "expected std::invalid_argument containing \"" << fragment << "\"";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos)
            << "message: " << e.what() << "\nexpected to contain: " << fragment;
    }
}

}  // namespace

TEST(ParseFillMode, Names) {
    EXPECT_EQ(mutualmocap::parse_fill_mode("splat"), FillMode::kSplat);
    EXPECT_EQ(mutualmocap::parse_fill_mode("mesh"), FillMode::kMesh);
    EXPECT_THROW(mutualmocap::parse_fill_mode("Mesh"), std::invalid_argument);
    EXPECT_THROW(mutualmocap::parse_fill_mode(""), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// Identity pose: lossless.

TEST(DepthCorrector, IdentityIsBitExactMetres) {
    const int w = 150, h = 37;  // several blocks of 64 columns, a partial last block
    const Intrinsics k = mmtest::intrinsics(120.0, 118.0, 74.3, 18.1, w, h);
    std::mt19937 rng(1);
    const std::vector<float> depth = random_depth(rng, w, h, 0.2, 0.05f, 20.0f);
    const std::vector<std::uint8_t> rgb = random_colour(rng, w, h);
    for (FillMode mode : kModes) {
        for (int threads : {1, 3}) {
            DepthCorrector c(k, k, mode, 0.05, threads);
            std::vector<std::uint8_t> rgb_out;
            const std::vector<float> out = render(c, mmtest::metres_image(depth, w, h),
                                                  identity4(), ColourImage{rgb.data(), w, h},
                                                  &rgb_out);
            EXPECT_TRUE(mmtest::bit_equal(out, depth)) << mode_name(mode) << " threads " << threads;
            for (std::size_t p = 0; p < depth.size(); ++p) {
                for (int ch = 0; ch < 3; ++ch) {
                    const std::uint8_t want = depth[p] > 0.0f ? rgb[3 * p + ch] : 0;
                    ASSERT_EQ(rgb_out[3 * p + ch], want)
                        << mode_name(mode) << " pixel " << p << " channel " << ch;
                }
            }
            // Without colour too.
            const std::vector<float> plain =
                render(c, mmtest::metres_image(depth, w, h), identity4());
            EXPECT_TRUE(mmtest::bit_equal(plain, depth)) << mode_name(mode);
        }
    }
}

TEST(DepthCorrector, IdentityIsBitExactUnits) {
    const int w = 70, h = 20;
    const Intrinsics k = mmtest::intrinsics(60.0, 60.0, 34.5, 9.5, w, h);
    std::mt19937 rng(2);
    std::uniform_int_distribution<int> units(0, 65535);
    std::bernoulli_distribution zero(0.25);
    std::vector<std::uint16_t> depth(static_cast<std::size_t>(w) * h);
    for (auto& u : depth) u = zero(rng) ? 0 : static_cast<std::uint16_t>(std::max(10, units(rng)));
    depth[0] = 10;      // exactly kNearM
    depth[1] = 65535;
    std::vector<float> expected(depth.size());
    for (std::size_t i = 0; i < depth.size(); ++i) {
        expected[i] = static_cast<float>(depth[i]) * 0.001f;
    }
    for (FillMode mode : kModes) {
        DepthCorrector c(k, k, mode, 0.1, 2);
        const std::vector<float> out = render(c, mmtest::units_image(depth, w, h), identity4());
        EXPECT_TRUE(mmtest::bit_equal(out, expected)) << mode_name(mode);
    }
}

// ---------------------------------------------------------------------------------------------
// Analytic geometry.

TEST(DepthCorrector, FrontoParallelPlaneTranslatedAlongZ) {
    const int w = 64, h = 48;
    const Intrinsics k = mmtest::intrinsics(50.0, 50.0, 31.5, 23.5, w, h);
    const float d = 1.5f;
    const std::vector<float> depth(static_cast<std::size_t>(w) * h, d);
    for (double tz : {0.3, -0.5, 2.0}) {
        for (FillMode mode : kModes) {
            DepthCorrector c(k, k, mode, 0.05, 2);
            const std::vector<float> out =
                render(c, mmtest::metres_image(depth, w, h), mmtest::translation(0, 0, tz));
            int filled = 0;
            for (int v = 0; v < h; ++v) {
                for (int u = 0; u < w; ++u) {
                    const float z = out[v * w + u];
                    if (z > 0.0f) {
                        ++filled;
                        EXPECT_NEAR(z, d + tz, 1e-3) << mode_name(mode) << " tz " << tz << " at "
                                                     << v << "," << u;
                    } else {
                        EXPECT_EQ(z, 0.0f);
                    }
                }
            }
            // Image centre is always covered; mesh fills everything the camera sees.
            EXPECT_GT(out[(h / 2) * w + w / 2], 0.0f) << mode_name(mode) << " tz " << tz;
            if (mode == FillMode::kMesh) {
                // Pixels whose ray hits the plane inside the camera's view.
                const double s = (d + tz) / d;  // image scale from base to camera
                for (int v = 0; v < h; ++v) {
                    for (int u = 0; u < w; ++u) {
                        const double uc = (u - k.cx) * s + k.cx, vc = (v - k.cy) * s + k.cy;
                        if (uc >= 0.01 && uc <= w - 1.01 && vc >= 0.01 && vc <= h - 1.01) {
                            EXPECT_GT(out[v * w + u], 0.0f)
                                << "mesh hole at " << v << "," << u << " tz " << tz;
                        }
                    }
                }
            }
            if (tz < 0) {
                // Zooming in: splat leaves holes, mesh fills them all.
                if (mode == FillMode::kMesh) EXPECT_EQ(filled, w * h);
                else EXPECT_LT(filled, w * h);
            }
        }
    }
}

TEST(DepthCorrector, TiltedPlaneUnderRollAndPitch) {
    const int w = 64, h = 48;
    const Intrinsics kin = mmtest::intrinsics(40.0, 40.0, 31.5, 23.5, w, h);
    const Intrinsics kout = mmtest::intrinsics(160.0, 160.0, 31.5, 23.5, w, h);
    // Plane n . X = c in the camera frame.
    double n[3] = {0.2, -0.1, 1.0};
    const double norm = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    for (double& x : n) x /= norm;
    const double c0 = 2.0;
    std::vector<float> depth(static_cast<std::size_t>(w) * h);
    for (int v = 0; v < h; ++v) {
        for (int u = 0; u < w; ++u) {
            const double rx = (u - kin.cx) / kin.fx, ry = (v - kin.cy) / kin.fy;
            depth[v * w + u] = static_cast<float>(c0 / (n[0] * rx + n[1] * ry + n[2]));
        }
    }
    Matrix4 base_from_camera = compose(mmtest::rot_z(mmtest::deg(20)), mmtest::rot_x(mmtest::deg(10)));
    base_from_camera[3] = 0.05;
    base_from_camera[7] = -0.02;
    base_from_camera[11] = 0.1;
    // The plane in the base frame: (R n) . X_b = c + (R n) . t.
    double nb[3];
    for (int i = 0; i < 3; ++i) {
        nb[i] = base_from_camera[4 * i] * n[0] + base_from_camera[4 * i + 1] * n[1] +
                base_from_camera[4 * i + 2] * n[2];
    }
    const double cb = c0 + nb[0] * base_from_camera[3] + nb[1] * base_from_camera[7] +
                      nb[2] * base_from_camera[11];
    DepthCorrector c(kin, kout, FillMode::kMesh, 0.1, 2);
    const std::vector<float> out = render(c, mmtest::metres_image(depth, w, h), base_from_camera);
    int checked = 0;
    double worst = 0.0;
    const int margin = 2;
    for (int v = margin; v < h - margin; ++v) {
        for (int u = margin; u < w - margin; ++u) {
            const float z = out[v * w + u];
            EXPECT_GT(z, 0.0f) << "hole at " << v << "," << u;
            if (!(z > 0.0f)) continue;
            const double rx = (u - kout.cx) / kout.fx, ry = (v - kout.cy) / kout.fy;
            const double expected = cb / (nb[0] * rx + nb[1] * ry + nb[2]);
            worst = std::max(worst, std::fabs(z - expected));
            EXPECT_NEAR(z, expected, 1e-3) << "at " << v << "," << u;
            ++checked;
        }
    }
    EXPECT_EQ(checked, (w - 2 * margin) * (h - 2 * margin));
    RecordProperty("worst_error_m", std::to_string(worst));
}

TEST(DepthCorrector, NinetyDegreeRollRotatesImage) {
    const int n = 24;
    const double cc = (n - 1) / 2.0;
    const Intrinsics k = mmtest::intrinsics(30.0, 30.0, cc, cc, n, n);
    std::mt19937 rng(3);
    const std::vector<float> depth = random_depth(rng, n, n, 0.15, 0.5f, 5.0f);
    const std::vector<std::uint8_t> rgb = random_colour(rng, n, n);
    // X_b = -Y_c, Y_b = X_c: u_b = n - 1 - v_c, v_b = u_c.
    const double exact[9] = {0, -1, 0, 1, 0, 0, 0, 0, 1};
    const Matrix4 poses[] = {mmtest::make_rigid(exact, 0, 0, 0), mmtest::rot_z(mmtest::kPi / 2)};
    for (int pi = 0; pi < 2; ++pi) {
        for (FillMode mode : kModes) {
            DepthCorrector c(k, k, mode, 0.05, 2);
            std::vector<std::uint8_t> rgb_out;
            const std::vector<float> out = render(c, mmtest::metres_image(depth, n, n), poses[pi],
                                                  ColourImage{rgb.data(), n, n}, &rgb_out);
            for (int vc = 0; vc < n; ++vc) {
                for (int uc = 0; uc < n; ++uc) {
                    const int ub = n - 1 - vc, vb = uc;
                    const float want = depth[vc * n + uc];
                    const float got = out[vb * n + ub];
                    if (pi == 0) {
                        ASSERT_EQ(got, want) << mode_name(mode) << " at camera " << vc << "," << uc;
                    } else {
                        ASSERT_NEAR(got, want, 1e-6) << mode_name(mode) << " at camera " << vc
                                                     << "," << uc;
                    }
                    if (want > 0.0f) {
                        for (int ch = 0; ch < 3; ++ch) {
                            ASSERT_EQ(rgb_out[3 * (vb * n + ub) + ch], rgb[3 * (vc * n + uc) + ch]);
                        }
                    }
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The depth-difference threshold.

namespace {

// Two half-planes (near on the left at d_near, far on the right at d_far) seen after a small
// sideways shift that opens a gap between them; returns the output and the gap's columns.
struct EdgeScene {
    std::vector<float> out;
    int gap_begin = 0;
    int gap_end = 0;  // exclusive
};

EdgeScene edge_scene(FillMode mode, double threshold, float d_near, float d_far, bool units) {
    const int w = 80, h = 20;
    const Intrinsics k = mmtest::intrinsics(100.0, 100.0, 39.5, 9.5, w, h);
    const double tx = -0.1;
    std::vector<float> depth(static_cast<std::size_t>(w) * h);
    std::vector<std::uint16_t> mm(depth.size());
    for (int v = 0; v < h; ++v) {
        for (int u = 0; u < w; ++u) {
            depth[v * w + u] = u < w / 2 ? d_near : d_far;
            mm[v * w + u] = static_cast<std::uint16_t>(std::lround((u < w / 2 ? d_near : d_far) * 1000));
        }
    }
    DepthCorrector c(k, k, mode, threshold, 2);
    EdgeScene s;
    s.out = units ? render(c, mmtest::units_image(mm, w, h), mmtest::translation(tx, 0, 0))
                  : render(c, mmtest::metres_image(depth, w, h), mmtest::translation(tx, 0, 0));
    const double last_near = (w / 2 - 1) + k.fx * tx / d_near;  // projected column
    const double first_far = (w / 2) + k.fx * tx / d_far;
    s.gap_begin = static_cast<int>(std::floor(last_near + 0.5)) + 1;
    s.gap_end = static_cast<int>(std::ceil(first_far - 0.5));  // columns < this: no far point
    return s;
}

}  // namespace

TEST(DepthCorrector, EdgeBeyondThresholdIsNeverFilled) {
    const double th = 0.2;
    const EdgeScene s = edge_scene(FillMode::kMesh, th, 0.5f, static_cast<float>(0.5 + 1.5 * th), false);
    ASSERT_GE(s.gap_end - s.gap_begin, 3);
    for (int v = 0; v < 20; ++v) {
        for (int u = s.gap_begin; u < s.gap_end; ++u) {
            EXPECT_EQ(s.out[v * 80 + u], 0.0f) << "gap filled at " << v << "," << u;
        }
    }
}

TEST(DepthCorrector, EdgeWithinThresholdIsAlwaysFilled) {
    const double th = 0.2;
    const float d_far = static_cast<float>(0.5 + 0.5 * th);
    const EdgeScene s = edge_scene(FillMode::kMesh, th, 0.5f, d_far, false);
    ASSERT_GE(s.gap_end - s.gap_begin, 2);
    // Rows 0..18: the last row lies on the mesh's bottom edge, which the top-left rule leaves
    // to the (absent) quads below it, so only its vertices (points) are drawn there.
    for (int v = 0; v < 19; ++v) {
        for (int u = s.gap_begin; u < s.gap_end; ++u) {
            const float z = s.out[v * 80 + u];
            EXPECT_GT(z, 0.5f - 1e-6f) << "gap at " << v << "," << u;
            EXPECT_LT(z, d_far + 1e-6f) << "at " << v << "," << u;
        }
    }
    // Splat mode never fills it.
    const EdgeScene splat = edge_scene(FillMode::kSplat, th, 0.5f, d_far, false);
    for (int v = 0; v < 20; ++v) {
        for (int u = splat.gap_begin; u < splat.gap_end; ++u) {
            EXPECT_EQ(splat.out[v * 80 + u], 0.0f) << "splat filled at " << v << "," << u;
        }
    }
}

TEST(DepthCorrector, MillimetreEdgeExactlyAtThresholdCountsAsWithin) {
    // 500 mm and 700 mm with th = 0.2 m: exactly at the threshold, filled (1 µm allowance).
    const EdgeScene at = edge_scene(FillMode::kMesh, 0.2, 0.5f, 0.7f, true);
    ASSERT_GE(at.gap_end - at.gap_begin, 2);
    for (int v = 0; v < 19; ++v) {  // the last row: see EdgeWithinThresholdIsAlwaysFilled
        for (int u = at.gap_begin; u < at.gap_end; ++u) {
            EXPECT_GT(at.out[v * 80 + u], 0.0f) << "gap at " << v << "," << u;
        }
    }
    // 1 mm more is beyond it.
    const EdgeScene beyond = edge_scene(FillMode::kMesh, 0.2, 0.5f, 0.701f, true);
    for (int v = 0; v < 20; ++v) {
        for (int u = beyond.gap_begin; u < beyond.gap_end; ++u) {
            EXPECT_EQ(beyond.out[v * 80 + u], 0.0f) << "gap filled at " << v << "," << u;
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Determinism across thread counts.

TEST(DepthCorrector, BitIdenticalAcrossThreadCounts) {
    const int w = 150, h = 70;
    const Intrinsics kin = mmtest::intrinsics(110.0, 105.0, 76.0, 33.0, w, h);
    const Intrinsics kout = mmtest::intrinsics(90.0, 95.0, 60.0, 40.0, 130, 81);
    std::mt19937 rng(4);
    // A smooth surface with steps, so that triangles, edges and points all matter.
    std::vector<float> depth(static_cast<std::size_t>(w) * h);
    std::uniform_real_distribution<float> noise(-0.01f, 0.01f);
    std::bernoulli_distribution hole(0.05);
    for (int v = 0; v < h; ++v) {
        for (int u = 0; u < w; ++u) {
            float z = 2.0f + 0.01f * u - 0.005f * v + noise(rng);
            if ((u / 13 + v / 11) % 3 == 0) z -= 0.7f;
            depth[v * w + u] = hole(rng) ? 0.0f : z;
        }
    }
    const std::vector<std::uint8_t> rgb = random_colour(rng, w, h);
    Matrix4 pose = compose(mmtest::rot_y(mmtest::deg(12)), mmtest::rot_z(mmtest::deg(-25)));
    pose[3] = 0.3;
    pose[7] = -0.1;
    pose[11] = -0.4;
    for (FillMode mode : kModes) {
        for (bool colour : {false, true}) {
            std::vector<float> reference;
            std::vector<std::uint8_t> reference_rgb;
            for (int threads : {1, 2, 3, 4, 7}) {
                DepthCorrector c(kin, kout, mode, 0.1, threads);
                std::vector<std::uint8_t> rgb_out;
                const std::vector<float> out =
                    render(c, mmtest::metres_image(depth, w, h), pose,
                           colour ? ColourImage{rgb.data(), w, h} : ColourImage{},
                           colour ? &rgb_out : nullptr);
                if (threads == 1) {
                    reference = out;
                    reference_rgb = rgb_out;
                    int filled = 0;
                    for (float z : out) filled += z > 0.0f;
                    EXPECT_GT(filled, static_cast<int>(out.size()) / 4);
                    continue;
                }
                EXPECT_TRUE(mmtest::bit_equal(out, reference))
                    << mode_name(mode) << " threads " << threads << " colour " << colour;
                EXPECT_EQ(rgb_out, reference_rgb)
                    << mode_name(mode) << " threads " << threads << " colour " << colour;
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Bad input.

TEST(DepthCorrector, ConstructorRejectsBadParameters) {
    const Intrinsics k = mmtest::intrinsics(50, 50, 10, 10, 20, 20);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    const double inf = std::numeric_limits<double>::infinity();
    for (double th : {0.0, -0.0, -0.1, nan, inf, -inf}) {
        EXPECT_THROW(DepthCorrector(k, k, FillMode::kMesh, th, 1), std::invalid_argument)
            << "threshold " << th;
        EXPECT_THROW(DepthCorrector(k, k, FillMode::kSplat, th, 1), std::invalid_argument)
            << "threshold " << th;
    }
    for (int threads : {0, -1, 65}) {
        EXPECT_THROW(DepthCorrector(k, k, FillMode::kMesh, 0.1, threads), std::invalid_argument)
            << "threads " << threads;
    }
    expect_invalid([&] { DepthCorrector(k, k, FillMode::kMesh, 0.1, 0); }, "threads");
    Intrinsics bad = k;
    bad.fx = 0.0;
    expect_invalid([&] { DepthCorrector(bad, k, FillMode::kMesh, 0.1, 1); }, "intrinsics");
    expect_invalid([&] { DepthCorrector(k, bad, FillMode::kMesh, 0.1, 1); }, "out_intrinsics");
    EXPECT_NO_THROW(DepthCorrector(k, k, FillMode::kMesh, 0.1, 64));
}

TEST(DepthCorrector, CorrectRejectsBadInput) {
    const int w = 20, h = 12;
    const Intrinsics k = mmtest::intrinsics(50, 50, 9.5, 5.5, w, h);
    for (FillMode mode : kModes) {
        for (int threads : {1, 3}) {
            DepthCorrector c(k, k, mode, 0.1, threads);
            std::vector<float> depth(static_cast<std::size_t>(w) * h, 1.0f);
            std::vector<float> out(depth.size());
            const Matrix4 id = identity4();
            // Wrong sizes.
            std::vector<float> big(static_cast<std::size_t>(w + 1) * h, 1.0f);
            expect_invalid([&] { c.correct(mmtest::metres_image(big, w + 1, h), {}, id, out.data(), nullptr); },
                           "depth");
            expect_invalid([&] { c.correct(mmtest::metres_image(depth, h, w), {}, id, out.data(), nullptr); },
                           "depth");
            std::vector<std::uint8_t> rgb(static_cast<std::size_t>(w) * h * 3);
            std::vector<std::uint8_t> rgb_out(rgb.size());
            expect_invalid([&] {
                c.correct(mmtest::metres_image(depth, w, h), ColourImage{rgb.data(), w - 1, h}, id,
                          out.data(), rgb_out.data());
            }, "rgb");
            // Neither or both depth buffers.
            DepthImage none;
            none.width = w;
            none.height = h;
            expect_invalid([&] { c.correct(none, {}, id, out.data(), nullptr); }, "depth");
            std::vector<std::uint16_t> mm(depth.size(), 1000);
            DepthImage both = mmtest::metres_image(depth, w, h);
            both.units = mm.data();
            expect_invalid([&] { c.correct(both, {}, id, out.data(), nullptr); }, "depth");
            // Bad depth scale.
            for (double scale : {0.0, -0.001, 2.0, std::numeric_limits<double>::quiet_NaN(),
                                 std::numeric_limits<double>::infinity()}) {
                expect_invalid([&] {
                    c.correct(mmtest::units_image(mm, w, h, scale), {}, id, out.data(), nullptr);
                }, "depth_scale_m");
            }
            // Null output.
            expect_invalid([&] { c.correct(mmtest::metres_image(depth, w, h), {}, id, nullptr, nullptr); },
                           "out");
            // Non-rigid pose.
            Matrix4 scaled = id;
            scaled[5] = 1.1;
            expect_invalid([&] { c.correct(mmtest::metres_image(depth, w, h), {}, scaled, out.data(), nullptr); },
                           "camera_from_base");
            Matrix4 nan_pose = id;
            nan_pose[7] = std::numeric_limits<double>::quiet_NaN();
            expect_invalid([&] { c.correct(mmtest::metres_image(depth, w, h), {}, nan_pose, out.data(), nullptr); },
                           "camera_from_base");
            Matrix4 mirror = id;
            mirror[0] = -1.0;
            expect_invalid([&] { c.correct(mmtest::metres_image(depth, w, h), {}, mirror, out.data(), nullptr); },
                           "camera_from_base");
            // NaN, inf and negative depth name the pixel.
            const float bads[] = {std::numeric_limits<float>::quiet_NaN(),
                                  std::numeric_limits<float>::infinity(),
                                  -std::numeric_limits<float>::infinity(), -1.0f, -1e-30f};
            for (float bad : bads) {
                for (int row : {0, 7, h - 1}) {
                    for (int col : {0, 13, w - 1}) {
                        std::vector<float> d = depth;
                        d[row * w + col] = bad;
                        expect_invalid([&] {
                            c.correct(mmtest::metres_image(d, w, h), {}, id, out.data(), nullptr);
                        }, "row " + std::to_string(row) + ", column " + std::to_string(col));
                    }
                }
            }
            // Two bad pixels in different row bands: the first is named.
            std::vector<float> two = depth;
            two[2 * w + 7] = -2.0f;
            two[9 * w + 1] = std::numeric_limits<float>::quiet_NaN();
            expect_invalid([&] { c.correct(mmtest::metres_image(two, w, h), {}, id, out.data(), nullptr); },
                           "row 2, column 7");
            // After all that, the corrector still works.
            EXPECT_NO_THROW(c.correct(mmtest::metres_image(depth, w, h), {}, id, out.data(), nullptr));
            EXPECT_TRUE(mmtest::bit_equal(out, depth));
        }
    }
}

// Bad depth is found before anything is written, on every path: the identity copy, the
// rotation path (whose one-thread form draws the points into the output as it maps the rows),
// the general path, with and without colour, on one thread and two.
TEST(DepthCorrector, BadDepthLeavesTheOutputsUntouched) {
    const EveryPath scene = every_path(21);
    const int w = EveryPath::kWidth, h = EveryPath::kHeight;
    const Intrinsics& k = scene.k;
    const std::vector<float>& depth = scene.depth;
    std::vector<std::uint8_t> rgb(static_cast<std::size_t>(w) * h * 3, 99);
    for (FillMode mode : kModes) {
        for (int threads : {1, 2}) {
            DepthCorrector c(k, k, mode, 0.1, threads);
            for (const Matrix4& pose : scene.poses) {
                for (bool colour : {false, true}) {
                    for (int pixel : {0, w * h / 2 + 5, w * h - 1}) {
                        std::vector<float> d = depth;
                        d[pixel] = std::numeric_limits<float>::quiet_NaN();
                        std::vector<float> out(d.size(), 7.0f);
                        std::vector<std::uint8_t> rgb_out(rgb.size(), 5);
                        EXPECT_THROW(c.correct(mmtest::metres_image(d, w, h),
                                               colour ? ColourImage{rgb.data(), w, h} : ColourImage{},
                                               pose, out.data(), colour ? rgb_out.data() : nullptr),
                                     std::invalid_argument);
                        EXPECT_TRUE(std::all_of(out.begin(), out.end(), [](float v) { return v == 7.0f; }))
                            << mode_name(mode) << " threads " << threads << " pixel " << pixel;
                        EXPECT_TRUE(std::all_of(rgb_out.begin(), rgb_out.end(),
                                                [](std::uint8_t v) { return v == 5; }));
                    }
                }
            }
        }
    }
}

// The output may be the input's own memory (in place): every path gives what it gives into a
// buffer of its own (the rotation path's one-thread form draws the points into the output as
// it maps the rows, so it must not run in place).
TEST(DepthCorrector, InPlaceGivesTheSameAsASeparateOutput) {
    const EveryPath scene = every_path(22);
    const int w = EveryPath::kWidth, h = EveryPath::kHeight;
    const Intrinsics& k = scene.k;
    const std::vector<float>& depth = scene.depth;
    for (FillMode mode : kModes) {
        for (int threads : {1, 2}) {
            DepthCorrector c(k, k, mode, 0.1, threads);
            for (const Matrix4& pose : scene.poses) {
                std::vector<float> separate(depth.size());
                c.correct(mmtest::metres_image(depth, w, h), {}, pose, separate.data(), nullptr);
                std::vector<float> buffer = depth;
                ASSERT_NO_THROW(c.correct(mmtest::metres_image(buffer, w, h), {}, pose, buffer.data(),
                                          nullptr))
                    << mode_name(mode) << " threads " << threads;
                EXPECT_TRUE(mmtest::bit_equal(buffer, separate)) << mode_name(mode) << " threads " << threads;
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Concurrency: one corrector, two callers.

TEST(DepthCorrector, ConcurrentCallsSucceedOrThrowLogicError) {
    const int w = 96, h = 64;
    const Intrinsics k = mmtest::intrinsics(80, 80, 47.5, 31.5, w, h);
    std::mt19937 rng(5);
    const std::vector<float> depth = random_depth(rng, w, h, 0.1, 1.0f, 1.2f);
    Matrix4 pose = mmtest::rot_z(mmtest::deg(7));
    pose[3] = 0.05;
    for (FillMode mode : kModes) {
        DepthCorrector c(k, k, mode, 0.1, 2);
        const std::vector<float> reference = render(c, mmtest::metres_image(depth, w, h), pose);
        std::atomic<int> ok{0}, busy{0}, wrong{0}, other{0};
        auto caller = [&] {
            std::vector<float> out(reference.size());
            for (int i = 0; i < 150; ++i) {
                std::fill(out.begin(), out.end(), -1.0f);
                try {
                    c.correct(mmtest::metres_image(depth, w, h), {}, invert_rigid(pose), out.data(),
                              nullptr);
                    if (mmtest::bit_equal(out, reference)) ++ok;
                    else ++wrong;
                } catch (const std::logic_error& e) {
                    if (dynamic_cast<const std::invalid_argument*>(&e) != nullptr) ++other;
                    else ++busy;
                } catch (...) {
                    ++other;
                }
            }
        };
        std::thread a(caller), b(caller);
        a.join();
        b.join();
        EXPECT_EQ(wrong.load(), 0) << mode_name(mode);
        EXPECT_EQ(other.load(), 0) << mode_name(mode);
        EXPECT_EQ(ok.load() + busy.load(), 300);
        EXPECT_GT(ok.load(), 0);
        // Still usable and still right.
        EXPECT_TRUE(mmtest::bit_equal(render(c, mmtest::metres_image(depth, w, h), pose), reference));
    }
}
