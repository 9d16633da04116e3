#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include "mutualmocap/body_forest.hpp"

using mutualmocap::BodyPartForest;
using mutualmocap::ForestParams;
using mutualmocap::LabelledImage;

namespace {

// A toy body: a 20 x 30 px block at depth z, labelled 1 on its left half and 2 on its right
// half, in a 64 x 48 image (the rest: no depth, label 0).
struct Toy {
    std::vector<float> depth;
    std::vector<std::uint8_t> labels;
    int w = 64, h = 48;
    Toy(float z, int x0, int y0) : depth(64 * 48, 0.0f), labels(64 * 48, 0) {
        for (int y = y0; y < y0 + 30; ++y) {
            for (int x = x0; x < x0 + 20; ++x) {
                depth[y * w + x] = z;
                labels[y * w + x] = x < x0 + 10 ? 1 : 2;
            }
        }
    }
    LabelledImage image() const { return {depth.data(), labels.data(), w, h}; }
};

}  // namespace

TEST(BodyForest, LearnsAToyLabellingExactly) {
    std::vector<Toy> toys;
    for (int k = 0; k < 6; ++k) toys.emplace_back(2.0f, 5 + 6 * k, 4 + k);
    std::vector<LabelledImage> images;
    for (const Toy& t : toys) images.push_back(t.image());
    ForestParams params;
    params.trees = 2;
    params.max_depth = 12;
    params.candidate_features = 60;
    params.max_offset_px_m = 40.0f;
    params.threads = 2;
    const BodyPartForest forest = BodyPartForest::train(images, 3, 400, params);
    const Toy test(2.0f, 20, 10);  // a position not seen in training
    std::vector<float> probabilities(static_cast<std::size_t>(test.w) * test.h * 3);
    forest.classify(test.depth.data(), nullptr, test.w, test.h, probabilities.data());
    int wrong = 0, total = 0;
    for (int p = 0; p < test.w * test.h; ++p) {
        if (test.labels[p] == 0) continue;
        ++total;
        const float* q = probabilities.data() + 3 * p;
        const int predicted = q[1] > q[2] ? 1 : 2;
        wrong += predicted != test.labels[p];
    }
    EXPECT_EQ(wrong, 0) << "of " << total;
}

TEST(BodyForest, FeaturesAreDepthInvariant) {
    // A body with two depths (1.0 m left, 1.2 m right), and the same body 1 m farther: twice as
    // far at the probed pixel, so half as large in the image. Offsets divided by the pixel's
    // depth land on the same surface points, and depth differences on the body are kept.
    std::vector<float> near(64 * 48, 0.0f), far(64 * 48, 0.0f);
    for (int y = 8; y < 38; ++y) {
        for (int x = 12; x < 32; ++x) near[y * 64 + x] = x < 22 ? 1.0f : 1.2f;
    }
    for (int y = 0; y < 48; ++y) {
        for (int x = 0; x < 64; ++x) {
            const int sx = 2 * (x - 22) + 12, sy = 2 * (y - 16) + 8;  // far pixel -> near pixel
            if (sx >= 0 && sy >= 0 && sx < 64 && sy < 48 && near[sy * 64 + sx] > 0) {
                far[y * 64 + x] = near[sy * 64 + sx] + 1.0f;
            }
        }
    }
    const float u[2] = {12.0f, 0.0f}, v[2] = {0.0f, 0.0f};  // pixel-metres
    const float a = mutualmocap::forest_feature(near.data(), 64, 48, 16, 20, u, v);  // (16, 20) near
    const float b = mutualmocap::forest_feature(far.data(), 64, 48, 24, 22, u, v);   // the same point far
    EXPECT_NEAR(a, 0.2f, 1e-6f);  // the right half is 20 cm farther
    EXPECT_NEAR(a, b, 1e-6f);
}

