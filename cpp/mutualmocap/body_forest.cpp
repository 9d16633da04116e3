#include "mutualmocap/body_forest.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "mutualmocap/thread_pool.hpp"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define MUTUALMOCAP_AVX2_WALK 1
#endif

namespace mutualmocap {

namespace {

// SplitMix64: the forest's random numbers, the same on every platform for a seed.
struct Random {
    std::uint64_t state;
    std::uint64_t next() {
        std::uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
        z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
        z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
        return z ^ (z >> 31);
    }
    double uniform() { return static_cast<double>(next() >> 11) * (1.0 / 9007199254740992.0); }
    std::uint64_t below(std::uint64_t n) { return next() % n; }
};

Random random_for(std::uint64_t seed, std::uint64_t a, std::uint64_t b) {
    Random r{seed ^ (a * 0x100000001b3ULL) ^ (b * 0xc6a4a7935bd1e995ULL)};
    r.next();
    return r;
}

// The depth a probe reads: the pixel's depth where it is on the body (mask, or depth > 0 when
// there is no mask), the background constant elsewhere, off the image included. The pixel is
// floor(p + 0.5); the range test comes first, in floats, so that the conversion is a plain
// truncation (exact for non-negative values) and never overflows.
inline float probe(const float* depth, const std::uint8_t* mask, int w, int h, float px, float py) {
    const float rx = px + 0.5f, ry = py + 0.5f;
    if (!(rx >= 0.0f && ry >= 0.0f && rx < static_cast<float>(w) && ry < static_cast<float>(h))) {
        return kForestBackgroundM;
    }
    const int x = static_cast<int>(rx);
    const int y = static_cast<int>(ry);
    const std::size_t p = static_cast<std::size_t>(y) * w + x;
    const float d = depth[p];
    const bool on_body = mask != nullptr ? mask[p] != 0 : d > 0.0f;
    return on_body && d > 0.0f ? d : kForestBackgroundM;
}

// f = d(x + u/d) - d(x + v/d), given inv = 1/d (classify_pixels computes it once per pixel).
inline float feature_scaled(const float* depth, const std::uint8_t* mask, int w, int h, int x, int y, float inv,
                            const float u[2], const float v[2]) {
    return probe(depth, mask, w, h, x + u[0] * inv, y + u[1] * inv) -
           probe(depth, mask, w, h, x + v[0] * inv, y + v[1] * inv);
}

inline float feature(const float* depth, const std::uint8_t* mask, int w, int h, int x, int y,
                     float d, const float u[2], const float v[2]) {
    return feature_scaled(depth, mask, w, h, x, y, 1.0f / d, u, v);
}

double entropy(const std::vector<double>& histogram, double total) {
    if (total <= 0.0) return 0.0;
    double h = 0.0;
    for (const double count : histogram) {
        if (count > 0.0) {
            const double p = count / total;
            h -= p * std::log2(p);
        }
    }
    return h;
}

// A training image's body alone: the bounding box of its body pixels, holding each body
// pixel's depth and 0 elsewhere. Probes read it exactly as they read the whole image with the
// labels as mask (everything outside the box is off the body), but the boxes of thousands of
// images are a tenth of their size, so far more of them stay in cache.
struct BodyCrop {
    std::vector<float> depth;  // box_w x box_h
    int x0 = 0, y0 = 0, box_w = 0, box_h = 0;
    int width = 0, height = 0;  // the whole image's size
};

inline float probe_crop(const BodyCrop& c, float px, float py) {
    const float rx = px + 0.5f, ry = py + 0.5f;  // the same pixel as probe() on the whole image
    if (!(rx >= 0.0f && ry >= 0.0f && rx < static_cast<float>(c.width) && ry < static_cast<float>(c.height))) {
        return kForestBackgroundM;
    }
    const int x = static_cast<int>(rx) - c.x0;
    const int y = static_cast<int>(ry) - c.y0;
    if (x < 0 || y < 0 || x >= c.box_w || y >= c.box_h) return kForestBackgroundM;
    const float d = c.depth[static_cast<std::size_t>(y) * c.box_w + x];
    return d > 0.0f ? d : kForestBackgroundM;
}

BodyCrop crop_body(const LabelledImage& im) {
    BodyCrop c;
    c.width = im.width;
    c.height = im.height;
    int x0 = im.width, y0 = im.height, x1 = -1, y1 = -1;
    auto on_body = [&](std::size_t p) { return im.labels[p] != 0 && im.depth[p] > 0.0f; };
    for (int y = 0; y < im.height; ++y) {
        for (int x = 0; x < im.width; ++x) {
            if (!on_body(static_cast<std::size_t>(y) * im.width + x)) continue;
            x0 = std::min(x0, x); x1 = std::max(x1, x);
            y0 = std::min(y0, y); y1 = std::max(y1, y);
        }
    }
    if (x1 < 0) return c;  // no body: every probe reads background
    c.x0 = x0; c.y0 = y0; c.box_w = x1 - x0 + 1; c.box_h = y1 - y0 + 1;
    c.depth.assign(static_cast<std::size_t>(c.box_w) * c.box_h, 0.0f);
    for (int y = y0; y <= y1; ++y) {
        for (int x = x0; x <= x1; ++x) {
            const std::size_t p = static_cast<std::size_t>(y) * im.width + x;
            if (on_body(p)) c.depth[static_cast<std::size_t>(y - y0) * c.box_w + (x - x0)] = im.depth[p];
        }
    }
    return c;
}

struct Sample {
    std::int32_t image;
    std::int32_t x, y;
    float depth;
    std::uint8_t label;
};

struct Split {
    double gain = -1.0;
    float u[2] = {0, 0}, v[2] = {0, 0};
    float threshold = 0.0f;
};

// CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320), for the model file's checksum.
struct CrcTable {
    std::uint32_t entry[256];
    CrcTable() {
        for (std::uint32_t i = 0; i < 256; ++i) {
            std::uint32_t c = i;
            for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
            entry[i] = c;
        }
    }
};

std::uint32_t crc32(const std::uint8_t* data, std::size_t size) {
    static const CrcTable table;  // initialised once, thread-safely
    std::uint32_t c = 0xFFFFFFFFu;
    for (std::size_t i = 0; i < size; ++i) c = table.entry[(c ^ data[i]) & 0xFF] ^ (c >> 8);
    return c ^ 0xFFFFFFFFu;
}

constexpr char kMagic[8] = {'M', 'M', 'F', 'O', 'R', 'E', 'S', 'T'};
// 2: leaf probabilities as bytes (q / 255); 3: leaf nodes in 5 bytes and leaf distributions
// sparse (only the classes with q > 0), about half the size of 2.
constexpr std::uint32_t kVersion = 3;
constexpr std::uint8_t kInternalNode = 0;
constexpr std::uint8_t kLeafNode = 1;

// A leaf's byte q means probability q / 255. The leaves stay bytes in memory (a quarter of the
// floats' cache traffic while classifying) and are widened through this table.
struct ByteProbabilities {
    float value[256];
    constexpr ByteProbabilities() : value() {
        for (int q = 0; q < 256; ++q) value[q] = static_cast<float>(q / 255.0);
    }
};
constexpr ByteProbabilities kByteProbabilityTable{};
constexpr const float* kByteProbability = kByteProbabilityTable.value;

template <typename T>
void put(std::vector<std::uint8_t>& out, const T& value) {
    const auto* bytes = reinterpret_cast<const std::uint8_t*>(&value);
    out.insert(out.end(), bytes, bytes + sizeof(T));
}

template <typename T>
T get(const std::uint8_t* data, std::size_t& at) {
    T value;
    std::memcpy(&value, data + at, sizeof(T));
    at += sizeof(T);
    return value;
}

}  // namespace

float forest_feature(const float* depth, int width, int height, int x, int y, const float u[2],
                     const float v[2]) {
    const float d = depth[static_cast<std::size_t>(y) * width + x];
    if (!(d > 0.0f)) return 0.0f;
    return feature(depth, nullptr, width, height, x, y, d, u, v);
}

BodyPartForest BodyPartForest::train(const std::vector<LabelledImage>& images, int classes,
                                     int pixels_per_image, const ForestParams& params) {
    if (classes < 2 || classes > 255) throw std::invalid_argument("classes: expected 2..255");
    if (pixels_per_image < 1) throw std::invalid_argument("pixels_per_image: expected at least 1");
    if (params.trees < 1 || params.max_depth < 1 || params.candidate_features < 1 ||
        params.candidate_thresholds < 1 || params.min_samples < 1 || !(params.max_offset_px_m > 0.0f) ||
        params.threads < 1 || params.threads > 64) {
        throw std::invalid_argument("params: expected positive counts, an offset range > 0 and 1..64 threads");
    }
    // The training pixels: up to pixels_per_image body pixels of each image.
    std::vector<Sample> samples;
    for (std::size_t i = 0; i < images.size(); ++i) {
        const LabelledImage& im = images[i];
        if (im.depth == nullptr || im.labels == nullptr || im.width < 1 || im.height < 1) {
            throw std::invalid_argument("images: expected depth and labels of a positive size, image " +
                                        std::to_string(i));
        }
        std::vector<std::int32_t> body;
        for (int p = 0; p < im.width * im.height; ++p) {
            if (im.labels[p] >= classes) {
                throw std::invalid_argument("labels: expected labels below classes (" + std::to_string(classes) +
                                            "), image " + std::to_string(i));
            }
            if (im.labels[p] > 0 && im.depth[p] > 0.0f && std::isfinite(im.depth[p])) body.push_back(p);
        }
        Random r = random_for(params.seed, 0x5a, i);
        const std::size_t keep = std::min<std::size_t>(body.size(), static_cast<std::size_t>(pixels_per_image));
        auto take = [&](int p) {
            samples.push_back({static_cast<std::int32_t>(i), p % im.width, p / im.width, im.depth[p], im.labels[p]});
        };
        if (!params.balance_classes) {
            for (std::size_t k = 0; k < keep; ++k) {  // a partial Fisher–Yates shuffle
                std::swap(body[k], body[k + r.below(body.size() - k)]);
                take(body[k]);
            }
            continue;
        }
        // Balanced: each part's pixels shuffled, then taken one per part in turn (parts in label
        // order) until `keep` are taken, so a wrist gets as many samples as the torso where it
        // has them. Small parts are what the per-class accuracy and the joints need.
        std::vector<std::vector<std::int32_t>> by_part(static_cast<std::size_t>(classes));
        for (const std::int32_t p : body) by_part[im.labels[p]].push_back(p);
        for (auto& part : by_part) {
            for (std::size_t k = 0; k + 1 < part.size(); ++k) std::swap(part[k], part[k + r.below(part.size() - k)]);
        }
        std::size_t taken = 0;
        for (std::size_t round = 0; taken < keep; ++round) {
            for (const auto& part : by_part) {
                if (round < part.size() && taken < keep) {
                    take(part[round]);
                    ++taken;
                }
            }
        }
    }
    if (samples.empty()) throw std::invalid_argument("images: expected body pixels (labels > 0 with depth), found none");

    BodyPartForest forest;
    forest.classes_ = classes;
    ThreadPool pool(params.threads);
    std::vector<BodyCrop> crops;
    crops.reserve(images.size());
    for (const LabelledImage& im : images) crops.push_back(crop_body(im));
    auto value_of = [&](const Sample& s, const float u[2], const float v[2]) {
        const BodyCrop& c = crops[static_cast<std::size_t>(s.image)];
        const float inv = 1.0f / s.depth;  // as feature() computes it
        return probe_crop(c, s.x + u[0] * inv, s.y + u[1] * inv) - probe_crop(c, s.x + v[0] * inv, s.y + v[1] * inv);
    };
    std::vector<std::int32_t> order(samples.size());
    for (int tree = 0; tree < params.trees; ++tree) {
        for (std::size_t k = 0; k < order.size(); ++k) order[k] = static_cast<std::int32_t>(k);
        struct Pending { std::int32_t node; std::size_t begin, end; int depth; };
        std::vector<Pending> stack;
        const std::int32_t root = static_cast<std::int32_t>(forest.nodes_.size());
        forest.nodes_.push_back({});
        forest.roots_.push_back(root);
        stack.push_back({root, 0, order.size(), 0});
        std::vector<Split> best(static_cast<std::size_t>(params.candidate_features));
        while (!stack.empty()) {
            const Pending job = stack.back();
            stack.pop_back();
            const std::size_t count = job.end - job.begin;
            std::vector<double> histogram(static_cast<std::size_t>(classes), 0.0);
            for (std::size_t k = job.begin; k < job.end; ++k) histogram[samples[order[k]].label] += 1.0;
            const double parent_entropy = entropy(histogram, static_cast<double>(count));
            auto make_leaf = [&] {
                Node& node = forest.nodes_[static_cast<std::size_t>(job.node)];
                const std::int32_t leaf = static_cast<std::int32_t>(forest.leaf_bytes_.size() / classes);
                node.left = node.right = -leaf - 1;
                // Probabilities are kept as q / 255 with q a byte, exactly what the model file
                // stores: a quarter of the size, and the forest in memory is the forest on disk.
                for (int c = 0; c < classes; ++c) {
                    const double q = std::round(255.0 * histogram[c] / count);
                    forest.leaf_bytes_.push_back(static_cast<std::uint8_t>(q));
                }
            };
            if (job.depth >= params.max_depth || static_cast<int>(count) < params.min_samples ||
                parent_entropy == 0.0) {
                make_leaf();
                continue;
            }
            // Candidate splits, each drawn from the node's own random stream (deterministic for
            // any thread count), evaluated in parallel.
            pool.run(params.candidate_features, [&](int candidate) {
                Random r = random_for(params.seed ^ (static_cast<std::uint64_t>(tree) << 40),
                                      static_cast<std::uint64_t>(job.node) + 1, static_cast<std::uint64_t>(candidate));
                Split split;
                for (int k = 0; k < 2; ++k) {
                    split.u[k] = static_cast<float>((2.0 * r.uniform() - 1.0) * params.max_offset_px_m);
                    split.v[k] = static_cast<float>((2.0 * r.uniform() - 1.0) * params.max_offset_px_m);
                }
                std::vector<float> values(count);
                for (std::size_t k = 0; k < count; ++k) values[k] = value_of(samples[order[job.begin + k]], split.u, split.v);
                // The thresholds, then one pass that bins every sample between the sorted
                // distinct thresholds: the left histogram of each threshold is a prefix sum of
                // the bins. Counts are whole numbers, so this gives exactly the histograms of
                // one pass per threshold, at a fraction of the cost.
                const int thresholds = params.candidate_thresholds;
                std::vector<float> drawn(static_cast<std::size_t>(thresholds));
                for (float& t : drawn) t = values[r.below(count)];
                std::vector<float> sorted(drawn);
                std::sort(sorted.begin(), sorted.end());
                sorted.erase(std::unique(sorted.begin(), sorted.end()), sorted.end());
                const std::size_t bins = sorted.size() + 1;
                std::vector<double> binned(bins * static_cast<std::size_t>(classes), 0.0);
                for (std::size_t k = 0; k < count; ++k) {
                    // the bin: how many thresholds are <= the value (value < sorted[i] for i >= bin)
                    const std::size_t bin =
                        static_cast<std::size_t>(std::upper_bound(sorted.begin(), sorted.end(), values[k]) - sorted.begin());
                    binned[bin * static_cast<std::size_t>(classes) + samples[order[job.begin + k]].label] += 1.0;
                }
                // left of sorted[i]: the bins 0..i
                std::vector<double> prefix(sorted.size() * static_cast<std::size_t>(classes));
                std::vector<double> prefix_count(sorted.size());
                std::vector<double> running(static_cast<std::size_t>(classes), 0.0);
                for (std::size_t i = 0; i < sorted.size(); ++i) {
                    double n = 0.0;
                    for (int c = 0; c < classes; ++c) {
                        running[static_cast<std::size_t>(c)] += binned[i * static_cast<std::size_t>(classes) + c];
                        prefix[i * static_cast<std::size_t>(classes) + c] = running[static_cast<std::size_t>(c)];
                        n += running[static_cast<std::size_t>(c)];
                    }
                    prefix_count[i] = n;
                }
                std::vector<double> left(static_cast<std::size_t>(classes));
                for (int t = 0; t < thresholds; ++t) {  // in the order drawn: ties go to the first
                    const float threshold = drawn[static_cast<std::size_t>(t)];
                    const std::size_t i =
                        static_cast<std::size_t>(std::lower_bound(sorted.begin(), sorted.end(), threshold) - sorted.begin());
                    std::copy(prefix.begin() + static_cast<std::ptrdiff_t>(i * classes),
                              prefix.begin() + static_cast<std::ptrdiff_t>((i + 1) * classes), left.begin());
                    const double left_count = prefix_count[i];
                    const double right_count = static_cast<double>(count) - left_count;
                    if (left_count == 0.0 || right_count == 0.0) continue;
                    std::vector<double> right(histogram);
                    for (int c = 0; c < classes; ++c) right[c] -= left[c];
                    const double gain = parent_entropy - (left_count * entropy(left, left_count) +
                                                          right_count * entropy(right, right_count)) / count;
                    if (gain > split.gain) {
                        split.gain = gain;
                        split.threshold = threshold;
                    }
                }
                best[static_cast<std::size_t>(candidate)] = split;
            });
            std::size_t winner = 0;  // ties: the lowest candidate
            for (std::size_t c = 1; c < best.size(); ++c) {
                if (best[c].gain > best[winner].gain) winner = c;
            }
            const Split split = best[winner];
            if (!(split.gain > 0.0)) {
                make_leaf();
                continue;
            }
            auto middle = std::stable_partition(order.begin() + static_cast<std::ptrdiff_t>(job.begin),
                                                order.begin() + static_cast<std::ptrdiff_t>(job.end),
                                                [&](std::int32_t k) { return value_of(samples[k], split.u, split.v) < split.threshold; });
            const std::size_t cut = static_cast<std::size_t>(middle - order.begin());
            const std::int32_t left = static_cast<std::int32_t>(forest.nodes_.size());
            forest.nodes_.push_back({});
            forest.nodes_.push_back({});
            Node& node = forest.nodes_[static_cast<std::size_t>(job.node)];
            std::copy(split.u, split.u + 2, node.u);
            std::copy(split.v, split.v + 2, node.v);
            node.threshold = split.threshold;
            node.left = left;
            node.right = left + 1;
            stack.push_back({left + 1, cut, job.end, job.depth + 1});
            stack.push_back({left, job.begin, cut, job.depth + 1});
        }
    }
    return forest;
}

#if defined(MUTUALMOCAP_AVX2_WALK)
namespace {

// probe() without a mask, on 8 lanes: the depth where the probe lands inside the image on a
// pixel with depth > 0, the background constant elsewhere (off the image, or a lane not live).
// The same float operations in the same order as probe(), so the same values.
__attribute__((target("avx2"))) inline __m256 probe8(const float* depth, __m256 px, __m256 py, __m256 width,
                                                       __m256 height, __m256i row, __m256 live) {
    const __m256 zero = _mm256_setzero_ps();
    const __m256 rx = _mm256_add_ps(px, _mm256_set1_ps(0.5f));
    const __m256 ry = _mm256_add_ps(py, _mm256_set1_ps(0.5f));
    __m256 inside = _mm256_and_ps(_mm256_cmp_ps(rx, zero, _CMP_GE_OQ), _mm256_cmp_ps(ry, zero, _CMP_GE_OQ));
    inside = _mm256_and_ps(inside, _mm256_and_ps(_mm256_cmp_ps(rx, width, _CMP_LT_OQ),
                                                 _mm256_cmp_ps(ry, height, _CMP_LT_OQ)));
    inside = _mm256_and_ps(inside, live);
    // Lanes outside convert to garbage, but the masked gather reads nothing for them.
    const __m256i index = _mm256_add_epi32(_mm256_mullo_epi32(_mm256_cvttps_epi32(ry), row), _mm256_cvttps_epi32(rx));
    const __m256 d = _mm256_mask_i32gather_ps(zero, depth, index, inside, 4);
    const __m256 on_body = _mm256_and_ps(inside, _mm256_cmp_ps(d, zero, _CMP_GT_OQ));
    return _mm256_blendv_ps(_mm256_set1_ps(kForestBackgroundM), d, on_body);
}

// One tree for up to 16 pixels, 8 lanes at a time in two interleaved groups (so that one
// group's node fetches overlap the other's): the leaf node each pixel reaches, into `at`. The
// path of every pixel is the one classify_pixel takes: the same features, compared the same way.
__attribute__((target("avx2"))) void walk_tree_avx2(const BodyPartForest::Node* nodes, const float* depth, int w,
                                                      int h, std::int32_t root, const int* xs, const int* ys,
                                                      const float* inverse, int n, std::int32_t* at) {
    static_assert(sizeof(BodyPartForest::Node) == 32, "a node is 8 words: u0 u1 v0 v1 threshold left right pad");
    const float* words = reinterpret_cast<const float*>(nodes);
    const int* ints = reinterpret_cast<const int*>(nodes);
    const __m256 width = _mm256_set1_ps(static_cast<float>(w)), height = _mm256_set1_ps(static_cast<float>(h));
    const __m256i row = _mm256_set1_epi32(w);
    const __m256i lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    __m256i node[2], live[2];
    __m256 x[2], y[2], inv[2];
    for (int g = 0; g < 2; ++g) {
        node[g] = _mm256_set1_epi32(root);
        live[g] = _mm256_cmpgt_epi32(_mm256_set1_epi32(n - 8 * g), lanes);
        x[g] = _mm256_cvtepi32_ps(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(xs + 8 * g)));
        y[g] = _mm256_cvtepi32_ps(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(ys + 8 * g)));
        inv[g] = _mm256_loadu_ps(inverse + 8 * g);
    }
    for (bool moving = true; moving;) {
        moving = false;
        for (int g = 0; g < 2; ++g) {
            if (_mm256_testz_si256(live[g], live[g])) continue;
            const __m256i word = _mm256_slli_epi32(node[g], 3);
            const __m256i left = _mm256_mask_i32gather_epi32(_mm256_setzero_si256(), ints + 5, word, live[g], 4);
            live[g] = _mm256_andnot_si256(_mm256_cmpgt_epi32(_mm256_setzero_si256(), left), live[g]);  // a leaf stops
            if (_mm256_testz_si256(live[g], live[g])) continue;
            moving = true;
            const __m256 on = _mm256_castsi256_ps(live[g]);
            const __m256 zero = _mm256_setzero_ps();
            const __m256 u0 = _mm256_mask_i32gather_ps(zero, words + 0, word, on, 4);
            const __m256 u1 = _mm256_mask_i32gather_ps(zero, words + 1, word, on, 4);
            const __m256 v0 = _mm256_mask_i32gather_ps(zero, words + 2, word, on, 4);
            const __m256 v1 = _mm256_mask_i32gather_ps(zero, words + 3, word, on, 4);
            const __m256 threshold = _mm256_mask_i32gather_ps(zero, words + 4, word, on, 4);
            const __m256i right = _mm256_mask_i32gather_epi32(_mm256_setzero_si256(), ints + 6, word, live[g], 4);
            const __m256 du = probe8(depth, _mm256_add_ps(x[g], _mm256_mul_ps(u0, inv[g])),
                                     _mm256_add_ps(y[g], _mm256_mul_ps(u1, inv[g])), width, height, row, on);
            const __m256 dv = probe8(depth, _mm256_add_ps(x[g], _mm256_mul_ps(v0, inv[g])),
                                     _mm256_add_ps(y[g], _mm256_mul_ps(v1, inv[g])), width, height, row, on);
            const __m256 go_left = _mm256_cmp_ps(_mm256_sub_ps(du, dv), threshold, _CMP_LT_OQ);
            const __m256i next = _mm256_castps_si256(
                _mm256_blendv_ps(_mm256_castsi256_ps(right), _mm256_castsi256_ps(left), go_left));
            node[g] = _mm256_castps_si256(
                _mm256_blendv_ps(_mm256_castsi256_ps(node[g]), _mm256_castsi256_ps(next), on));
        }
    }
    alignas(32) std::int32_t out[16];
    _mm256_store_si256(reinterpret_cast<__m256i*>(out), node[0]);
    _mm256_store_si256(reinterpret_cast<__m256i*>(out + 8), node[1]);
    std::copy(out, out + n, at);
}

