// nanobind glue for mutualmocap::BodyPartForest (issue 4; the Python API is to come).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <vector>

#include "mutualmocap/body_forest.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using mutualmocap::BodyPartForest;

namespace {

using Depth = nb::ndarray<const float, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Labels = nb::ndarray<const std::uint8_t, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Probabilities = nb::ndarray<float, nb::ndim<3>, nb::c_contig, nb::device::cpu>;

}  // namespace

void bind_body_forest(nb::module_& m) {
    nb::class_<BodyPartForest>(m, "BodyPartForest")
        .def_static(
            "train",
            [](std::vector<Depth> depths, std::vector<Labels> labels, int classes, int pixels_per_image,
               int trees, int max_depth, int candidate_features, int candidate_thresholds, int min_samples,
               float max_offset_px_m, std::uint64_t seed, int threads, bool balance_classes) {
                if (depths.size() != labels.size()) {
                    throw std::invalid_argument("labels: expected one label image per depth image");
                }
                std::vector<mutualmocap::LabelledImage> images;
                for (std::size_t i = 0; i < depths.size(); ++i) {
                    if (depths[i].shape(0) != labels[i].shape(0) || depths[i].shape(1) != labels[i].shape(1)) {
                        throw std::invalid_argument("labels: expected the shape of its depth image, image " +
                                                    std::to_string(i));
                    }
                    images.push_back({depths[i].data(), labels[i].data(), static_cast<int>(depths[i].shape(1)),
                                      static_cast<int>(depths[i].shape(0))});
                }
                mutualmocap::ForestParams params;
                params.trees = trees;
                params.max_depth = max_depth;
                params.candidate_features = candidate_features;
                params.candidate_thresholds = candidate_thresholds;
                params.min_samples = min_samples;
                params.max_offset_px_m = max_offset_px_m;
                params.seed = seed;
                params.threads = threads;
                params.balance_classes = balance_classes;
                nb::gil_scoped_release release;
                return BodyPartForest::train(images, classes, pixels_per_image, params);
            },
            "depths"_a, "labels"_a, "classes"_a, "pixels_per_image"_a, "trees"_a, "max_depth"_a,
            "candidate_features"_a, "candidate_thresholds"_a, "min_samples"_a, "max_offset_px_m"_a, "seed"_a,
            "threads"_a, "balance_classes"_a = false)
        .def_prop_ro("classes", &BodyPartForest::classes)
        .def_prop_ro("tree_count", &BodyPartForest::tree_count)
        .def_prop_ro("node_count", &BodyPartForest::node_count)
        .def("classify",
             [](const BodyPartForest& self, Depth depth, std::optional<Labels> mask, Probabilities out) {
                 const std::size_t h = depth.shape(0), w = depth.shape(1);
                 if (out.shape(0) != h || out.shape(1) != w || out.shape(2) != static_cast<std::size_t>(self.classes())) {
                     throw std::invalid_argument("out: expected (H, W, classes) float32 for the depth image");
                 }
                 if (mask && (mask->shape(0) != h || mask->shape(1) != w)) {
                     throw std::invalid_argument("mask: expected the depth image's shape");
                 }
                 nb::gil_scoped_release release;
                 self.classify(depth.data(), mask ? mask->data() : nullptr, static_cast<int>(w), static_cast<int>(h),
                               out.data());
             },
             "depth"_a, "mask"_a.none(), "out"_a)
        .def("serialize",
             [](const BodyPartForest& self) {
                 const std::vector<std::uint8_t> bytes = self.serialize();
                 return nb::bytes(reinterpret_cast<const char*>(bytes.data()), bytes.size());
             })
        .def_static(
            "deserialize",
            [](nb::bytes data, const std::string& source) {
                return BodyPartForest::deserialize(reinterpret_cast<const std::uint8_t*>(data.c_str()), data.size(),
                                                   source);
            },
            "data"_a, "source"_a);
}
