// nanobind glue for mutualmocap::blend_skin; the Python side is mutualmocap/synth/makehuman.py.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cstdint>
#include <stdexcept>

#include "mutualmocap/skinning.hpp"

namespace nb = nanobind;
using namespace nb::literals;

void bind_skinning(nb::module_& m) {
    m.def("blend_skin",
          [](nb::ndarray<const float, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu> rest,
             nb::ndarray<const std::int32_t, nb::ndim<2>, nb::c_contig, nb::device::cpu> bones,
             nb::ndarray<const float, nb::ndim<2>, nb::c_contig, nb::device::cpu> weights,
             nb::ndarray<const float, nb::shape<-1, 12>, nb::c_contig, nb::device::cpu> matrices,
             nb::ndarray<float, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu> out) {
              const std::size_t n = rest.shape(0);
              if (bones.shape(0) != n || weights.shape(0) != n || out.shape(0) != n ||
                  bones.shape(1) != weights.shape(1)) {
                  throw std::invalid_argument(
                      "blend_skin: expected rest (V, 3), bones and weights (V, K), out (V, 3)");
              }
              nb::gil_scoped_release release;
              mutualmocap::blend_skin(rest.data(), static_cast<int>(n), bones.data(), weights.data(),
                                      static_cast<int>(bones.shape(1)), matrices.data(),
                                      static_cast<int>(matrices.shape(0)), out.data());
          },
          "rest"_a, "bones"_a, "weights"_a, "matrices"_a, "out"_a);
}