bool cpu_has_avx2() {
    static const bool has = __builtin_cpu_supports("avx2");
    return has;
}

}  // namespace
#endif

void BodyPartForest::classify_pixel(const float* depth, const std::uint8_t* mask, int width, int height, int x,
                                    int y, float* probabilities) const {
    const float share = 1.0f / static_cast<float>(roots_.size());
    const float d = depth[static_cast<std::size_t>(y) * width + x];
    std::fill(probabilities, probabilities + classes_, 0.0f);
    for (const std::int32_t root : roots_) {
        std::int32_t at = root;
        while (nodes_[static_cast<std::size_t>(at)].left >= 0) {
            const Node& node = nodes_[static_cast<std::size_t>(at)];
            at = feature(depth, mask, width, height, x, y, d, node.u, node.v) < node.threshold ? node.left
                                                                                               : node.right;
        }
        const std::uint8_t* leaf = leaf_bytes_.data() +
                                   static_cast<std::size_t>(-nodes_[static_cast<std::size_t>(at)].left - 1) * classes_;
        for (int c = 0; c < classes_; ++c) probabilities[c] += share * kByteProbability[leaf[c]];
    }
}

void BodyPartForest::classify_pixels(const float* depth, const std::uint8_t* mask, int width, int height,
                                     const std::int32_t* pixels, int count, float* probabilities) const {
    constexpr int kBatch = 16;
    const float share = 1.0f / static_cast<float>(roots_.size());
    std::fill(probabilities, probabilities + static_cast<std::size_t>(count) * classes_, 0.0f);
    // The vector walk (AVX2, 16 pixels in two groups of 8 lanes) where the CPU has it, for
    // unmasked images with indices that fit its 32-bit lanes; else the scalar walk, 16 pixels
    // interleaved with each next node prefetched. Both take classify_pixel's paths exactly.
#if defined(MUTUALMOCAP_AVX2_WALK)
    const bool vector_walk = mask == nullptr && cpu_has_avx2() && nodes_.size() < (std::size_t{1} << 27) &&
                             static_cast<std::int64_t>(width) * height < (std::int64_t{1} << 31);
#else
    const bool vector_walk = false;
#endif
    for (int begin = 0; begin < count; begin += kBatch) {
        const int n = std::min(kBatch, count - begin);
        int xs[kBatch] = {}, ys[kBatch] = {};
        float inverse[kBatch] = {};
        for (int i = 0; i < n; ++i) {
            const std::int32_t p = pixels[begin + i];
            xs[i] = p % width;
            ys[i] = p / width;
            inverse[i] = 1.0f / depth[p];
        }
        for (const std::int32_t root : roots_) {  // tree by tree, as classify_pixel sums them
            std::int32_t at[kBatch];
            if (vector_walk) {
#if defined(MUTUALMOCAP_AVX2_WALK)
                walk_tree_avx2(nodes_.data(), depth, width, height, root, xs, ys, inverse, n, at);
#endif
            } else {
                for (int i = 0; i < n; ++i) at[i] = root;
                for (bool moving = true; moving;) {
                    moving = false;
                    for (int i = 0; i < n; ++i) {
                        const Node& node = nodes_[static_cast<std::size_t>(at[i])];
                        if (node.left < 0) continue;
                        at[i] = feature_scaled(depth, mask, width, height, xs[i], ys[i], inverse[i], node.u,
                                               node.v) < node.threshold
                                    ? node.left
                                    : node.right;
                        __builtin_prefetch(&nodes_[static_cast<std::size_t>(at[i])]);
                        moving = true;
                    }
                }
            }
            // All the batch's leaves are fetched at once before any is read (else each one's
            // cache miss comes alone).
            const std::uint8_t* leaves[kBatch];
            for (int i = 0; i < n; ++i) {
                leaves[i] = leaf_bytes_.data() +
                            static_cast<std::size_t>(-nodes_[static_cast<std::size_t>(at[i])].left - 1) * classes_;
                __builtin_prefetch(leaves[i]);
                __builtin_prefetch(leaves[i] + classes_ - 1);
            }
            for (int i = 0; i < n; ++i) {
                float* out = probabilities + static_cast<std::size_t>(begin + i) * classes_;
                for (int c = 0; c < classes_; ++c) out[c] += share * kByteProbability[leaves[i][c]];
            }
        }
    }
}