TEST(BodyForest, SaveLoadRoundTripsAndDamageIsCaught) {
    const Toy t(2.0f, 10, 10);
    std::vector<LabelledImage> images = {t.image()};
    ForestParams params;
    params.trees = 1;
    params.max_depth = 6;
    params.candidate_features = 20;
    const BodyPartForest forest = BodyPartForest::train(images, 3, 300, params);
    const std::vector<std::uint8_t> bytes = forest.serialize();
    const BodyPartForest back = BodyPartForest::deserialize(bytes.data(), bytes.size(), "model");
    EXPECT_EQ(back.serialize(), bytes);
    std::vector<std::uint8_t> damaged(bytes);
    damaged[damaged.size() / 2] ^= 0x40;
    EXPECT_THROW(BodyPartForest::deserialize(damaged.data(), damaged.size(), "model"), std::invalid_argument);
    EXPECT_THROW(BodyPartForest::deserialize(bytes.data(), bytes.size() - 7, "model"), std::invalid_argument);
    std::vector<std::uint8_t> other(bytes);
    other[8] = 9;  // version
    try {
        BodyPartForest::deserialize(other.data(), other.size(), "model.bin");
        FAIL() << "no throw";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("model.bin"), std::string::npos);
        EXPECT_NE(std::string(e.what()).find("version 9"), std::string::npos);
    }
    std::mt19937 rng(3u);
    for (int i = 0; i < 300; ++i) {  // random garbage: an error, never a crash
        std::vector<std::uint8_t> garbage(static_cast<std::size_t>(rng() % 200));
        for (auto& b : garbage) b = static_cast<std::uint8_t>(rng());
        if (garbage.size() >= 8) std::copy(bytes.begin(), bytes.begin() + 8, garbage.begin());
        EXPECT_THROW(BodyPartForest::deserialize(garbage.data(), garbage.size(), "g"), std::invalid_argument);
    }
}

TEST(BodyForest, TrainingIsDeterministicWhateverTheThreads) {
    const Toy a(2.0f, 10, 10), b(2.5f, 30, 5);
    std::vector<LabelledImage> images = {a.image(), b.image()};
    ForestParams params;
    params.trees = 2;
    params.max_depth = 8;
    params.candidate_features = 30;
    params.threads = 1;
    const auto one = BodyPartForest::train(images, 3, 200, params).serialize();
    params.threads = 3;
    const auto three = BodyPartForest::train(images, 3, 200, params).serialize();
    EXPECT_EQ(one, three);
}

namespace {

// A 3-class forest trained on `count` toys, the k-th at depth z0 + k dz with its corner at
// (x0 + k x_step, y0 + k y_step), 300 pixels per image.
BodyPartForest forest_of_toys(int count, float z0, float dz, int x0, int x_step, int y0, int y_step, int trees,
                              int max_depth, int candidate_features, float max_offset_px_m) {
    std::vector<Toy> toys;
    for (int k = 0; k < count; ++k) toys.emplace_back(z0 + dz * k, x0 + x_step * k, y0 + y_step * k);
    std::vector<LabelledImage> images;
    for (const Toy& t : toys) images.push_back(t.image());
    ForestParams params;
    params.trees = trees;
    params.max_depth = max_depth;
    params.candidate_features = candidate_features;
    params.max_offset_px_m = max_offset_px_m;
    return BodyPartForest::train(images, 3, 300, params);
}

}  // namespace

TEST(BodyForest, BatchedClassificationEqualsPixelByPixel) {
    const BodyPartForest forest = forest_of_toys(4, 1.5f, 0.3f, 5, 8, 4, 2, 3, 10, 30, 40.0f);
    const Toy test(2.2f, 17, 9);
    std::vector<std::int32_t> pixels;
    for (int p = 0; p < test.w * test.h; ++p) {
        if (test.depth[p] > 0.0f) pixels.push_back(p);
    }
    std::vector<float> batched(pixels.size() * 3);
    forest.classify_pixels(test.depth.data(), nullptr, test.w, test.h, pixels.data(), static_cast<int>(pixels.size()),
                           batched.data());
    for (std::size_t i = 0; i < pixels.size(); ++i) {
        float one[3];
        forest.classify_pixel(test.depth.data(), nullptr, test.w, test.h, pixels[i] % test.w, pixels[i] / test.w, one);
        for (int c = 0; c < 3; ++c) ASSERT_EQ(one[c], batched[3 * i + c]) << "pixel " << pixels[i];
    }
}

