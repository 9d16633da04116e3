// Person segmentation for the body tracker (issue 4): separates people from the floor, the
// room, the furniture and each other in a depth image seen by a level camera.
//
// The floor is horizontal in a level (Base) image, so it is the lowest height (camera y, which
// points down) at which many points pile up; points within a margin of it are dropped. What
// remains is split into connected components on the pixel grid (4-neighbours whose depths differ
// by less than a depth-dependent step), components standing on one spot of the floor are merged
// (a body split by a depth jump), and a group is a person when its size in metres is a
// person's: tall enough, not wider than a person, reaching high enough above the floor.
#pragma once

#include <cstdint>
#include <vector>

#include "mutualmocap/intrinsics.hpp"

namespace mutualmocap {

struct SegmentationParams {
    float floor_margin_m = 0.05f;       // points up to this height above the floor are floor
    float min_floor_share = 0.02f;      // a floor bin holds at least this share of the valid points
    float min_floor_width_m = 1.2f;     // and spreads at least this wide across the image (x)
    float max_range_m = 6.0f;           // farther points are ignored
    float step_m = 0.04f;               // neighbours join if |dz| < step_m + step_per_m2 * z^2
    float step_per_m2 = 0.01f;          // (the structured-light noise grows with z^2)
    float min_area_m2 = 0.06f;          // a person shows at least this much surface
    float min_height_m = 0.45f;         // vertical extent of a person in view
    float max_height_m = 2.5f;
    float max_width_m = 1.5f;           // horizontal extent (x and z) of a person
    float min_top_above_floor_m = 0.9f; // a person reaches above a table top (when a floor is seen)
    float min_piece_area_m2 = 0.004f;   // smaller components are noise, dropped
    float merge_gap_m = 0.3f;           // pieces whose footprints come this close ...
    float merge_distance_m = 0.45f;     // ... and whose footprint centres are this close are one body
};

struct PersonSegment {
    int id = 0;                  // the value of its pixels in the label image, 1 ... 255
    int pixels = 0;
    float area_m2 = 0.0f;        // the summed footprint of its pixels, (z/fx)(z/fy) each
    float centroid[3] = {0, 0, 0};   // camera frame, metres
    float low[3] = {0, 0, 0};        // bounding box in the camera frame
    float high[3] = {0, 0, 0};
    int x0 = 0, y0 = 0, x1 = 0, y1 = 0;   // pixel box, inclusive
};

struct Segmentation {
    bool floor_found = false;
    float floor_y_m = 0.0f;      // the floor's camera-frame y (down) when found
    std::vector<PersonSegment> people;   // sorted by centroid x, ids 1 ... n in that order
};

class PersonSegmenter {
public:
    PersonSegmenter(const Intrinsics& intrinsics, const SegmentationParams& params);

    // depth: height x width metres (0 = none), labels: height x width, written with the person
    // ids (0 = not a person). At most 255 people are kept (the largest).
    Segmentation segment(const float* depth, std::uint8_t* labels);

    const Intrinsics& intrinsics() const { return k_; }

private:
    Intrinsics k_;
    SegmentationParams params_;
    std::vector<std::int32_t> component_;   // per pixel: component index, -1 none, -2 dropped
    std::vector<std::int32_t> stack_;
    std::vector<int> histogram_;            // floor search: points per height bin
    std::vector<float> span_low_, span_high_;   // and their x extent
};

}  // namespace mutualmocap
