#include "mutualmocap/joint_proposals.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "mutualmocap/cpu_dispatch.hpp"
#include "mutualmocap/exp_negative.hpp"

namespace mutualmocap {

namespace {

struct KernelSums {
    double x, y, z, weight;
};

// One mean-shift step's sums over the votes (x, y, z, weight as arrays): the Gaussian kernel
// exp(-|v - m|^2 inv_b2) times each vote's weight, and that times its position. Eight partial
// sums per quantity, so that the loop vectorises; summed in double at the end.
MUTUALMOCAP_CLONES KernelSums kernel_sums(const float* x, const float* y, const float* z, const float* weight,
                                          std::size_t n, const float m[3], float inv_b2) {
    constexpr std::size_t kLanes = 8;
    float sx[kLanes] = {}, sy[kLanes] = {}, sz[kLanes] = {}, sw[kLanes] = {};
    std::size_t i = 0;
    for (; i + kLanes <= n; i += kLanes) {
        for (std::size_t l = 0; l < kLanes; ++l) {
            const float dx = x[i + l] - m[0], dy = y[i + l] - m[1], dz = z[i + l] - m[2];
            const float k = weight[i + l] * exp_negative((dx * dx + dy * dy + dz * dz) * inv_b2);
            sx[l] += k * x[i + l];
            sy[l] += k * y[i + l];
            sz[l] += k * z[i + l];
            sw[l] += k;
        }
    }
    for (; i < n; ++i) {
        const float dx = x[i] - m[0], dy = y[i] - m[1], dz = z[i] - m[2];
        const float k = weight[i] * exp_negative((dx * dx + dy * dy + dz * dz) * inv_b2);
        sx[0] += k * x[i];
        sy[0] += k * y[i];
        sz[0] += k * z[i];
        sw[0] += k;
    }
    KernelSums out{0.0, 0.0, 0.0, 0.0};
    for (std::size_t l = 0; l < kLanes; ++l) {
        out.x += sx[l];
        out.y += sy[l];
        out.z += sz[l];
        out.weight += sw[l];
    }
    return out;
}

}  // namespace

JointProposer::JointProposer(BodyPartForest forest, std::vector<int> part_to_joint, std::vector<float> push_back_m,
                             std::vector<float> bandwidth_m, const Intrinsics& intrinsics,
                             const JointProposalParams& params)
    : forest_(std::move(forest)),
      part_to_joint_(std::move(part_to_joint)),
      push_back_m_(std::move(push_back_m)),
      bandwidth_m_(std::move(bandwidth_m)),
      k_(intrinsics),
      params_(params) {
    k_.validate("intrinsics");
    if (static_cast<int>(part_to_joint_.size()) != forest_.classes()) {
        throw std::invalid_argument("part_to_joint: expected one entry per forest class (" +
                                    std::to_string(forest_.classes()) + "), got " +
                                    std::to_string(part_to_joint_.size()));
    }
    const int joints = static_cast<int>(push_back_m_.size());
    if (joints < 1) throw std::invalid_argument("push_back_m: expected one value per joint, got none");
    for (const int j : part_to_joint_) {
        if (j < -1 || j >= joints) {
            throw std::invalid_argument("part_to_joint: expected joints in -1 ... " + std::to_string(joints - 1) +
                                        ", got " + std::to_string(j));
        }
    }
    for (const float b : push_back_m_) {
        if (!std::isfinite(b) || std::fabs(b) > 0.5f) {
            throw std::invalid_argument("push_back_m: expected finite values within 0.5 m");
        }
    }
    if (bandwidth_m_.size() != push_back_m_.size()) {
        throw std::invalid_argument("bandwidth_m: expected one value per joint (" + std::to_string(joints) +
                                    "), got " + std::to_string(bandwidth_m_.size()));
    }
    for (const float b : bandwidth_m_) {
        if (!(b >= 0.005f && b <= 1.0f)) throw std::invalid_argument("bandwidth_m: expected values in [0.005, 1] m");
    }
    if (params_.stride < 1 || params_.stride > 16 || !(params_.min_probability >= 0.0f) || params_.max_points < 1 ||
        params_.seeds < 1 || params_.iterations < 1 || !(params_.full_confidence_area_m2 > 0.0f) ||
        params_.smoothing_radius < 0 || params_.smoothing_radius > 8 || !(params_.smoothing_depth_gate_m > 0.0f)) {
        throw std::invalid_argument(
            "params: expected stride 1..16, min_probability >= 0, positive counts and area, smoothing radius 0..8 "
            "and a depth gate > 0");
    }
    person_depth_.assign(static_cast<std::size_t>(k_.width) * k_.height, 0.0f);
    probabilities_.resize(static_cast<std::size_t>(forest_.classes()));
    votes_.resize(static_cast<std::size_t>(joints));
}

void JointProposer::propose(const float* depth, const std::uint8_t* labels, std::uint8_t id, int x0, int y0, int x1,
                            int y1, float* joints, float* confidence) {
    const int w = k_.width, h = k_.height;
    x0 = std::max(x0, 0); y0 = std::max(y0, 0);
    x1 = std::min(x1, w - 1); y1 = std::min(y1, h - 1);
    const float fx = static_cast<float>(k_.fx), fy = static_cast<float>(k_.fy);
    const float cx = static_cast<float>(k_.cx), cy = static_cast<float>(k_.cy);
    const int stride = params_.stride;
    const float stride_area = static_cast<float>(stride * stride);
    for (auto& v : votes_) v.clear();

    // The person alone: probes onto anything else (another person included) read background.
    for (int y = y0; y <= y1; ++y) {
        for (int x = x0; x <= x1; ++x) {
            const std::size_t p = static_cast<std::size_t>(y) * w + x;
            person_depth_[p] = labels[p] == id && depth[p] > 0.0f ? depth[p] : 0.0f;
        }
    }
    const int classes = forest_.classes();
    // The stride grid is anchored at the image origin so that a person's votes do not depend
    // on where its box starts.
    pixels_.clear();
    for (int y = y0 + (stride - y0 % stride) % stride; y <= y1; y += stride) {
        for (int x = x0 + (stride - x0 % stride) % stride; x <= x1; x += stride) {
            const std::int32_t p = y * w + x;
            if (person_depth_[static_cast<std::size_t>(p)] > 0.0f) pixels_.push_back(p);
        }
    }
    probabilities_.resize(pixels_.size() * static_cast<std::size_t>(classes));
    forest_.classify_pixels(person_depth_.data(), nullptr, w, h, pixels_.data(), static_cast<int>(pixels_.size()),
                            probabilities_.data());
    // Per pixel, its summed probability for each joint's parts; smoothing is linear, so
    // smoothing these sums is smoothing the part probabilities and summing after.
    const std::size_t joint_n = votes_.size();
    joint_probabilities_.assign(pixels_.size() * joint_n, 0.0f);
    for (std::size_t i = 0; i < pixels_.size(); ++i) {
        const float* probability = probabilities_.data() + i * static_cast<std::size_t>(classes);
        float* sums = joint_probabilities_.data() + i * joint_n;
        for (int c = 0; c < classes; ++c) {
            const int j = part_to_joint_[static_cast<std::size_t>(c)];
            if (j >= 0) sums[j] += probability[c];
        }
    }
    find_neighbours(x0, y0, x1, y1);
    if (params_.smoothing_radius > 0) average_over_neighbours(joint_probabilities_, joint_n, smoothed_);
    const std::vector<float>& voting = params_.smoothing_radius > 0 ? smoothed_ : joint_probabilities_;
    for (std::size_t i = 0; i < pixels_.size(); ++i) {
        const std::int32_t p = pixels_[i];
        const int x = p % w, y = p / w;
        const float d = person_depth_[static_cast<std::size_t>(p)];
        const float point[3] = {(static_cast<float>(x) - cx) * d / fx, (static_cast<float>(y) - cy) * d / fy, d};
        const float footprint = (d / fx) * (d / fy) * stride_area;
        for (std::size_t j = 0; j < joint_n; ++j) {
            const float pj = voting[i * joint_n + j];
            if (pj < params_.min_probability || pj <= 0.0f) continue;
            votes_[j].push_back({{point[0], point[1], point[2]}, pj * d * d, pj * footprint});
        }
    }
    for (int y = y0; y <= y1; ++y) {
        std::fill(person_depth_.begin() + static_cast<std::ptrdiff_t>(y) * w + x0,
                  person_depth_.begin() + static_cast<std::ptrdiff_t>(y) * w + x1 + 1, 0.0f);
    }

    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (std::size_t j = 0; j < votes_.size(); ++j) {
        std::vector<Vote>& votes = votes_[j];
        float* out = joints + 3 * j;
        const float inv_b2 = 1.0f / (bandwidth_m_[j] * bandwidth_m_[j]);
        if (votes.empty()) {
            out[0] = out[1] = out[2] = nan;
            confidence[j] = 0.0f;
            continue;
        }
        // Mean shift on an even subsample (every k-th vote) when there are many.
        sample_.clear();
        const std::size_t step = (votes.size() + static_cast<std::size_t>(params_.max_points) - 1) /
                                 static_cast<std::size_t>(params_.max_points);
        for (std::size_t i = 0; i < votes.size(); i += step) sample_.push_back(votes[i]);
        std::vector<std::array<float, 3>> starts;
        double mean[3] = {0, 0, 0}, total = 0.0;
        for (const Vote& v : sample_) {
            for (int a = 0; a < 3; ++a) mean[a] += static_cast<double>(v.weight) * v.point[a];
            total += v.weight;
        }
        starts.push_back({static_cast<float>(mean[0] / total), static_cast<float>(mean[1] / total),
                          static_cast<float>(mean[2] / total)});
        std::vector<std::size_t> heaviest(sample_.size());
        for (std::size_t i = 0; i < heaviest.size(); ++i) heaviest[i] = i;
        const std::size_t extra = std::min<std::size_t>(static_cast<std::size_t>(params_.seeds - 1), heaviest.size());
        std::partial_sort(heaviest.begin(), heaviest.begin() + static_cast<std::ptrdiff_t>(extra), heaviest.end(),
                          [&](std::size_t a, std::size_t b) {
                              return sample_[a].weight > sample_[b].weight || (sample_[a].weight == sample_[b].weight && a < b);
                          });
        for (std::size_t i = 0; i < extra; ++i) {
            const Vote& v = sample_[heaviest[i]];
            starts.push_back({v.point[0], v.point[1], v.point[2]});
        }
        // the sample as arrays, for the vectorised kernel sums
        const std::size_t n = sample_.size();
        sample_x_.resize(n); sample_y_.resize(n); sample_z_.resize(n); sample_weight_.resize(n);
        for (std::size_t i = 0; i < n; ++i) {
            sample_x_[i] = sample_[i].point[0];
            sample_y_[i] = sample_[i].point[1];
            sample_z_[i] = sample_[i].point[2];
            sample_weight_[i] = sample_[i].weight;
        }
        float best[3] = {starts[0][0], starts[0][1], starts[0][2]};
        double best_density = -1.0;
        for (const auto& start : starts) {
            float m[3] = {start[0], start[1], start[2]};
            double density = 0.0;
            for (int it = 0; it < params_.iterations; ++it) {
                const KernelSums sums = kernel_sums(sample_x_.data(), sample_y_.data(), sample_z_.data(),
                                                    sample_weight_.data(), n, m, inv_b2);
                const double sw = sums.weight;
                density = sw;
                if (!(sw > 0.0)) break;
                const float next[3] = {static_cast<float>(sums.x / sw), static_cast<float>(sums.y / sw),
                                       static_cast<float>(sums.z / sw)};
                const float moved = std::fabs(next[0] - m[0]) + std::fabs(next[1] - m[1]) + std::fabs(next[2] - m[2]);
                m[0] = next[0]; m[1] = next[1]; m[2] = next[2];
                if (moved < 1e-4f) break;
            }
            if (density > best_density) {
                best_density = density;
                best[0] = m[0]; best[1] = m[1]; best[2] = m[2];
            }
        }
        // Confidence from the probability-weighted surface area within one bandwidth of the mode.
        double support = 0.0;
        for (const Vote& v : votes) {
            const float dx = v.point[0] - best[0], dy = v.point[1] - best[1], dz = v.point[2] - best[2];
            if ((dx * dx + dy * dy + dz * dz) * inv_b2 <= 1.0f) support += v.area_m2;
        }
        confidence[j] = static_cast<float>(1.0 - std::exp(-support / params_.full_confidence_area_m2));
        const float range = std::sqrt(best[0] * best[0] + best[1] * best[1] + best[2] * best[2]);
        const float push = range > 0.0f ? push_back_m_[j] / range : 0.0f;
        for (int a = 0; a < 3; ++a) out[a] = best[a] * (1.0f + push);
    }
}

void JointProposer::find_neighbours(int x0, int y0, int x1, int y1) {
    neighbour_begin_.assign(1, 0);
    neighbours_.clear();
    if (params_.smoothing_radius == 0 || pixels_.empty()) return;
    const int w = k_.width, stride = params_.stride, r = params_.smoothing_radius;
    const int gx0 = x0 + (stride - x0 % stride) % stride, gy0 = y0 + (stride - y0 % stride) % stride;
    const int columns = (x1 - gx0) / stride + 1, rows = (y1 - gy0) / stride + 1;
    grid_index_.assign(static_cast<std::size_t>(columns) * rows, -1);
    for (std::size_t i = 0; i < pixels_.size(); ++i) {
        const int x = pixels_[i] % w, y = pixels_[i] / w;
        grid_index_[static_cast<std::size_t>((y - gy0) / stride) * columns + (x - gx0) / stride] =
            static_cast<std::int32_t>(i);
    }
    const float gate = params_.smoothing_depth_gate_m;
    for (std::size_t i = 0; i < pixels_.size(); ++i) {
        const int gx = (pixels_[i] % w - gx0) / stride, gy = (pixels_[i] / w - gy0) / stride;
        const float d = person_depth_[static_cast<std::size_t>(pixels_[i])];
        for (int ny = std::max(gy - r, 0); ny <= std::min(gy + r, rows - 1); ++ny) {
            for (int nx = std::max(gx - r, 0); nx <= std::min(gx + r, columns - 1); ++nx) {
                const std::int32_t n = grid_index_[static_cast<std::size_t>(ny) * columns + nx];
                if (n >= 0 &&
                    std::fabs(person_depth_[static_cast<std::size_t>(pixels_[static_cast<std::size_t>(n)])] - d) < gate) {
                    neighbours_.push_back(n);  // the pixel itself included
                }
            }
        }
        neighbour_begin_.push_back(static_cast<std::int32_t>(neighbours_.size()));
    }
}

void JointProposer::average_over_neighbours(const std::vector<float>& values, std::size_t channels,
                                            std::vector<float>& out) const {
    out.assign(values.size(), 0.0f);
    for (std::size_t i = 0; i + 1 < neighbour_begin_.size(); ++i) {
        float* o = out.data() + i * channels;
        const std::int32_t begin = neighbour_begin_[i], end = neighbour_begin_[i + 1];
        for (std::int32_t k = begin; k < end; ++k) {
            const float* in = values.data() + static_cast<std::size_t>(neighbours_[static_cast<std::size_t>(k)]) * channels;
            for (std::size_t c = 0; c < channels; ++c) o[c] += in[c];
        }
        const float scale = 1.0f / static_cast<float>(end - begin);  // >= 1: the pixel itself
        for (std::size_t c = 0; c < channels; ++c) o[c] *= scale;
    }
}

void JointProposer::last_parts(std::uint8_t* parts) const {
    const std::size_t classes = static_cast<std::size_t>(forest_.classes());
    std::vector<float> smoothed;
    if (params_.smoothing_radius > 0) average_over_neighbours(probabilities_, classes, smoothed);
    const std::vector<float>& probabilities = params_.smoothing_radius > 0 ? smoothed : probabilities_;
    for (std::size_t i = 0; i < pixels_.size(); ++i) {
        const float* p = probabilities.data() + i * classes;
        parts[static_cast<std::size_t>(pixels_[i])] =
            static_cast<std::uint8_t>(std::max_element(p, p + classes) - p);
    }
}

}  // namespace mutualmocap