TEST(BodyForest, BatchedClassificationEqualsPixelByPixelForEveryBatchSizeAndWithAMask) {
    // Batches of 1 to 33 pixels (partial groups of vector lanes included), and a mask: the
    // vector walk (AVX2 CPUs, no mask) and the scalar walk (with a mask) both take
    // classify_pixel's paths. Probes reach off the image and off the body.
    const BodyPartForest forest = forest_of_toys(3, 1.6f, 0.4f, 6, 9, 5, 3, 2, 12, 25, 60.0f);
    const Toy test(2.0f, 11, 7);
    std::vector<std::int32_t> body;
    std::vector<std::uint8_t> mask(test.depth.size(), 0);
    for (int p = 0; p < test.w * test.h; ++p) {
        if (test.depth[p] > 0.0f) body.push_back(p);
        mask[static_cast<std::size_t>(p)] = (p / test.w) % 3 != 0 && test.depth[p] > 0.0f;  // a mask with gaps
    }
    ASSERT_GT(body.size(), 33u);
    const std::uint8_t* masks[2] = {nullptr, mask.data()};
    for (const std::uint8_t* m : masks) {
        for (int count = 1; count <= 33; ++count) {
            const std::size_t first = static_cast<std::size_t>(count * 7) % (body.size() - 33);
            const std::vector<std::int32_t> pixels(body.begin() + first, body.begin() + first + count);
            std::vector<float> batched(pixels.size() * 3);
            forest.classify_pixels(test.depth.data(), m, test.w, test.h, pixels.data(), count, batched.data());
            for (std::size_t i = 0; i < pixels.size(); ++i) {
                float one[3];
                forest.classify_pixel(test.depth.data(), m, test.w, test.h, pixels[i] % test.w, pixels[i] / test.w,
                                      one);
                for (int c = 0; c < 3; ++c) {
                    ASSERT_EQ(one[c], batched[3 * i + c]) << "count " << count << ", pixel " << pixels[i]
                                                          << (m ? ", masked" : "");
                }
            }
        }
    }
}

TEST(BodyForest, AbsurdDepthsSendProbesOffTheImageWithoutOverflow) {
    // A depth of 1e-30 m scales the offsets by 1e30 (far off the image, beyond int range);
    // 1e30 m shrinks them to nothing. Both must classify (probabilities summing to 1), and the
    // sanitizer run must see no overflowing conversion.
    const Toy toy(2.0f, 20, 10);
    std::vector<LabelledImage> images{toy.image()};
    ForestParams params;
    params.trees = 2;
    params.max_depth = 8;
    params.candidate_features = 20;
    const BodyPartForest forest = BodyPartForest::train(images, 3, 200, params);
    for (const float z : {1e-30f, 1e-6f, 1e30f, std::numeric_limits<float>::max()}) {
        Toy absurd(2.0f, 20, 10);
        absurd.depth[15 * absurd.w + 25] = z;
        std::vector<std::int32_t> pixels{15 * absurd.w + 25};
        float batched[3], one[3];
        forest.classify_pixels(absurd.depth.data(), nullptr, absurd.w, absurd.h, pixels.data(), 1, batched);
        forest.classify_pixel(absurd.depth.data(), nullptr, absurd.w, absurd.h, 25, 15, one);
        EXPECT_NEAR(batched[0] + batched[1] + batched[2], 1.0f, 0.02f) << "z = " << z;
        for (int c = 0; c < 3; ++c) EXPECT_EQ(one[c], batched[c]) << "z = " << z;
    }
}

TEST(BodyForest, BalancedSamplingDrawsEachPartEvenly) {
    // One image: 600 pixels of part 1 and 20 of part 2. A forest whose root is its only leaf
    // (min_samples above the sample count) stores the drawn pixels' histogram, so it shows what
    // was drawn: 40 pixels, evenly (20 + 20) when balanced, about 1:30 when not.
    std::vector<float> depth(64 * 48, 0.0f);
    std::vector<std::uint8_t> labels(64 * 48, 0);
    for (int p = 0; p < 620; ++p) {
        depth[p] = 2.0f;
        labels[p] = p < 600 ? 1 : 2;
    }
    std::vector<LabelledImage> images{{depth.data(), labels.data(), 64, 48}};
    ForestParams params;
    params.trees = 1;
    params.min_samples = 1000;
    for (const bool balanced : {false, true}) {
        params.balance_classes = balanced;
        const BodyPartForest forest = BodyPartForest::train(images, 3, 40, params);
        ASSERT_EQ(forest.node_count(), 1u);
        float p[3];
        forest.classify_pixel(depth.data(), nullptr, 64, 48, 0, 0, p);
        if (balanced) {
            EXPECT_NEAR(p[1], 0.5f, 0.003f);
            EXPECT_NEAR(p[2], 0.5f, 0.003f);
        } else {
            EXPECT_LT(p[2], 0.15f);  // expected share 20/620: about 1 of the 40
        }
    }
}
