// The rotation path (Base at the camera): when it is taken, and that it draws what the general
// path draws.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "mutualmocap/depth_corrector.hpp"
#include "test_helpers.hpp"

using mutualmocap::ColourImage;
using mutualmocap::DepthCorrector;
using mutualmocap::DepthImage;
using mutualmocap::FillMode;
using mutualmocap::Intrinsics;
using mutualmocap::Matrix4;

namespace {

struct Outputs {
    std::vector<float> rotation;
    std::vector<float> general;
    bool used_rotation = false;
};

Outputs both_paths(const Intrinsics& kin, const Intrinsics& kout, const DepthImage& depth,
                   const Matrix4& camera_from_base, double threshold, int threads) {
    Outputs o;
    const std::size_t n = static_cast<std::size_t>(kout.width) * kout.height;
    o.rotation.assign(n, -7.0f);
    o.general.assign(n, -9.0f);
    DepthCorrector fast(kin, kout, FillMode::kMesh, threshold, threads);
    fast.correct(depth, ColourImage{}, camera_from_base, o.rotation.data(), nullptr);
    o.used_rotation = fast.used_rotation_path();
    DepthCorrector general(kin, kout, FillMode::kMesh, threshold, threads);
    general.set_rotation_path(false);
    general.correct(depth, ColourImage{}, camera_from_base, o.general.data(), nullptr);
    EXPECT_FALSE(general.used_rotation_path());
    return o;
}

// A scene of slanted planes with steps and holes, as a depth camera sees a room and a person.
std::vector<float> scene_depth(std::mt19937& rng, int w, int h, double hole_fraction) {
    std::uniform_real_distribution<double> u01(0.0, 1.0);
    const double base = 0.5 + 4.0 * u01(rng), gx = (u01(rng) - 0.5) * 0.02,
                 gy = (u01(rng) - 0.5) * 0.02;
    const double cx = w * u01(rng), cy = h * u01(rng), radius = 0.1 + 0.3 * w * u01(rng);
    const double step = 0.05 + 1.5 * u01(rng);
    std::vector<float> d(static_cast<std::size_t>(w) * h);
    for (int v = 0; v < h; ++v) {
        for (int u = 0; u < w; ++u) {
            double z = base + gx * u + gy * v;
            if (std::hypot(u - cx, v - cy) < radius) z -= step;  // a nearer object
            z += 0.002 * (u01(rng) - 0.5);                      // sensor noise
            d[static_cast<std::size_t>(v) * w + u] =
                (u01(rng) < hole_fraction || z <= 0.0) ? 0.0f : static_cast<float>(z);
        }
    }
    return d;
}

Intrinsics random_camera(std::mt19937& rng, int w, int h) {
    std::uniform_real_distribution<double> u01(0.0, 1.0);
    const double f = w * (0.4 + 2.0 * u01(rng));
    const double fy = u01(rng) < 0.7 ? f : f * (0.7 + 0.6 * u01(rng));
    return mmtest::intrinsics(f, fy, (w - 1) / 2.0 + (u01(rng) - 0.5) * w * 0.2,
                              (h - 1) / 2.0 + (u01(rng) - 0.5) * h * 0.2, w, h);
}

Matrix4 random_rotation(std::mt19937& rng) {
    std::uniform_int_distribution<int> kind(0, 5);
    std::uniform_real_distribution<double> small(-0.6, 0.6);
    switch (kind(rng)) {
        case 0: return mutualmocap::identity4();
        case 1: return mmtest::rot_z(mmtest::kPi * std::uniform_real_distribution<double>(-1, 1)(rng));
        case 2: return mmtest::rot_z(mmtest::kPi / 2);  // 90° roll: edges on pixel centres
        case 3: return mmtest::random_rigid(rng, 0.0);  // often beyond what the path accepts
        default:
            return mutualmocap::compose(
                mutualmocap::compose(mmtest::rot_x(small(rng)), mmtest::rot_y(small(rng))),
                mmtest::rot_z(2.0 * small(rng)));
    }
}

}  // namespace

