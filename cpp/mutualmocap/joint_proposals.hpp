// Joint proposals for one segmented person (issue 4; Shotton et al., CVPR 2011, section 4):
// every body pixel is classified by the forest, each joint gathers the 3-D points of the parts
// that vote for it, weighted by probability times pixel area (z^2), and weighted mean shift
// finds the densest mode; the mode is pushed back along its viewing ray by a learned per-joint
// depth (the surface is in front of the joint), and a confidence says how much probability mass
// supports it.
#pragma once

#include <cstdint>
#include <vector>

#include "mutualmocap/body_forest.hpp"
#include "mutualmocap/intrinsics.hpp"

namespace mutualmocap {

struct JointProposalParams {
    int stride = 2;                      // classify every stride-th pixel in x and y
    float min_probability = 0.1f;        // a pixel votes for a joint from this summed probability
    int max_points = 300;                // mean shift runs on at most this many votes per joint
    int seeds = 4;                       // starts: the weighted mean and the heaviest votes
    int iterations = 12;
    float full_confidence_area_m2 = 0.0015f;  // supporting area for confidence 1 - 1/e
    // Each classified pixel's part probabilities are averaged with those of its neighbours on
    // the stride grid within this many grid steps (0: none) whose depth is within the gate: the
    // forest's per-pixel answers are noisy, and neighbours on one surface share a part.
    int smoothing_radius = 0;
    float smoothing_depth_gate_m = 0.05f;
};

class JointProposer {
public:
    // part_to_joint: per forest class, the joint it votes for (-1: none, e.g. the background);
    // push_back_m: per joint, metres added along the viewing ray; bandwidth_m: per joint, the
    // Gaussian mean-shift kernel's b in exp(-|d|^2 / b^2).
    JointProposer(BodyPartForest forest, std::vector<int> part_to_joint, std::vector<float> push_back_m,
                  std::vector<float> bandwidth_m, const Intrinsics& intrinsics, const JointProposalParams& params);

    int joint_count() const { return static_cast<int>(push_back_m_.size()); }
    // The most probable part of each pixel classified by the last propose() call (the
    // probabilities the joints were found from), written into a width x height image; other
    // pixels are left as they are.
    void last_parts(std::uint8_t* parts) const;
    const BodyPartForest& forest() const { return forest_; }
    const Intrinsics& intrinsics() const { return k_; }

    // The joints of the person whose pixels have `id` in `labels`, searched in the inclusive
    // pixel box x0..x1, y0..y1. Writes joints (joint_count x 3, camera frame metres; NaN where no
    // pixel voted) and confidence (joint_count, in [0, 1]).
    void propose(const float* depth, const std::uint8_t* labels, std::uint8_t id, int x0, int y0, int x1, int y1,
                 float* joints, float* confidence);

private:
    struct Vote {
        float point[3];
        float weight;      // probability * z^2
        float area_m2;     // probability * pixel footprint * stride^2
    };

    // Per pixel of pixels_, its neighbours on the stride grid (within the smoothing radius and
    // depth gate, itself included), for the box x0..y1; none when smoothing is off.
    void find_neighbours(int x0, int y0, int x1, int y1);
    // out: per pixel, the mean of `values` (pixels_ x channels) over its neighbours.
    void average_over_neighbours(const std::vector<float>& values, std::size_t channels,
                                 std::vector<float>& out) const;

    BodyPartForest forest_;
    std::vector<int> part_to_joint_;
    std::vector<float> push_back_m_;
    std::vector<float> bandwidth_m_;
    Intrinsics k_;
    JointProposalParams params_;
    std::vector<float> person_depth_;            // the person alone, zero elsewhere
    std::vector<std::int32_t> pixels_;           // the person's pixels on the stride grid
    std::vector<float> probabilities_;           // theirs, pixels_ x classes
    std::vector<float> joint_probabilities_;     // per pixel, the summed probability of each joint's parts
    std::vector<float> smoothed_;                // the same, averaged over neighbours
    std::vector<std::int32_t> grid_index_;       // per stride-grid cell of the box, its pixels_ index or -1
    std::vector<std::int32_t> neighbours_;       // pixels_ indices, pixel by pixel
    std::vector<std::int32_t> neighbour_begin_;  // pixel i's are neighbours_[begin[i] .. begin[i + 1])
    std::vector<std::vector<Vote>> votes_;       // per joint
    std::vector<Vote> sample_;
    std::vector<float> sample_x_, sample_y_, sample_z_, sample_weight_;  // sample_ as arrays
};

}  // namespace mutualmocap
