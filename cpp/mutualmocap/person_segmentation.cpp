#include "mutualmocap/person_segmentation.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace mutualmocap {

namespace {

constexpr float kFloorBinM = 0.02f;
constexpr float kFloorLowestM = 0.2f;   // the floor is searched from this far below the camera
constexpr float kFloorHighestM = 3.0f;

}  // namespace

PersonSegmenter::PersonSegmenter(const Intrinsics& intrinsics, const SegmentationParams& params)
    : k_(intrinsics), params_(params) {
    k_.validate("intrinsics");
    const SegmentationParams& p = params_;
    if (!(p.floor_margin_m >= 0.0f) || !(p.min_floor_share > 0.0f && p.min_floor_share <= 1.0f) ||
        !(p.max_range_m > 0.0f) || !(p.step_m > 0.0f) || !(p.step_per_m2 >= 0.0f) || !(p.min_area_m2 >= 0.0f) ||
        !(p.min_height_m >= 0.0f) || !(p.max_height_m > p.min_height_m) || !(p.max_width_m > 0.0f) ||
        !(p.min_top_above_floor_m >= 0.0f) || !(p.min_floor_width_m >= 0.0f) ||
        !(p.min_piece_area_m2 >= 0.0f) || !(p.merge_gap_m >= 0.0f) || !(p.merge_distance_m >= 0.0f)) {
        throw std::invalid_argument(
            "params: expected non-negative margins and sizes, a floor share in (0, 1] and max_height_m > min_height_m");
    }
    const std::size_t n = static_cast<std::size_t>(k_.width) * k_.height;
    component_.resize(n);
    stack_.reserve(n);
    histogram_.resize(static_cast<std::size_t>((kFloorHighestM - kFloorLowestM) / kFloorBinM) + 1);
    span_low_.resize(histogram_.size());
    span_high_.resize(histogram_.size());
}

