// The body-part classifier of Shotton et al. (CVPR 2011): a randomised decision forest over
// depth-invariant offset features f = d(x + u/d(x)) - d(x + v/d(x)). Training, per-pixel
// classification and the model file. Issue 4's first piece (segmentation, joint proposals
// and the skeleton come on top of it).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace mutualmocap {

// Probes off the body or off the image read this depth (metres), as in the paper: a large
// positive constant, so that "background behind" is always far.
inline constexpr float kForestBackgroundM = 10.0f;

struct ForestParams {
    int trees = 3;
    int max_depth = 20;
    int candidate_features = 200;    // offset pairs tried per node
    int candidate_thresholds = 20;   // thresholds tried per offset pair
    int min_samples = 20;            // a node with fewer pixels becomes a leaf
    float max_offset_px_m = 65.0f;   // offsets u, v drawn in [-max, max]^2 pixel-metres
    bool balance_classes = false;    // draw each image's pixels evenly across its parts
    std::uint64_t seed = 1;
    int threads = 1;
};

// One labelled depth image: depth (metres, 0 = none) and labels (0 = not a body part, never
// sampled and read as background), height x width, row-major.
struct LabelledImage {
    const float* depth = nullptr;
    const std::uint8_t* labels = nullptr;
    int width = 0;
    int height = 0;
};

class BodyPartForest {
public:
    // 32 bytes aligned: a node never straddles two cache lines while classifying.
    struct alignas(32) Node {
        float u[2], v[2];    // probe offsets, pixel-metres
        float threshold;     // go left if f < threshold
        std::int32_t left;   // child indices; left < 0: a leaf, its distribution at -left - 1
        std::int32_t right;
    };

    // Trains on up to pixels_per_image body pixels (labels > 0) of each image, chosen with the
    // seed; labels must be < classes. Deterministic for the same inputs, whatever `threads`.
    static BodyPartForest train(const std::vector<LabelledImage>& images, int classes,
                                int pixels_per_image, const ForestParams& params);

    int classes() const { return classes_; }
    int tree_count() const { return static_cast<int>(roots_.size()); }
    std::size_t node_count() const { return nodes_.size(); }

    // Per pixel where mask != 0 (null: where depth > 0): the class probabilities averaged over
    // the trees, written to probabilities[pixel * classes + c]; other pixels get zeros.
    void classify(const float* depth, const std::uint8_t* mask, int width, int height,
                  float* probabilities) const;
    // The same for one body pixel (x, y) with depth d > 0: writes `classes` probabilities.
    void classify_pixel(const float* depth, const std::uint8_t* mask, int width, int height, int x, int y,
                        float* probabilities) const;
    // The same for `count` body pixels (pixels[i] = y * width + x, each with depth > 0), into
    // probabilities[i * classes + c]. The trees are walked for a batch of 16 pixels at once, so
    // that the memory latency of a deep tree overlaps (the model does not fit the caches): on
    // AVX2 CPUs without a mask, 8 pixels per vector with gathers, each child chosen by a blend;
    // else one pixel after another with each next node prefetched. The sums are those of
    // classify_pixel, bit for bit.
    void classify_pixels(const float* depth, const std::uint8_t* mask, int width, int height,
                         const std::int32_t* pixels, int count, float* probabilities) const;

    // The model file: a versioned binary with a checksum (docs/forest-format.md).
    std::vector<std::uint8_t> serialize() const;
    // Throws std::invalid_argument naming `source` for a file that is not a model of this
    // version (bad magic, other version, truncated, checksum mismatch, inconsistent counts).
    static BodyPartForest deserialize(const std::uint8_t* data, std::size_t size,
                                      const std::string& source);

    const std::vector<Node>& nodes() const { return nodes_; }

private:
    int classes_ = 0;
    std::vector<std::int32_t> roots_;        // per tree, its root node
    std::vector<Node> nodes_;
    std::vector<std::uint8_t> leaf_bytes_;   // leaves x classes, probability q / 255
};

// The feature at pixel (x, y) of a depth image (helper for tests and tools).
float forest_feature(const float* depth, int width, int height, int x, int y, const float u[2],
                     const float v[2]);

}  // namespace mutualmocap
