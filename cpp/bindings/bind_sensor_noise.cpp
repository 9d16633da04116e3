// nanobind glue for the depth sensor models; the Python wrapper is mutualmocap/synth/sensor_noise.py.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cstdint>
#include <sstream>
#include <stdexcept>

#include "mutualmocap/sensor_noise.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using mutualmocap::Intrinsics;

namespace {

using Depth = nb::ndarray<const float, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using DepthOut = nb::ndarray<float, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using AnglesOut = nb::ndarray<double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using FlagsOut = nb::ndarray<std::uint8_t, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

Intrinsics camera_of(nb::tuple t) {
    Intrinsics k;
    k.fx = nb::cast<double>(t[0]);
    k.fy = nb::cast<double>(t[1]);
    k.cx = nb::cast<double>(t[2]);
    k.cy = nb::cast<double>(t[3]);
    k.width = nb::cast<int>(t[4]);
    k.height = nb::cast<int>(t[5]);
    k.validate("intrinsics");
    return k;
}

template <typename Array>
void check(const char* name, const Array& a, const Intrinsics& k) {
    if (a.shape(0) != static_cast<std::size_t>(k.height) || a.shape(1) != static_cast<std::size_t>(k.width)) {
        std::ostringstream msg;
        msg << name << ": expected shape (" << k.height << ", " << k.width << "), got (" << a.shape(0)
            << ", " << a.shape(1) << ")";
        throw std::invalid_argument(msg.str());
    }
}

}  // namespace

void bind_sensor_noise(nb::module_& m) {
    m.def("surface_angles",
          [](Depth depth, nb::tuple camera, AnglesOut theta, FlagsOut jump) {
              const Intrinsics k = camera_of(camera);
              check("depth", depth, k);
              check("theta", theta, k);
              check("jump", jump, k);
              nb::gil_scoped_release release;
              mutualmocap::surface_angles(depth.data(), k, theta.data(), jump.data());
          },
          "depth"_a, "camera"_a, "theta"_a, "jump"_a);
    m.def("structured_light",
          [](Depth depth, nb::tuple camera, nb::tuple p, std::uint64_t seed, DepthOut out) {
              const Intrinsics k = camera_of(camera);
              check("depth", depth, k);
              check("out", out, k);
              mutualmocap::StructuredLightParams params;
              params.min_range_m = nb::cast<double>(p[0]);
              params.max_range_m = nb::cast<double>(p[1]);
              params.projector_offset_m = nb::cast<double>(p[2]);
              params.reference_focal_px = nb::cast<double>(p[3]);
              params.disparity_step_px = nb::cast<double>(p[4]);
              params.grazing_start_deg = nb::cast<double>(p[5]);
              params.grazing_end_deg = nb::cast<double>(p[6]);
              params.edge_dropout = nb::cast<double>(p[7]);
              nb::gil_scoped_release release;
              mutualmocap::apply_structured_light(depth.data(), k, params, seed, out.data());
          },
          "depth"_a, "camera"_a, "params"_a, "seed"_a, "out"_a);
    m.def("time_of_flight",
          [](Depth depth, nb::tuple camera, nb::tuple p, std::uint64_t seed, DepthOut out) {
              const Intrinsics k = camera_of(camera);
              check("depth", depth, k);
              check("out", out, k);
              mutualmocap::TimeOfFlightParams params;
              params.min_range_m = nb::cast<double>(p[0]);
              params.max_range_m = nb::cast<double>(p[1]);
              params.noise_m = nb::cast<double>(p[2]);
              params.noise_per_m = nb::cast<double>(p[3]);
              params.flying_pixels = nb::cast<double>(p[4]);
              params.grazing_start_deg = nb::cast<double>(p[5]);
              params.grazing_end_deg = nb::cast<double>(p[6]);
              nb::gil_scoped_release release;
              mutualmocap::apply_time_of_flight(depth.data(), k, params, seed, out.data());
          },
          "depth"_a, "camera"_a, "params"_a, "seed"_a, "out"_a);
}
