// Person segmentation and joint proposals (the body tracker's C++ stages).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "mutualmocap/exp_negative.hpp"
#include "mutualmocap/joint_proposals.hpp"
#include "mutualmocap/person_segmentation.hpp"

using mutualmocap::Intrinsics;
using mutualmocap::PersonSegmenter;
using mutualmocap::SegmentationParams;

namespace {

Intrinsics camera() {
    Intrinsics k;
    k.fx = k.fy = 288.0;
    k.cx = 159.5;
    k.cy = 119.5;
    k.width = 320;
    k.height = 240;
    return k;
}

// A level camera 1.2 m above a floor; boxes standing on it (x0..x1 across, z0..z1 ahead,
// up to a height): the depth image by ray casting.
struct Scene {
    struct Box { double x0, x1, z0, z1, top; };
    std::vector<Box> boxes;
    double camera_height = 1.2;

    std::vector<float> render(const Intrinsics& k) const {
        std::vector<float> depth(static_cast<std::size_t>(k.width) * k.height, 0.0f);
        for (int v = 0; v < k.height; ++v) {
            for (int u = 0; u < k.width; ++u) {
                const double rx = (u - k.cx) / k.fx, ry = (v - k.cy) / k.fy;  // ray (rx, ry, 1), y down
                double best = 1e9;
                if (ry > 0) best = camera_height / ry;  // the floor at y = +camera_height
                for (const Box& b : boxes) {
                    // the front face z = z0 (the camera looks along +z from z = 0)
                    const double z = b.z0, x = rx * z, down = ry * z;
                    const double up = camera_height - down;  // height above the floor
                    if (x >= b.x0 && x <= b.x1 && up >= 0 && up <= b.top && z < best) best = z;
                }
                if (best < 8.0) depth[static_cast<std::size_t>(v) * k.width + u] = static_cast<float>(best);
            }
        }
        return depth;
    }
};

}  // namespace

TEST(PersonSegmentation, FindsTheFloorAndOnePersonSizedBox) {
    const Intrinsics k = camera();
    Scene scene;
    scene.boxes.push_back({-0.2, 0.2, 2.5, 2.8, 1.75});   // a person-sized box
    scene.boxes.push_back({0.6, 1.4, 2.0, 2.6, 0.74});    // a table: too low
    scene.boxes.push_back({-3.0, 3.0, 5.0, 5.2, 2.8});    // a wall: too wide
    const std::vector<float> depth = scene.render(k);
    PersonSegmenter segmenter(k, SegmentationParams{});
    std::vector<std::uint8_t> labels(depth.size());
    const auto result = segmenter.segment(depth.data(), labels.data());
    ASSERT_TRUE(result.floor_found);
    EXPECT_NEAR(result.floor_y_m, 1.2, 0.02);
    ASSERT_EQ(result.people.size(), 1u);
    const auto& person = result.people[0];
    EXPECT_EQ(person.id, 1);
    EXPECT_NEAR(person.centroid[2], 2.5, 0.01);
    EXPECT_NEAR(person.centroid[0], 0.0, 0.02);
    // every labelled pixel is on the box's face, and the box's pixels above the floor margin are labelled
    for (std::size_t p = 0; p < depth.size(); ++p) {
        if (labels[p] != 0) EXPECT_NEAR(depth[p], 2.5f, 1e-4f);
    }
    EXPECT_GT(person.pixels, 2000);
}

TEST(PersonSegmentation, SeparatesTwoPeopleAndNumbersThemLeftToRight) {
    const Intrinsics k = camera();
    Scene scene;
    scene.boxes.push_back({0.5, 0.9, 2.0, 2.3, 1.6});
    scene.boxes.push_back({-0.9, -0.5, 3.0, 3.3, 1.8});
    const std::vector<float> depth = scene.render(k);
    PersonSegmenter segmenter(k, SegmentationParams{});
    std::vector<std::uint8_t> labels(depth.size());
    const auto result = segmenter.segment(depth.data(), labels.data());
    ASSERT_EQ(result.people.size(), 2u);
    EXPECT_LT(result.people[0].centroid[0], result.people[1].centroid[0]);
    EXPECT_NEAR(result.people[0].centroid[2], 3.0, 0.01);
    EXPECT_NEAR(result.people[1].centroid[2], 2.0, 0.01);
}