// The two paths rasterise differently (in the input image, and snapped in the output image),
// so they may differ along edges, within 1/512 pixel of them; everywhere else they draw the same
// surfaces. tests/test_correction_reference.py checks the rotation path's rule exactly.
TEST(RotationPath, DrawsWhatTheGeneralPathDraws) {
    std::mt19937 rng(77031u);
    const int kCases = 600;
    int rotation_cases = 0;
    double compared = 0.0, disagreeing = 0.0;
    for (int i = 0; i < kCases; ++i) {
        const int w = std::uniform_int_distribution<int>(2, 72)(rng);
        const int h = std::uniform_int_distribution<int>(2, 54)(rng);
        const Intrinsics kin = random_camera(rng, w, h);
        Intrinsics kout = kin;
        if (std::uniform_int_distribution<int>(0, 2)(rng) == 0) {
            kout = random_camera(rng, std::uniform_int_distribution<int>(1, 90)(rng),
                                 std::uniform_int_distribution<int>(1, 70)(rng));
        }
        const double holes = std::uniform_int_distribution<int>(0, 1)(rng) ? 0.0 : 0.3;
        const std::vector<float> depth = scene_depth(rng, w, h, holes);
        const Matrix4 pose = random_rotation(rng);
        const double threshold = std::exp(std::uniform_real_distribution<double>(-6.0, 1.0)(rng));
        const int threads = std::uniform_int_distribution<int>(1, 3)(rng);
        const Outputs o = both_paths(kin, kout, mmtest::metres_image(depth, w, h), pose,
                                     threshold, threads);
        rotation_cases += o.used_rotation;
        for (std::size_t p = 0; p < o.general.size(); ++p) {
            const float a = o.rotation[p], b = o.general[p];
            ASSERT_TRUE(std::isfinite(a) && a >= 0.0f) << "case " << i << " pixel " << p;
            compared += 1.0;
            const bool same = (a > 0.0f) == (b > 0.0f) &&
                              std::fabs(a - b) <= 1e-4f * std::max(a, b) + 1e-6f;
            disagreeing += same ? 0.0 : 1.0;
        }
    }
    EXPECT_GT(rotation_cases, kCases * 2 / 3);
    // Edge pixels where one path has a triangle and the other a point or nothing.
    EXPECT_LT(disagreeing / compared, 0.005) << disagreeing << " of " << compared;
}

// Pure rotations with absurd cameras and depths: no crash (the sanitizer build runs this too),
// finite output, nothing nearer than the near plane.
TEST(RotationPath, FuzzedRotationsStayFinite) {
    std::mt19937 rng(99u);
    std::uniform_real_distribution<double> u01(0.0, 1.0);
    for (int i = 0; i < 1500; ++i) {
        const int w = std::uniform_int_distribution<int>(2, 40)(rng);
        const int h = std::uniform_int_distribution<int>(2, 30)(rng);
        auto camera = [&](int cw, int ch) {
            const double f = std::exp(std::log(1e-3) + u01(rng) * std::log(1e8));  // 1e-3..1e5
            const double fy = u01(rng) < 0.5 ? f : std::min(1e5, f * (0.1 + 10.0 * u01(rng)));
            return mmtest::intrinsics(f, fy, (u01(rng) * 3.0 - 1.0) * cw, (u01(rng) * 3.0 - 1.0) * ch,
                                      cw, ch);
        };
        const Intrinsics kin = camera(w, h);
        const Intrinsics kout = u01(rng) < 0.5 ? kin : camera(std::uniform_int_distribution<int>(1, 50)(rng),
                                                               std::uniform_int_distribution<int>(1, 40)(rng));
        std::vector<float> depth(static_cast<std::size_t>(w) * h);
        for (float& d : depth) {
            const double pick = u01(rng);
            d = pick < 0.2 ? 0.0f
                : pick < 0.3 ? 1e-40f
                : pick < 0.4 ? 3.0e38f
                : static_cast<float>(std::exp(std::log(1e-4) + u01(rng) * std::log(1e8)));
        }
        const Matrix4 pose = mmtest::random_rigid(rng, 0.0);
        DepthCorrector corrector(kin, kout, FillMode::kMesh,
                                 std::exp(std::log(1e-4) + u01(rng) * std::log(1e6)),
                                 std::uniform_int_distribution<int>(1, 3)(rng));
        std::vector<float> out(static_cast<std::size_t>(kout.width) * kout.height, -1.0f);
        std::vector<std::uint8_t> rgb(depth.size() * 3, 77), rgb_out(out.size() * 3, 1);
        const bool colour = u01(rng) < 0.3;
        ASSERT_NO_THROW(corrector.correct(mmtest::metres_image(depth, w, h),
                                          colour ? ColourImage{rgb.data(), w, h} : ColourImage{},
                                          pose, out.data(), colour ? rgb_out.data() : nullptr))
            << "case " << i;
        EXPECT_TRUE(corrector.used_rotation_path()) << "case " << i;
        for (std::size_t p = 0; p < out.size(); ++p) {
            ASSERT_TRUE(std::isfinite(out[p]) && (out[p] == 0.0f || out[p] >= DepthCorrector::kNearM))
                << "case " << i << " pixel " << p << " depth " << out[p];
            if (colour && out[p] == 0.0f) {
                ASSERT_EQ(rgb_out[3 * p] | rgb_out[3 * p + 1] | rgb_out[3 * p + 2], 0)
                    << "case " << i << " pixel " << p;
            }
        }
    }
}

