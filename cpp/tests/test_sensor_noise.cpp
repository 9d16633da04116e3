#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "mutualmocap/sensor_noise.hpp"
#include "test_helpers.hpp"

using mutualmocap::StructuredLightParams;
using mutualmocap::TimeOfFlightParams;

TEST(SensorNoise, DeterministicPerSeedAndFiniteOnAnyInput) {
    std::mt19937 rng(11u);
    std::uniform_real_distribution<double> u01(0.0, 1.0);
    for (int round = 0; round < 200; ++round) {
        const int w = std::uniform_int_distribution<int>(1, 40)(rng);
        const int h = std::uniform_int_distribution<int>(1, 30)(rng);
        const auto k = mmtest::intrinsics(std::exp(u01(rng) * 8.0 - 2.0), std::exp(u01(rng) * 8.0 - 2.0),
                                          w * u01(rng), h * u01(rng), w, h);
        std::vector<float> depth(static_cast<std::size_t>(w) * h);
        for (float& d : depth) {
            const double pick = u01(rng);
            d = pick < 0.2 ? 0.0f : pick < 0.25 ? 1e-30f : pick < 0.3 ? 3e30f
                : static_cast<float>(0.3 + 5.0 * u01(rng));
        }
        std::vector<float> a(depth.size()), b(depth.size()), c(depth.size());
        StructuredLightParams sl;
        sl.projector_offset_m = u01(rng) < 0.5 ? 0.075 : -0.075;
        mutualmocap::apply_structured_light(depth.data(), k, sl, 42, a.data());
        mutualmocap::apply_structured_light(depth.data(), k, sl, 42, b.data());
        EXPECT_TRUE(mmtest::bit_equal(a, b)) << "round " << round;
        TimeOfFlightParams tof;
        mutualmocap::apply_time_of_flight(depth.data(), k, tof, 7, c.data());
        for (std::size_t p = 0; p < depth.size(); ++p) {
            ASSERT_TRUE(std::isfinite(a[p]) && a[p] >= 0.0f) << "round " << round;
            ASSERT_TRUE(std::isfinite(c[p]) && c[p] >= 0.0f) << "round " << round;
            if (a[p] > 0.0f) ASSERT_TRUE(a[p] >= sl.min_range_m && a[p] <= sl.max_range_m);
            if (c[p] > 0.0f) ASSERT_TRUE(c[p] >= tof.min_range_m && c[p] <= tof.max_range_m);
        }
    }
}

TEST(SensorNoise, OtherSeedOtherNoise) {
    const auto k = mmtest::intrinsics(300.0, 300.0, 31.5, 23.5, 64, 48);
    std::vector<float> wall(64 * 48, 2.0f), a(wall.size()), b(wall.size());
    mutualmocap::apply_time_of_flight(wall.data(), k, TimeOfFlightParams{}, 1, a.data());
    mutualmocap::apply_time_of_flight(wall.data(), k, TimeOfFlightParams{}, 2, b.data());
    EXPECT_FALSE(mmtest::bit_equal(a, b));
    double mean = 0.0;
    for (float z : a) mean += z;
    EXPECT_NEAR(mean / a.size(), 2.0, 0.002);
}