TEST(PersonSegmentation, EmptyAndAllFloorImagesGiveNobody) {
    const Intrinsics k = camera();
    PersonSegmenter segmenter(k, SegmentationParams{});
    std::vector<float> depth(320 * 240, 0.0f);
    std::vector<std::uint8_t> labels(depth.size(), 7);
    auto result = segmenter.segment(depth.data(), labels.data());
    EXPECT_FALSE(result.floor_found);
    EXPECT_TRUE(result.people.empty());
    for (const auto l : labels) ASSERT_EQ(l, 0);
    depth = Scene{}.render(k);
    result = segmenter.segment(depth.data(), labels.data());
    EXPECT_TRUE(result.floor_found);
    EXPECT_TRUE(result.people.empty());
}

TEST(PersonSegmentation, RejectsBadParameters) {
    SegmentationParams p;
    p.max_height_m = 0.1f;
    EXPECT_THROW(PersonSegmenter(camera(), p), std::invalid_argument);
    Intrinsics bad = camera();
    bad.fx = -1;
    EXPECT_THROW(PersonSegmenter(bad, SegmentationParams{}), std::invalid_argument);
}

TEST(JointProposals, FindTheCentresOfTwoToyParts) {
    // A person-sized block in a 320 x 240 image, its upper half part 1 (voting for joint 0),
    // its lower half part 2 (joint 1); a forest trained on such blocks; the proposals must lie
    // near each half's centre, pushed back by the given depth along the ray.
    const Intrinsics k = camera();
    auto block = [&](int x0, int y0, float z, std::vector<float>& depth, std::vector<std::uint8_t>& labels) {
        depth.assign(320 * 240, 0.0f);
        labels.assign(320 * 240, 0);
        for (int y = y0; y < y0 + 80; ++y) {
            for (int x = x0; x < x0 + 30; ++x) {
                depth[static_cast<std::size_t>(y) * 320 + x] = z;
                labels[static_cast<std::size_t>(y) * 320 + x] = y < y0 + 40 ? 1 : 2;
            }
        }
    };
    std::vector<std::vector<float>> depths(4);
    std::vector<std::vector<std::uint8_t>> labels(4);
    std::vector<mutualmocap::LabelledImage> images;
    for (int i = 0; i < 4; ++i) {
        block(60 + 40 * i, 50 + 10 * i, 2.0f, depths[i], labels[i]);
        images.push_back({depths[i].data(), labels[i].data(), 320, 240});
    }
    mutualmocap::ForestParams params;
    params.trees = 1;
    params.max_depth = 10;
    params.candidate_features = 50;
    params.max_offset_px_m = 120.0f;
    auto forest = mutualmocap::BodyPartForest::train(images, 3, 500, params);
    mutualmocap::JointProposer proposer(forest, {-1, 0, 1}, {0.05f, 0.0f}, {0.06f, 0.06f}, k,
                                        mutualmocap::JointProposalParams{});
    std::vector<float> depth;
    std::vector<std::uint8_t> parts;
    block(140, 70, 2.0f, depth, parts);
    std::vector<std::uint8_t> ids(parts.size());
    for (std::size_t p = 0; p < parts.size(); ++p) ids[p] = parts[p] != 0 ? 1 : 0;
    float joints[6], confidence[2];
    proposer.propose(depth.data(), ids.data(), 1, 140, 70, 169, 149, joints, confidence);
    // the upper half's centre: pixel (154.5, 89.5); the lower half's: (154.5, 129.5)
    const float upper_y = static_cast<float>((89.5 - k.cy) * 2.0 / k.fy);
    const float lower_y = static_cast<float>((129.5 - k.cy) * 2.0 / k.fy);
    const float x = static_cast<float>((154.5 - k.cx) * 2.0 / k.fx);
    const float range_upper = std::sqrt(x * x + upper_y * upper_y + 4.0f);
    EXPECT_NEAR(joints[0], x * (1 + 0.05f / range_upper), 0.05);
    EXPECT_NEAR(joints[1], upper_y * (1 + 0.05f / range_upper), 0.05);
    EXPECT_NEAR(joints[2], 2.0f * (1 + 0.05f / range_upper), 0.01);
    EXPECT_NEAR(joints[3], x, 0.05);
    EXPECT_NEAR(joints[4], lower_y, 0.05);
    EXPECT_NEAR(joints[5], 2.0f, 0.01);
    EXPECT_GT(confidence[0], 0.5f);
    EXPECT_GT(confidence[1], 0.5f);
    float joints_before[6];
    std::copy(joints, joints + 6, joints_before);
    // nobody with that id: no votes, NaN joints, zero confidence
    proposer.propose(depth.data(), ids.data(), 2, 0, 0, 319, 239, joints, confidence);
    EXPECT_TRUE(std::isnan(joints[0]));
    EXPECT_EQ(confidence[0], 0.0f);
    EXPECT_EQ(confidence[1], 0.0f);

    // With the probabilities smoothed over grid neighbours: the same centres, and the parts it
    // reports are the truth on the grid pixels (the stride-2 grid) and nowhere else.
    mutualmocap::JointProposalParams smoothing;
    smoothing.smoothing_radius = 2;
    mutualmocap::JointProposer smoothed(forest, {-1, 0, 1}, {0.05f, 0.0f}, {0.06f, 0.06f}, k, smoothing);
    float smoothed_joints[6], smoothed_confidence[2];
    smoothed.propose(depth.data(), ids.data(), 1, 140, 70, 169, 149, smoothed_joints, smoothed_confidence);
    for (int a = 0; a < 6; ++a) EXPECT_NEAR(smoothed_joints[a], joints_before[a], 0.03) << a;
    std::vector<std::uint8_t> reported(320 * 240, 255);
    smoothed.last_parts(reported.data());
    int classified = 0, right = 0;
    for (int y = 0; y < 240; ++y) {
        for (int x = 0; x < 320; ++x) {
            const std::size_t p = static_cast<std::size_t>(y) * 320 + x;
            if (x % 2 != 0 || y % 2 != 0 || parts[p] == 0) {
                EXPECT_EQ(reported[p], 255) << x << "," << y;
                continue;
            }
            ++classified;
            right += reported[p] == parts[p];
        }
    }
    EXPECT_EQ(classified, 15 * 40);
    EXPECT_GE(right, classified * 95 / 100);
}

