#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <iomanip>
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

struct Case {
    Intrinsics kin, kout;
    std::vector<float> metres;
    std::vector<std::uint16_t> units;
    double units_to_m = 0.001;
    bool use_units = false;
    bool colour = false;
    std::vector<std::uint8_t> rgb;
    Matrix4 camera_from_base;
    double threshold = 0.1;
    int threads = 1;
};

int random_side(std::mt19937& rng, int max_side) {
    std::uniform_int_distribution<int> pick(0, 9);
    const int p = pick(rng);
    if (p == 0) return 1;
    if (p == 1) return 2;
    return std::uniform_int_distribution<int>(1, max_side)(rng);
}

double log_uniform(std::mt19937& rng, double lo, double hi) {
    std::uniform_real_distribution<double> e(std::log(lo), std::log(hi));
    return std::exp(e(rng));
}

Intrinsics random_intrinsics(std::mt19937& rng, int w, int h) {
    std::uniform_int_distribution<int> kind(0, 9);
    Intrinsics k;
    k.width = w;
    k.height = h;
    const int f = kind(rng);
    if (f == 0) k.fx = Intrinsics::kMaxFocalPx;
    else if (f == 1) k.fx = log_uniform(rng, 1e-3, 1.0);
    else k.fx = log_uniform(rng, 1.0, 2000.0);
    k.fy = kind(rng) < 7 ? k.fx : log_uniform(rng, 0.1, 5000.0);
    std::uniform_int_distribution<int> pp(0, 5);
    switch (pp(rng)) {
        case 0:
            k.cx = -w;
            k.cy = 2.0 * h;
            break;
        case 1:
            k.cx = std::uniform_real_distribution<double>(-w, 2.0 * w)(rng);
            k.cy = std::uniform_real_distribution<double>(-h, 2.0 * h)(rng);
            break;
        default:
            k.cx = (w - 1) / 2.0 + std::uniform_real_distribution<double>(-1, 1)(rng);
            k.cy = (h - 1) / 2.0 + std::uniform_real_distribution<double>(-1, 1)(rng);
    }
    return k;
}

float random_depth_value(std::mt19937& rng, int style) {
    std::uniform_int_distribution<int> kind(0, 19);
    const int k = kind(rng);
    switch (k) {
        case 0: return 0.0f;
        case 1: return 1e-6f;
        case 2: return 1e6f;
        case 3: return std::numeric_limits<float>::denorm_min() * 3.0f;
        case 4: return 1e-40f;  // denormal
        case 5: return std::numeric_limits<float>::max();
        case 6: return std::numeric_limits<float>::min();
        case 7: return 0.01f;
        case 8: return static_cast<float>(log_uniform(rng, 1e-3, 1e4));
        default: break;
    }
    if (style == 0) return std::uniform_real_distribution<float>(0.3f, 8.0f)(rng);
    if (style == 1) return std::uniform_real_distribution<float>(1.0f, 1.05f)(rng);
    return std::uniform_real_distribution<float>(0.0f, 100.0f)(rng);
}

Matrix4 random_pose(std::mt19937& rng) {
    std::uniform_int_distribution<int> kind(0, 9);
    const int k = kind(rng);
    if (k == 0) return mutualmocap::identity4();
    if (k <= 3) {
        // Small motion.
        Matrix4 m = mutualmocap::compose(mmtest::rot_x(std::uniform_real_distribution<double>(-0.1, 0.1)(rng)),
                                         mmtest::rot_y(std::uniform_real_distribution<double>(-0.1, 0.1)(rng)));
        std::uniform_real_distribution<double> t(-0.2, 0.2);
        m[3] = t(rng);
        m[7] = t(rng);
        m[11] = t(rng);
        return m;
    }
    if (k == 4) {
        // Base camera looking back at the scene: points behind it.
        Matrix4 m = mmtest::rot_y(mmtest::kPi);
        m[11] = std::uniform_real_distribution<double>(-5.0, 5.0)(rng);
        return m;
    }
    if (k == 5) return mmtest::random_rigid(rng, 1.0);
    return mmtest::random_rigid(rng, 100.0);
}