Segmentation PersonSegmenter::segment(const float* depth, std::uint8_t* labels) {
    const int w = k_.width, h = k_.height;
    const float fx = static_cast<float>(k_.fx), fy = static_cast<float>(k_.fy);
    const float cx = static_cast<float>(k_.cx), cy = static_cast<float>(k_.cy);
    const std::size_t n = static_cast<std::size_t>(w) * h;
    auto valid = [&](float d) { return d > 0.0f && d <= params_.max_range_m; };
    auto height_of = [&](int y, float d) { return (static_cast<float>(y) - cy) * d / fy; };

    // The floor: the lowest camera height at which many points pile up.
    Segmentation result;
    std::fill(histogram_.begin(), histogram_.end(), 0);
    std::fill(span_low_.begin(), span_low_.end(), 1e30f);
    std::fill(span_high_.begin(), span_high_.end(), -1e30f);
    int valid_count = 0;
    for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
            const float d = depth[static_cast<std::size_t>(y) * w + x];
            if (!valid(d)) continue;
            ++valid_count;
            const float down = height_of(y, d);
            if (down < kFloorLowestM || down >= kFloorHighestM) continue;
            const std::size_t bin = static_cast<std::size_t>((down - kFloorLowestM) / kFloorBinM);
            const float across = (static_cast<float>(x) - cx) * d / fx;
            ++histogram_[bin];
            span_low_[bin] = std::min(span_low_[bin], across);
            span_high_[bin] = std::max(span_high_[bin], across);
        }
    }
    const int needed = std::max(50, static_cast<int>(params_.min_floor_share * static_cast<float>(valid_count)));
    for (int b = static_cast<int>(histogram_.size()) - 1; b >= 0; --b) {
        // A floor is many points spread wide (a person's feet are many points too, but narrow).
        if (histogram_[static_cast<std::size_t>(b)] < needed ||
            span_high_[static_cast<std::size_t>(b)] - span_low_[static_cast<std::size_t>(b)] < params_.min_floor_width_m) {
            continue;
        }
        // Climb to the local peak (the floor's noise spreads it over neighbouring bins).
        while (b > 0 && histogram_[static_cast<std::size_t>(b - 1)] > histogram_[static_cast<std::size_t>(b)]) --b;
        while (b + 1 < static_cast<int>(histogram_.size()) &&
               histogram_[static_cast<std::size_t>(b + 1)] > histogram_[static_cast<std::size_t>(b)]) {
            ++b;
        }
        result.floor_found = true;
        result.floor_y_m = kFloorLowestM + (static_cast<float>(b) + 0.5f) * kFloorBinM;
        break;
    }
    // A point counts as floor from half a bin plus the margin above the floor's bin centre.
    const float floor_cut = result.floor_y_m - 0.5f * kFloorBinM - params_.floor_margin_m;

    // Connected components of the remaining points.
    for (std::size_t p = 0; p < n; ++p) {
        const float d = depth[p];
        const int y = static_cast<int>(p / static_cast<std::size_t>(w));
        const bool floor = result.floor_found && height_of(y, d) > floor_cut;
        component_[p] = valid(d) && !floor ? -1 : -2;
    }
    // The pieces: components big enough to matter (speckles of noise are dropped).
    struct Piece {
        PersonSegment s;
        double sum[3] = {0, 0, 0};
        std::int32_t component = 0;
        std::size_t group = 0;
    };
    std::vector<Piece> pieces;
    std::int32_t next = 0;
    for (std::size_t seed = 0; seed < n; ++seed) {
        if (component_[seed] != -1) continue;
        Piece piece;
        PersonSegment& s = piece.s;
        s.x0 = w; s.y0 = h; s.x1 = -1; s.y1 = -1;
        for (int a = 0; a < 3; ++a) { s.low[a] = 1e30f; s.high[a] = -1e30f; }
        stack_.clear();
        stack_.push_back(static_cast<std::int32_t>(seed));
        component_[seed] = next;
        while (!stack_.empty()) {
            const std::int32_t p = stack_.back();
            stack_.pop_back();
            const int x = p % w, y = p / w;
            const float d = depth[p];
            const float point[3] = {(static_cast<float>(x) - cx) * d / fx, (static_cast<float>(y) - cy) * d / fy, d};
            for (int a = 0; a < 3; ++a) {
                s.low[a] = std::min(s.low[a], point[a]);
                s.high[a] = std::max(s.high[a], point[a]);
                piece.sum[a] += point[a];
            }
            ++s.pixels;
            s.area_m2 += (d / fx) * (d / fy);
            s.x0 = std::min(s.x0, x); s.x1 = std::max(s.x1, x);
            s.y0 = std::min(s.y0, y); s.y1 = std::max(s.y1, y);
            const float step = params_.step_m + params_.step_per_m2 * d * d;
            const std::int32_t neighbours[4] = {x > 0 ? p - 1 : -1, x + 1 < w ? p + 1 : -1, y > 0 ? p - w : -1,
                                                y + 1 < h ? p + w : -1};
            for (const std::int32_t q : neighbours) {
                if (q < 0 || component_[static_cast<std::size_t>(q)] != -1) continue;
                if (std::fabs(depth[q] - d) >= step) continue;
                component_[static_cast<std::size_t>(q)] = next;
                stack_.push_back(q);
            }
        }
        if (s.area_m2 >= params_.min_piece_area_m2) {
            piece.component = next;
            pieces.push_back(piece);
        }
        ++next;
    }

    // A person at a depth jump (an arm across the body, a turned torso) falls into pieces:
    // pieces whose floor footprints (x, z boxes, grown by merge_gap_m) touch and whose
    // footprint centres lie within merge_distance_m are one body. Union-find over the pieces.
    std::vector<std::size_t> parent(pieces.size());
    for (std::size_t i = 0; i < parent.size(); ++i) parent[i] = i;
    auto root = [&](std::size_t i) {
        while (parent[i] != i) i = parent[i] = parent[parent[i]];
        return i;
    };
    const float gap = params_.merge_gap_m;
    for (std::size_t i = 0; i < pieces.size(); ++i) {
        const Piece& a = pieces[i];
        for (std::size_t j = i + 1; j < pieces.size(); ++j) {
            const Piece& b = pieces[j];
            const bool touch = a.s.low[0] - gap <= b.s.high[0] && b.s.low[0] - gap <= a.s.high[0] &&
                               a.s.low[2] - gap <= b.s.high[2] && b.s.low[2] - gap <= a.s.high[2];
            const double dx = a.sum[0] / a.s.pixels - b.sum[0] / b.s.pixels;
            const double dz = a.sum[2] / a.s.pixels - b.sum[2] / b.s.pixels;
            if (touch && dx * dx + dz * dz <= static_cast<double>(params_.merge_distance_m) * params_.merge_distance_m) {
                parent[root(j)] = root(i);
            }
        }
    }
    std::vector<Piece> groups;   // merged statistics, one per root
    std::vector<std::size_t> group_of_root(pieces.size(), static_cast<std::size_t>(-1));
    for (std::size_t i = 0; i < pieces.size(); ++i) {
        const std::size_t r = root(i);
        if (group_of_root[r] == static_cast<std::size_t>(-1)) {
            group_of_root[r] = groups.size();
            groups.push_back(pieces[i]);
        } else {
            Piece& g = groups[group_of_root[r]];
            const PersonSegment& s = pieces[i].s;
            for (int a = 0; a < 3; ++a) {
                g.s.low[a] = std::min(g.s.low[a], s.low[a]);
                g.s.high[a] = std::max(g.s.high[a], s.high[a]);
                g.sum[a] += pieces[i].sum[a];
            }
            g.s.pixels += s.pixels;
            g.s.area_m2 += s.area_m2;
            g.s.x0 = std::min(g.s.x0, s.x0); g.s.x1 = std::max(g.s.x1, s.x1);
            g.s.y0 = std::min(g.s.y0, s.y0); g.s.y1 = std::max(g.s.y1, s.y1);
        }
        pieces[i].group = group_of_root[r];
    }
    std::vector<PersonSegment> found;
    std::vector<std::size_t> found_group;
    for (std::size_t g = 0; g < groups.size(); ++g) {
        PersonSegment s = groups[g].s;
        for (int a = 0; a < 3; ++a) s.centroid[a] = static_cast<float>(groups[g].sum[a] / s.pixels);
        const float tall = s.high[1] - s.low[1];
        const bool person_sized = s.area_m2 >= params_.min_area_m2 && tall >= params_.min_height_m &&
                                  tall <= params_.max_height_m && s.high[0] - s.low[0] <= params_.max_width_m &&
                                  s.high[2] - s.low[2] <= params_.max_width_m &&
                                  (!result.floor_found ||
                                   result.floor_y_m - s.low[1] >= params_.min_top_above_floor_m);
        if (person_sized) {
            found.push_back(s);
            found_group.push_back(g);
        }
    }

    // Keep the 255 largest, number them from left to right.
    std::vector<std::size_t> order(found.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(),
                     [&](std::size_t a, std::size_t b) { return found[a].area_m2 > found[b].area_m2; });
    if (order.size() > 255) order.resize(255);
    std::stable_sort(order.begin(), order.end(),
                     [&](std::size_t a, std::size_t b) { return found[a].centroid[0] < found[b].centroid[0]; });
    std::vector<std::uint8_t> id_of_group(groups.size(), 0);
    for (std::size_t i = 0; i < order.size(); ++i) {
        PersonSegment s = found[order[i]];
        s.id = static_cast<int>(i) + 1;
        id_of_group[found_group[order[i]]] = static_cast<std::uint8_t>(s.id);
        result.people.push_back(s);
    }
    std::vector<std::uint8_t> id_of(static_cast<std::size_t>(next), 0);
    for (const Piece& piece : pieces) id_of[static_cast<std::size_t>(piece.component)] = id_of_group[piece.group];
    for (std::size_t p = 0; p < n; ++p) {
        labels[p] = component_[p] >= 0 ? id_of[static_cast<std::size_t>(component_[p])] : 0;
    }
    return result;
}

}  // namespace mutualmocap
