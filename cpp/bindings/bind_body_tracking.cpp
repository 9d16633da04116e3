// nanobind glue for person segmentation and joint proposals (the body tracker's C++ stages).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/vector.h>

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "mutualmocap/joint_proposals.hpp"
#include "mutualmocap/person_segmentation.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using mutualmocap::Intrinsics;
using mutualmocap::JointProposer;
using mutualmocap::PersonSegmenter;

namespace {

using Depth = nb::ndarray<const float, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Labels = nb::ndarray<const std::uint8_t, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using LabelsOut = nb::ndarray<std::uint8_t, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using SegmentsOut = nb::ndarray<double, nb::shape<-1, 16>, nb::c_contig, nb::device::cpu>;
using JointsOut = nb::ndarray<float, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using ConfidenceOut = nb::ndarray<float, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

Intrinsics intrinsics_of(double fx, double fy, double cx, double cy, int width, int height) {
    Intrinsics k;
    k.fx = fx; k.fy = fy; k.cx = cx; k.cy = cy; k.width = width; k.height = height;
    return k;
}

void check_image(const char* name, std::size_t rows, std::size_t cols, const Intrinsics& k) {
    if (rows != static_cast<std::size_t>(k.height) || cols != static_cast<std::size_t>(k.width)) {
        throw std::invalid_argument(std::string(name) + ": expected shape (" + std::to_string(k.height) + ", " +
                                    std::to_string(k.width) + ") of the intrinsics, got (" + std::to_string(rows) +
                                    ", " + std::to_string(cols) + ")");
    }
}

}  // namespace