void BodyPartForest::classify(const float* depth, const std::uint8_t* mask, int width, int height,
                              float* probabilities) const {
    for (int y = 0; y < height; ++y) {
        for (int x = 0; x < width; ++x) {
            const std::size_t p = static_cast<std::size_t>(y) * width + x;
            float* out = probabilities + p * classes_;
            const float d = depth[p];
            const bool on_body = mask != nullptr ? mask[p] != 0 : d > 0.0f;
            if (!on_body || !(d > 0.0f)) {
                std::fill(out, out + classes_, 0.0f);
                continue;
            }
            classify_pixel(depth, mask, width, height, x, y, out);
        }
    }
}

std::vector<std::uint8_t> BodyPartForest::serialize() const {
    std::vector<std::uint8_t> out(kMagic, kMagic + 8);
    put(out, kVersion);
    put(out, static_cast<std::uint32_t>(classes_));
    put(out, static_cast<std::uint32_t>(roots_.size()));
    put(out, static_cast<std::uint32_t>(nodes_.size()));
    const std::size_t leaves = leaf_bytes_.size() / static_cast<std::size_t>(std::max(classes_, 1));
    put(out, static_cast<std::uint32_t>(leaves));
    for (const std::int32_t r : roots_) put(out, r);
    for (const Node& n : nodes_) {
        if (n.left < 0) {  // a leaf: its offsets and threshold are unused (zero)
            out.push_back(kLeafNode);
            put(out, static_cast<std::uint32_t>(-static_cast<std::int64_t>(n.left) - 1));
            continue;
        }
        out.push_back(kInternalNode);
        put(out, n.u[0]); put(out, n.u[1]); put(out, n.v[0]); put(out, n.v[1]);
        put(out, n.threshold); put(out, n.left); put(out, n.right);
    }
    for (std::size_t leaf = 0; leaf < leaves; ++leaf) {
        const std::uint8_t* q = leaf_bytes_.data() + leaf * static_cast<std::size_t>(classes_);
        std::uint8_t count = 0;
        for (int c = 0; c < classes_; ++c) count += q[c] > 0 ? 1 : 0;
        out.push_back(count);
        for (int c = 0; c < classes_; ++c) {
            if (q[c] > 0) {
                out.push_back(static_cast<std::uint8_t>(c));
                out.push_back(q[c]);
            }
        }
    }
    put(out, crc32(out.data(), out.size()));
    return out;
}