Case random_case(std::mt19937& rng) {
    Case c;
    const int w = random_side(rng, 40), h = random_side(rng, 30);
    c.kin = random_intrinsics(rng, w, h);
    std::uniform_int_distribution<int> pick(0, 3);
    if (pick(rng) == 0) c.kout = c.kin;
    else c.kout = random_intrinsics(rng, random_side(rng, 40), random_side(rng, 30));
    const std::size_t n = static_cast<std::size_t>(w) * h;
    c.use_units = pick(rng) == 0;
    const int style = std::uniform_int_distribution<int>(0, 2)(rng);
    const double zero_fraction = std::uniform_real_distribution<double>(0.0, 1.0)(rng);
    std::bernoulli_distribution zero(zero_fraction);
    if (c.use_units) {
        const double scales[] = {0.001, 1.0 / 5000, 1.0, 1e-9, 0.1};
        c.units_to_m = scales[std::uniform_int_distribution<int>(0, 4)(rng)];
        std::uniform_int_distribution<int> u(0, 65535);
        std::uniform_int_distribution<int> near(400, 1200);
        c.units.resize(n);
        for (auto& x : c.units) {
            x = zero(rng) ? 0 : static_cast<std::uint16_t>(style == 1 ? near(rng) : u(rng));
        }
    } else {
        c.metres.resize(n);
        for (auto& x : c.metres) x = zero(rng) ? 0.0f : random_depth_value(rng, style);
    }
    c.colour = pick(rng) < 2;
    if (c.colour) {
        c.rgb.resize(n * 3);
        std::uniform_int_distribution<int> ch(0, 255);
        for (auto& x : c.rgb) x = static_cast<std::uint8_t>(ch(rng));
    }
    c.camera_from_base = random_pose(rng);
    c.threshold = log_uniform(rng, 1e-4, 1000.0);
    c.threads = std::uniform_int_distribution<int>(1, 4)(rng);
    return c;
}

std::string describe(const Case& c, int index) {
    std::ostringstream s;
    s << "case " << index << ": in " << c.kin.width << "x" << c.kin.height << " f=" << c.kin.fx
      << "," << c.kin.fy << " c=" << c.kin.cx << "," << c.kin.cy << "; out " << c.kout.width
      << "x" << c.kout.height << " f=" << c.kout.fx << "," << c.kout.fy << " c=" << c.kout.cx
      << "," << c.kout.cy << "; units " << c.use_units << " colour " << c.colour << " th "
      << c.threshold << " threads " << c.threads << "; pose";
    for (double x : c.camera_from_base) s << " " << x;
    return s.str();
}

struct Result {
    std::vector<float> depth;
    std::vector<std::uint8_t> rgb;
};

Result run(const Case& c, FillMode mode, int threads) {
    DepthCorrector corrector(c.kin, c.kout, mode, c.threshold, threads);
    DepthImage depth;
    depth.width = c.kin.width;
    depth.height = c.kin.height;
    if (c.use_units) {
        depth.units = c.units.data();
        depth.units_to_m = c.units_to_m;
    } else {
        depth.metres = c.metres.data();
    }
    ColourImage colour;
    if (c.colour) colour = ColourImage{c.rgb.data(), c.kin.width, c.kin.height};
    Result r;
    const std::size_t n = static_cast<std::size_t>(c.kout.width) * c.kout.height;
    r.depth.assign(n, std::numeric_limits<float>::quiet_NaN());
    if (c.colour) r.rgb.assign(n * 3, 201);
    corrector.correct(depth, colour, c.camera_from_base, r.depth.data(),
                      c.colour ? r.rgb.data() : nullptr);
    return r;
}

}  // namespace

