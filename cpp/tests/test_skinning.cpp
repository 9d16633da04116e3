#include <gtest/gtest.h>

#include <cstdint>
#include <stdexcept>
#include <vector>

#include "mutualmocap/skinning.hpp"

TEST(Skinning, BlendsTheBonesOfEachVertex) {
    // bone 0: identity; bone 1: a translation by (1, 2, 3)
    const std::vector<float> matrices = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0,
                                         1, 0, 0, 1, 0, 1, 0, 2, 0, 0, 1, 3};
    const std::vector<float> rest = {1, 1, 1, 2, 0, 0};
    const std::vector<std::int32_t> bones = {0, 1, 1, 0};
    const std::vector<float> weights = {0.5f, 0.5f, 1.0f, 0.0f};
    std::vector<float> out(6, -9.0f);
    mutualmocap::blend_skin(rest.data(), 2, bones.data(), weights.data(), 2, matrices.data(), 2, out.data());
    const std::vector<float> expected = {1.5f, 2.0f, 2.5f, 3.0f, 2.0f, 3.0f};
    for (int i = 0; i < 6; ++i) EXPECT_FLOAT_EQ(out[i], expected[i]) << i;
}

TEST(Skinning, BadBoneIndexThrowsBeforeWriting) {
    const std::vector<float> matrices(12, 0.0f), rest = {1, 2, 3};
    const std::vector<std::int32_t> bones = {1};
    const std::vector<float> weights = {1.0f};
    std::vector<float> out(3, -9.0f);
    EXPECT_THROW(mutualmocap::blend_skin(rest.data(), 1, bones.data(), weights.data(), 1, matrices.data(), 1,
                                         out.data()),
                 std::invalid_argument);
    EXPECT_EQ(out[0], -9.0f);
}