TEST(JointProposals, TheMeanShiftKernelsExpIsExp) {
    // within 1.5e-6 relative where a vote weighs (r <= 16, beyond which e^-r < 1e-7), and 4e-6 up
    // to 80: what is left is the rounding of r log2(e) in floats
    EXPECT_EQ(mutualmocap::exp_negative(0.0f), 1.0f);
    float previous = 2.0f, worst_near = 0.0f, worst = 0.0f;
    for (int i = 0; i <= 800000; ++i) {
        const float r = static_cast<float>(i) * 1e-4f;
        const float e = mutualmocap::exp_negative(r);
        const double exact = std::exp(-static_cast<double>(r));
        const float error = static_cast<float>(std::fabs(e - exact) / exact);
        worst = std::max(worst, error);
        if (r <= 16.0f) worst_near = std::max(worst_near, error);
        EXPECT_LE(e, previous) << r;  // never rising
        previous = e;
    }
    EXPECT_LT(worst_near, 1.5e-6f);
    EXPECT_LT(worst, 4e-6f);
    // out of its range: clamped, never garbage
    EXPECT_EQ(mutualmocap::exp_negative(-1.0f), 1.0f);
    EXPECT_EQ(mutualmocap::exp_negative(1e30f), mutualmocap::exp_negative(80.0f));
    EXPECT_EQ(mutualmocap::exp_negative(std::nanf("")), 1.0f);
}