BodyPartForest BodyPartForest::deserialize(const std::uint8_t* data, std::size_t size,
                                           const std::string& source) {
    auto fail = [&](const std::string& what) {
        throw std::invalid_argument(source + ": not a body-part forest model of version " +
                                    std::to_string(kVersion) + ": " + what);
    };
    const std::size_t header = 8 + 5 * 4;
    if (size < header + 4) fail("the file is too short (" + std::to_string(size) + " bytes)");
    if (std::memcmp(data, kMagic, 8) != 0) fail("it does not start with MMFOREST");
    std::size_t at = 8;
    const auto version = get<std::uint32_t>(data, at);
    if (version != kVersion) fail("it is version " + std::to_string(version));
    std::uint32_t stored;
    std::memcpy(&stored, data + size - 4, 4);
    if (crc32(data, size - 4) != stored) fail("its checksum does not match (truncated or damaged)");
    const auto classes = get<std::uint32_t>(data, at);
    const auto trees = get<std::uint32_t>(data, at);
    const auto nodes = get<std::uint32_t>(data, at);
    const auto leaves = get<std::uint32_t>(data, at);
    const std::size_t end = size - 4;
    // the smallest possible body: roots, 5 bytes a node, 1 byte a leaf
    if (classes < 2 || classes > 255 || trees == 0 || nodes == 0 || leaves == 0 ||
        header + 4ull * trees + 5ull * nodes + 1ull * leaves > end) {
        fail("its counts are inconsistent with its size");
    }
    auto need = [&](std::size_t bytes) {
        if (at + bytes > end) fail("it ends early (truncated or damaged)");
    };
    BodyPartForest forest;
    forest.classes_ = static_cast<int>(classes);
    for (std::uint32_t t = 0; t < trees; ++t) forest.roots_.push_back(get<std::int32_t>(data, at));
    forest.nodes_.resize(nodes);
    for (Node& n : forest.nodes_) {
        need(1);
        const std::uint8_t kind = data[at++];
        if (kind == kLeafNode) {
            need(4);
            const auto leaf = get<std::uint32_t>(data, at);
            if (leaf >= leaves) fail("a leaf is out of range");
            n.left = n.right = -static_cast<std::int32_t>(leaf) - 1;
        } else if (kind == kInternalNode) {
            need(28);
            n.u[0] = get<float>(data, at); n.u[1] = get<float>(data, at);
            n.v[0] = get<float>(data, at); n.v[1] = get<float>(data, at);
            n.threshold = get<float>(data, at);
            n.left = get<std::int32_t>(data, at);
            n.right = get<std::int32_t>(data, at);
        } else {
            fail("a node has an unknown kind " + std::to_string(kind));
        }
    }
    forest.leaf_bytes_.assign(static_cast<std::size_t>(leaves) * classes, 0);
    for (std::uint32_t leaf = 0; leaf < leaves; ++leaf) {
        need(1);
        const std::uint8_t count = data[at++];
        need(2ull * count);
        std::uint8_t* p = forest.leaf_bytes_.data() + static_cast<std::size_t>(leaf) * classes;
        for (std::uint8_t k = 0; k < count; ++k) {
            const std::uint8_t c = data[at++];
            const std::uint8_t q = data[at++];
            if (c >= classes) fail("a leaf names a class out of range");
            p[c] = q;
        }
    }
    if (at != end) fail("it holds " + std::to_string(end - at) + " bytes more than its counts say");
    for (const std::int32_t r : forest.roots_) {
        if (r < 0 || static_cast<std::uint32_t>(r) >= nodes) fail("a tree's root is out of range");
    }
    for (std::uint32_t i = 0; i < nodes; ++i) {
        const Node& n = forest.nodes_[i];
        if (n.left >= 0) {
            // children come after their parent (as training writes them): no cycles possible
            if (static_cast<std::uint32_t>(n.left) >= nodes || n.right < 0 || static_cast<std::uint32_t>(n.right) >= nodes ||
                static_cast<std::uint32_t>(n.left) <= i || static_cast<std::uint32_t>(n.right) <= i) {
                fail("a node's children are out of range");
            }
        }
    }
    return forest;
}

}  // namespace mutualmocap