TEST(Fuzz, RandomCasesKeepInvariants) {
    std::mt19937 rng(20240607u);
    const int kCases = 3000;
    int with_output = 0;
    for (int i = 0; i < kCases; ++i) {
        const Case c = random_case(rng);
        const std::string what = describe(c, i);
        bool any_input = false;
        if (c.use_units) {
            for (auto u : c.units) any_input |= u > 0;
        } else {
            for (float d : c.metres) any_input |= d > 0.0f;
        }
        Result splat, mesh;
        ASSERT_NO_THROW(splat = run(c, FillMode::kSplat, c.threads)) << what;
        ASSERT_NO_THROW(mesh = run(c, FillMode::kMesh, c.threads)) << what;
        int splat_filled = 0;
        for (std::size_t p = 0; p < splat.depth.size(); ++p) {
            for (const Result* r : {&splat, &mesh}) {
                const float z = r->depth[p];
                ASSERT_TRUE(std::isfinite(z)) << what << " pixel " << p << " z " << z;
                ASSERT_GE(z, 0.0f) << what << " pixel " << p;
                if (z > 0.0f) {
                    ASSERT_GE(z, DepthCorrector::kNearM) << what << " pixel " << p;
                } else if (c.colour) {
                    for (int ch = 0; ch < 3; ++ch) {
                        ASSERT_EQ(r->rgb[3 * p + ch], 0) << what << " empty pixel " << p << " not black";
                    }
                }
                if (!any_input) ASSERT_EQ(z, 0.0f) << what << " output without input";
            }
            // Every pixel a point takes in splat mode is taken in mesh mode too.
            if (splat.depth[p] > 0.0f) {
                ++splat_filled;
                ASSERT_GT(mesh.depth[p], 0.0f) << what << " pixel " << p << " splat-only";
            }
        }
        if (c.kin.width == c.kout.width && c.kin.height == c.kout.height) {
            // Points: at most one pixel per input pixel.
            std::size_t inputs = 0;
            if (c.use_units) {
                for (auto u : c.units) inputs += u > 0;
            } else {
                for (float d : c.metres) inputs += d > 0.0f;
            }
            ASSERT_LE(static_cast<std::size_t>(splat_filled), inputs) << what;
        }
        with_output += splat_filled > 0;
        // Colour changes only the colour: the depth is bit-identical without it, although the
        // colour path rasterises with draw_triangle and the depth-only path with the vectorised
        // window kernel (both sum the barycentric terms in the original vertex order).
        if (c.colour) {
            Case plain = c;
            plain.colour = false;
            for (FillMode mode : {FillMode::kSplat, FillMode::kMesh}) {
                const Result bare = run(plain, mode, c.threads);
                const Result& first = mode == FillMode::kMesh ? mesh : splat;
                for (std::size_t p = 0; p < bare.depth.size(); ++p) {
                    const float a = bare.depth[p], b = first.depth[p];
                    if (a != b) {
                        ADD_FAILURE() << what << (mode == FillMode::kMesh ? " mesh" : " splat")
                                      << ": depth differs with and without colour at pixel "
                                      << p << ": " << std::setprecision(9) << bare.depth[p]
                                      << " vs " << first.depth[p];
                        break;
                    }
                }
            }
        }
        // Now and then: another thread count gives the same bits.
        if (i % 10 == 0) {
            const int other = c.threads == 1 ? 3 : 1;
            for (FillMode mode : {FillMode::kSplat, FillMode::kMesh}) {
                const Result again = run(c, mode, other);
                const Result& first = mode == FillMode::kMesh ? mesh : splat;
                ASSERT_TRUE(mmtest::bit_equal(again.depth, first.depth)) << what << " threads " << other;
                ASSERT_EQ(again.rgb, first.rgb) << what << " threads " << other;
            }
        }
    }
    // The generator must exercise the drawing code, not only empty outputs.
    EXPECT_GT(with_output, kCases / 5);
    RecordProperty("cases_with_output", with_output);
}

TEST(Fuzz, RejectsBadDepthWithoutCrashing) {
    std::mt19937 rng(99);
    const float bads[] = {std::numeric_limits<float>::quiet_NaN(),
                          std::numeric_limits<float>::infinity(),
                          -std::numeric_limits<float>::infinity(), -1e-40f, -5.0f};
    for (int i = 0; i < 300; ++i) {
        Case c = random_case(rng);
        if (c.use_units) continue;
        const int w = c.kin.width, h = c.kin.height;
        const int row = std::uniform_int_distribution<int>(0, h - 1)(rng);
        const int col = std::uniform_int_distribution<int>(0, w - 1)(rng);
        // Make pixels before (row, col) valid so that it is the first bad one.
        for (int p = 0; p < row * w + col; ++p) {
            if (!(c.metres[p] >= 0.0f)) c.metres[p] = 0.0f;
        }
        c.metres[row * w + col] = bads[i % 5];
        for (FillMode mode : {FillMode::kSplat, FillMode::kMesh}) {
            try {
                run(c, mode, c.threads);
                FAIL() << describe(c, i) << " accepted a bad depth";
            } catch (const std::invalid_argument& e) {
                const std::string want =
                    "row " + std::to_string(row) + ", column " + std::to_string(col);
                EXPECT_NE(std::string(e.what()).find(want), std::string::npos)
                    << e.what() << " / " << want;
            }
        }
    }
}