void bind_body_tracking(nb::module_& m) {
    nb::class_<PersonSegmenter>(m, "PersonSegmenter")
        .def("__init__",
             [](PersonSegmenter* self, double fx, double fy, double cx, double cy, int width, int height,
                float floor_margin_m, float max_range_m, float step_m, float step_per_m2, float min_area_m2,
                float min_height_m, float max_height_m, float max_width_m, float min_top_above_floor_m,
                float min_floor_width_m, float min_piece_area_m2, float merge_gap_m, float merge_distance_m) {
                 mutualmocap::SegmentationParams p;
                 p.floor_margin_m = floor_margin_m; p.max_range_m = max_range_m; p.step_m = step_m;
                 p.step_per_m2 = step_per_m2; p.min_area_m2 = min_area_m2; p.min_height_m = min_height_m;
                 p.max_height_m = max_height_m; p.max_width_m = max_width_m;
                 p.min_top_above_floor_m = min_top_above_floor_m;
                 p.min_floor_width_m = min_floor_width_m;
                 p.min_piece_area_m2 = min_piece_area_m2;
                 p.merge_gap_m = merge_gap_m;
                 p.merge_distance_m = merge_distance_m;
                 new (self) PersonSegmenter(intrinsics_of(fx, fy, cx, cy, width, height), p);
             },
             "fx"_a, "fy"_a, "cx"_a, "cy"_a, "width"_a, "height"_a, "floor_margin_m"_a, "max_range_m"_a, "step_m"_a,
             "step_per_m2"_a, "min_area_m2"_a, "min_height_m"_a, "max_height_m"_a, "max_width_m"_a,
             "min_top_above_floor_m"_a, "min_floor_width_m"_a, "min_piece_area_m2"_a, "merge_gap_m"_a,
             "merge_distance_m"_a)
        // Writes the label image; returns (floor_found, floor_y_m, segments) where each row of
        // segments (at most 255 rows, of a (255, 16) buffer) is id, pixels, area_m2,
        // centroid xyz, low xyz, high xyz, x0, y0, x1, y1.
        .def("segment",
             [](PersonSegmenter& self, Depth depth, LabelsOut labels, SegmentsOut segments) {
                 check_image("depth_m", depth.shape(0), depth.shape(1), self.intrinsics());
                 check_image("labels", labels.shape(0), labels.shape(1), self.intrinsics());
                 if (segments.shape(0) < 255) throw std::invalid_argument("segments: expected at least 255 rows");
                 mutualmocap::Segmentation result;
                 {
                     nb::gil_scoped_release release;
                     result = self.segment(depth.data(), labels.data());
                 }
                 double* row = segments.data();
                 for (const auto& s : result.people) {
                     const double values[16] = {double(s.id), double(s.pixels), s.area_m2, s.centroid[0],
                                                s.centroid[1], s.centroid[2], s.low[0], s.low[1], s.low[2],
                                                s.high[0], s.high[1], s.high[2], double(s.x0), double(s.y0),
                                                double(s.x1), double(s.y1)};
                     std::copy(values, values + 16, row);
                     row += 16;
                 }
                 return nb::make_tuple(result.floor_found, result.floor_y_m, result.people.size());
             },
             "depth_m"_a, "labels"_a, "segments"_a);

    nb::class_<JointProposer>(m, "JointProposer")
        .def("__init__",
             [](JointProposer* self, const mutualmocap::BodyPartForest& forest, std::vector<int> part_to_joint,
                std::vector<float> push_back_m, std::vector<float> bandwidth_m, double fx, double fy, double cx,
                double cy, int width, int height, int stride, float min_probability, int max_points, int seeds,
                int iterations, float full_confidence_area_m2, int smoothing_radius, float smoothing_depth_gate_m) {
                 mutualmocap::JointProposalParams p;
                 p.smoothing_radius = smoothing_radius; p.smoothing_depth_gate_m = smoothing_depth_gate_m;
                 p.stride = stride; p.min_probability = min_probability;
                 p.max_points = max_points; p.seeds = seeds; p.iterations = iterations;
                 p.full_confidence_area_m2 = full_confidence_area_m2;
                 new (self) JointProposer(forest, std::move(part_to_joint), std::move(push_back_m),
                                          std::move(bandwidth_m), intrinsics_of(fx, fy, cx, cy, width, height), p);
             },
             "forest"_a, "part_to_joint"_a, "push_back_m"_a, "bandwidth_m"_a, "fx"_a, "fy"_a, "cx"_a, "cy"_a,
             "width"_a, "height"_a, "stride"_a, "min_probability"_a, "max_points"_a, "seeds"_a, "iterations"_a,
             "full_confidence_area_m2"_a, "smoothing_radius"_a, "smoothing_depth_gate_m"_a)
        .def_prop_ro("joint_count", &JointProposer::joint_count)
        .def("last_parts",
             [](const JointProposer& self, LabelsOut parts) {
                 const auto& k = self.intrinsics();
                 check_image("parts", parts.shape(0), parts.shape(1), k);
                 self.last_parts(parts.data());
             },
             "parts"_a, "The most probable part of each pixel the last propose() classified, written into parts.")
        .def("propose",
             [](JointProposer& self, Depth depth, Labels labels, int id, int x0, int y0, int x1, int y1,
                JointsOut joints, ConfidenceOut confidence) {
                 if (depth.shape(0) != labels.shape(0) || depth.shape(1) != labels.shape(1)) {
                     throw std::invalid_argument("labels: expected the shape of depth_m");
                 }
                 if (id < 1 || id > 255) throw std::invalid_argument("id: expected 1..255, got " + std::to_string(id));
                 const std::size_t j = static_cast<std::size_t>(self.joint_count());
                 if (joints.shape(0) != j || confidence.shape(0) != j) {
                     throw std::invalid_argument("joints, confidence: expected one row per joint");
                 }
                 nb::gil_scoped_release release;
                 self.propose(depth.data(), labels.data(), static_cast<std::uint8_t>(id), x0, y0, x1, y1,
                              joints.data(), confidence.data());
             },
             "depth_m"_a, "labels"_a, "id"_a, "x0"_a, "y0"_a, "x1"_a, "y1"_a, "joints"_a, "confidence"_a);
}