TEST(RotationPath, TakenForALevelBaseAndNotOtherwise) {
    std::mt19937 rng(5u);
    const int w = 320, h = 240;
    const Intrinsics k = mmtest::intrinsics(285.0, 285.0, 159.5, 119.5, w, h);
    const std::vector<float> depth = scene_depth(rng, w, h, 0.05);
    const Matrix4 roll_pitch =
        mutualmocap::compose(mmtest::rot_z(mmtest::deg(20)), mmtest::rot_x(mmtest::deg(10)));
    const Outputs o = both_paths(k, k, mmtest::metres_image(depth, w, h), roll_pitch, 0.1, 2);
    EXPECT_TRUE(o.used_rotation);

    // A Base away from the camera (parallax), the identity, splat: the general path.
    Matrix4 moved = roll_pitch;
    moved[3] = 0.05;
    EXPECT_FALSE(both_paths(k, k, mmtest::metres_image(depth, w, h), moved, 0.1, 1).used_rotation);
    EXPECT_FALSE(both_paths(k, k, mmtest::metres_image(depth, w, h), mutualmocap::identity4(),
                            0.1, 1).used_rotation);
    std::vector<float> out(static_cast<std::size_t>(w) * h);
    DepthCorrector splat(k, k, FillMode::kSplat, 0.1, 1);
    splat.correct(mmtest::metres_image(depth, w, h), ColourImage{}, roll_pitch, out.data(),
                  nullptr);
    EXPECT_FALSE(splat.used_rotation_path());

    // Colour does not change the depth: the rotation path carries it along.
    std::vector<std::uint8_t> rgb(static_cast<std::size_t>(w) * h * 3);
    for (std::size_t i = 0; i < rgb.size(); ++i) rgb[i] = static_cast<std::uint8_t>(i * 7);
    std::vector<std::uint8_t> rgb_out(rgb.size());
    DepthCorrector with_colour(k, k, FillMode::kMesh, 0.1, 2);
    with_colour.correct(mmtest::metres_image(depth, w, h), ColourImage{rgb.data(), w, h},
                        roll_pitch, out.data(), rgb_out.data());
    EXPECT_TRUE(with_colour.used_rotation_path());
    EXPECT_TRUE(mmtest::bit_equal(out, o.rotation));
}

// The identity frame is copied (DepthCorrector::copy_identity); a rotation a hair off it takes
// the rotation path and must draw the same image, up to float32 rounding of the depths.
TEST(RotationPath, AHairOffTheIdentityAgreesWithTheIdentityCopy) {
    std::mt19937 rng(11);
    const int w = 160, h = 120;
    const Intrinsics k = mmtest::intrinsics(144.0, 144.0, 79.5, 59.5, w, h);
    for (int scene = 0; scene < 5; ++scene) {
        const std::vector<float> depth = scene_depth(rng, w, h, 0.1);
        std::vector<float> copied(depth.size()), rotated(depth.size());
        DepthCorrector c(k, k, FillMode::kMesh, 0.1, 1);
        c.correct(mmtest::metres_image(depth, w, h), ColourImage{}, mutualmocap::identity4(),
                  copied.data(), nullptr);
        EXPECT_FALSE(c.used_rotation_path());
        ASSERT_TRUE(mmtest::bit_equal(copied, depth));  // every depth here is beyond kNearM
        c.correct(mmtest::metres_image(depth, w, h), ColourImage{}, mmtest::rot_z(1e-9),
                  rotated.data(), nullptr);
        EXPECT_TRUE(c.used_rotation_path());
        int differ = 0;
        for (std::size_t p = 0; p < depth.size(); ++p) {
            if ((copied[p] > 0.0f) != (rotated[p] > 0.0f)) {
                ++differ;
            } else if (copied[p] > 0.0f) {
                ASSERT_NEAR(rotated[p], copied[p], 1e-5 * copied[p]) << "scene " << scene << " pixel " << p;
            }
        }
        // only the last row or column can fall outside the grid by the hair
        EXPECT_LE(differ, w + h) << "scene " << scene;
    }
}

