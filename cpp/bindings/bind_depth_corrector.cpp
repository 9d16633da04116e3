// nanobind glue for mutualmocap::DepthCorrector. Arrays are typed here (dtype, ndim, C order);
// the Python wrapper in mutualmocap/correction.py turns user input into these types and gives the
// friendly errors; the core validates values again.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>

#include <cstdint>
#include <optional>
#include <sstream>
#include <stdexcept>

#include "mutualmocap/depth_corrector.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using mutualmocap::DepthCorrector;
using mutualmocap::Intrinsics;

namespace {

using DepthF32 = nb::ndarray<const float, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using DepthU16 = nb::ndarray<const std::uint16_t, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Colour = nb::ndarray<const std::uint8_t, nb::shape<-1, -1, 3>, nb::c_contig, nb::device::cpu>;
using Pose = nb::ndarray<const double, nb::shape<4, 4>, nb::c_contig, nb::device::cpu>;
using DepthOut = nb::ndarray<float, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using ColourOut = nb::ndarray<std::uint8_t, nb::shape<-1, -1, 3>, nb::c_contig, nb::device::cpu>;

Intrinsics make_intrinsics(double fx, double fy, double cx, double cy, int width, int height) {
    Intrinsics k;
    k.fx = fx;
    k.fy = fy;
    k.cx = cx;
    k.cy = cy;
    k.width = width;
    k.height = height;
    return k;
}

void check_out_shape(const char* name, std::size_t rows, std::size_t cols, const Intrinsics& k) {
    if (rows != static_cast<std::size_t>(k.height) || cols != static_cast<std::size_t>(k.width)) {
        std::ostringstream msg;
        msg << name << ": expected shape (" << k.height << ", " << k.width
            << ") of out_intrinsics, got (" << rows << ", " << cols << ")";
        throw std::invalid_argument(msg.str());
    }
}

void run(DepthCorrector& self, const mutualmocap::DepthImage& depth, std::optional<Colour> rgb,
         Pose camera_from_base, DepthOut out, std::optional<ColourOut> rgb_out) {
    check_out_shape("out", out.shape(0), out.shape(1), self.base_intrinsics());
    mutualmocap::ColourImage colour;
    std::uint8_t* colour_out = nullptr;
    if (rgb.has_value() != rgb_out.has_value()) {
        throw std::invalid_argument("rgb: expected rgb and rgb_out together, or neither");
    }
    if (rgb) {
        colour.data = rgb->data();
        colour.height = static_cast<int>(rgb->shape(0));
        colour.width = static_cast<int>(rgb->shape(1));
        check_out_shape("rgb_out", rgb_out->shape(0), rgb_out->shape(1), self.base_intrinsics());
        colour_out = rgb_out->data();
    }
    mutualmocap::Matrix4 pose;
    for (int i = 0; i < 16; ++i) pose[i] = camera_from_base.data()[i];
    nb::gil_scoped_release release;
    self.correct(depth, colour, pose, out.data(), colour_out);
}

int checked_side(std::size_t side) {
    return side > static_cast<std::size_t>(Intrinsics::kMaxSide) ? -1 : static_cast<int>(side);
}

}  // namespace

void bind_depth_corrector(nb::module_& m) {
    nb::class_<DepthCorrector>(m, "DepthCorrector")
        .def("__init__",
             [](DepthCorrector* self, nb::tuple camera, nb::tuple base, const std::string& fill,
                double threshold_m, int threads) {
                 auto k = [](nb::tuple t) {
                     return make_intrinsics(nb::cast<double>(t[0]), nb::cast<double>(t[1]),
                                            nb::cast<double>(t[2]), nb::cast<double>(t[3]),
                                            nb::cast<int>(t[4]), nb::cast<int>(t[5]));
                 };
                 new (self) DepthCorrector(k(camera), k(base), mutualmocap::parse_fill_mode(fill),
                                           threshold_m, threads);
             },
             "camera"_a, "base"_a, "fill"_a, "threshold_m"_a, "threads"_a,
             "camera and base are (fx, fy, cx, cy, width, height) tuples.")
        .def_prop_ro("threads", &DepthCorrector::threads)
        .def_prop_ro("used_rotation_path", &DepthCorrector::used_rotation_path)
        .def("set_rotation_path", &DepthCorrector::set_rotation_path, "enabled"_a,
             "False: the general path for pure rotations too (tests, benchmarks).")
        .def("set_avx2_kernels", &DepthCorrector::set_avx2_kernels, "enabled"_a,
             "False: the compiler's loops on AVX2 CPUs too (tests).")
        .def_static("avx2_kernels_available", &DepthCorrector::avx2_kernels_available)
        .def("correct_f32",
             [](DepthCorrector& self, DepthF32 depth, std::optional<Colour> rgb, Pose pose,
                DepthOut out, std::optional<ColourOut> rgb_out) {
                 mutualmocap::DepthImage image;
                 image.metres = depth.data();
                 image.height = checked_side(depth.shape(0));
                 image.width = checked_side(depth.shape(1));
                 run(self, image, rgb, pose, out, rgb_out);
             },
             "depth"_a, "rgb"_a.none(), "camera_from_base"_a, "out"_a, "rgb_out"_a.none())
        .def("correct_u16",
             [](DepthCorrector& self, DepthU16 depth, double units_to_m, std::optional<Colour> rgb,
                Pose pose, DepthOut out, std::optional<ColourOut> rgb_out) {
                 mutualmocap::DepthImage image;
                 image.units = depth.data();
                 image.units_to_m = units_to_m;
                 image.height = checked_side(depth.shape(0));
                 image.width = checked_side(depth.shape(1));
                 run(self, image, rgb, pose, out, rgb_out);
             },
             "depth"_a, "units_to_m"_a, "rgb"_a.none(), "camera_from_base"_a, "out"_a,
             "rgb_out"_a.none());
}