TEST(JointProposals, RejectBadConfiguration) {
    std::vector<float> depth(64 * 48, 0.0f);
    std::vector<std::uint8_t> labels(64 * 48, 0);
    for (int p = 0; p < 200; ++p) { depth[p] = 1.0f; labels[p] = 1 + p % 2; }
    const std::vector<mutualmocap::LabelledImage> images{{depth.data(), labels.data(), 64, 48}};
    mutualmocap::ForestParams params;
    params.trees = 1;
    params.max_depth = 2;
    const auto forest = mutualmocap::BodyPartForest::train(images, 3, 50, params);
    const Intrinsics k = camera();
    const mutualmocap::JointProposalParams ok;
    EXPECT_THROW(mutualmocap::JointProposer(forest, {-1, 0}, {0.0f}, {0.06f}, k, ok), std::invalid_argument);
    EXPECT_THROW(mutualmocap::JointProposer(forest, {-1, 0, 3}, {0.0f}, {0.06f}, k, ok), std::invalid_argument);
    EXPECT_THROW(mutualmocap::JointProposer(forest, {-1, 0, 0}, {NAN}, {0.06f}, k, ok), std::invalid_argument);
    EXPECT_THROW(mutualmocap::JointProposer(forest, {-1, 0, 0}, {0.0f}, {0.0f}, k, ok), std::invalid_argument);
    EXPECT_THROW(mutualmocap::JointProposer(forest, {-1, 0, 0}, {0.0f}, {0.06f, 0.06f}, k, ok), std::invalid_argument);
    mutualmocap::JointProposalParams bad;
    bad.stride = 0;
    EXPECT_THROW(mutualmocap::JointProposer(forest, {-1, 0, 0}, {0.0f}, {0.06f}, k, bad), std::invalid_argument);
    for (const int radius : {-1, 9}) {
        bad = ok;
        bad.smoothing_radius = radius;
        EXPECT_THROW(mutualmocap::JointProposer(forest, {-1, 0, 0}, {0.0f}, {0.06f}, k, bad), std::invalid_argument);
    }
    bad = ok;
    bad.smoothing_depth_gate_m = 0.0f;
    EXPECT_THROW(mutualmocap::JointProposer(forest, {-1, 0, 0}, {0.0f}, {0.06f}, k, bad), std::invalid_argument);
}

TEST(PersonSegmentation, MergesABodySplitByADepthJump) {
    // a torso-sized box with an "arm" box 25 cm in front of it (a depth jump the grid step
    // does not bridge): one person, not two
    const Intrinsics k = camera();
    Scene scene;
    scene.boxes.push_back({-0.2, 0.2, 2.6, 2.9, 1.75});
    scene.boxes.push_back({0.05, 0.15, 2.35, 2.45, 1.4});
    const std::vector<float> depth = scene.render(k);
    PersonSegmenter segmenter(k, SegmentationParams{});
    std::vector<std::uint8_t> labels(depth.size());
    const auto result = segmenter.segment(depth.data(), labels.data());
    ASSERT_EQ(result.people.size(), 1u);
    int arm = 0;
    for (std::size_t p = 0; p < depth.size(); ++p) arm += labels[p] == 1 && std::fabs(depth[p] - 2.35f) < 1e-4f;
    EXPECT_GT(arm, 100);
    // and two people 0.7 m apart stay two
    Scene two;
    two.boxes.push_back({-0.6, -0.2, 2.6, 2.9, 1.75});
    two.boxes.push_back({0.2, 0.6, 2.6, 2.9, 1.7});
    const std::vector<float> depth2 = two.render(k);
    EXPECT_EQ(segmenter.segment(depth2.data(), labels.data()).people.size(), 2u);
}