// The AVX2 kernels (the rotation path's pixel kernel, the points' scatter) against the
// compiler's vectorised loop and the scalar loop: the same depth and colour, bit for bit, on scenes with and without holes, odd widths (the kernel's tail),
// absurd cameras and depths, and any thread count.
TEST(RotationPath, TheAvx2KernelsMatchTheCompilersBitForBit) {
    if (!DepthCorrector::avx2_kernels_available()) {
        GTEST_SKIP() << "this CPU does not take the AVX2 kernels (no AVX2, or AVX-512)";
    }
    std::mt19937 rng(4242u);
    std::uniform_real_distribution<double> u01(0.0, 1.0);
    int rotation_cases = 0;
    for (int i = 0; i < 400; ++i) {
        const int w = std::uniform_int_distribution<int>(2, 90)(rng);
        const int h = std::uniform_int_distribution<int>(2, 60)(rng);
        const Intrinsics kin = random_camera(rng, w, h);
        Intrinsics kout = kin;
        if (u01(rng) < 0.3) {
            kout = random_camera(rng, std::uniform_int_distribution<int>(1, 100)(rng),
                                 std::uniform_int_distribution<int>(1, 70)(rng));
        }
        std::vector<float> depth = scene_depth(rng, w, h, u01(rng) < 0.5 ? 0.0 : 0.7 * u01(rng));
        if (u01(rng) < 0.3) {  // a person in front of nothing: whole runs without depth
            for (int v = 0; v < h; ++v) {
                for (int u = 0; u < w; ++u) {
                    if (std::abs(u - w / 2) > w / 5) depth[static_cast<std::size_t>(v) * w + u] = 0.0f;
                }
            }
        }
        if (u01(rng) < 0.2) {  // absurd depths
            for (float& d : depth) {
                const double pick = u01(rng);
                if (pick < 0.1) d = 1e-40f;
                else if (pick < 0.2) d = 3.0e38f;
                else if (pick < 0.3) d = 1e-3f;
            }
        }
        const Matrix4 pose = random_rotation(rng);
        const double threshold = std::exp(std::uniform_real_distribution<double>(-6.0, 1.0)(rng));
        const int threads = std::uniform_int_distribution<int>(1, 3)(rng);
        const bool colour = u01(rng) < 0.3;
        std::vector<std::uint8_t> rgb(depth.size() * 3);
        for (auto& c : rgb) c = static_cast<std::uint8_t>(std::uniform_int_distribution<int>(0, 255)(rng));
        const std::size_t n = static_cast<std::size_t>(kout.width) * kout.height;
        const ColourImage image = colour ? ColourImage{rgb.data(), w, h} : ColourImage{};
        // the rotation path, then the scatter on the general mesh path and in splatting
        for (int path = 0; path < 3; ++path) {
            std::vector<float> by_hand(n, -1.0f), compiled(n, -2.0f);
            std::vector<std::uint8_t> rgb_by_hand(3 * n, 1), rgb_compiled(3 * n, 2);
            DepthCorrector corrector(kin, kout, path == 2 ? FillMode::kSplat : FillMode::kMesh,
                                     threshold, threads);
            corrector.set_rotation_path(path == 0);
            corrector.correct(mmtest::metres_image(depth, w, h), image, pose, by_hand.data(),
                              colour ? rgb_by_hand.data() : nullptr);
            if (path == 0) rotation_cases += corrector.used_rotation_path();
            corrector.set_avx2_kernels(false);
            corrector.correct(mmtest::metres_image(depth, w, h), image, pose, compiled.data(),
                              colour ? rgb_compiled.data() : nullptr);
            ASSERT_TRUE(mmtest::bit_equal(by_hand, compiled)) << "case " << i << " path " << path;
            if (colour) ASSERT_EQ(rgb_by_hand, rgb_compiled) << "case " << i << " path " << path;
        }
    }
    EXPECT_GT(rotation_cases, 200);
}
