// nanobind glue for mutualmocap::MeshRenderer; the Python wrapper is mutualmocap/synth/mesh_renderer.py.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>

#include <cstdint>
#include <optional>
#include <sstream>
#include <stdexcept>

#include "mutualmocap/mesh_renderer.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using mutualmocap::Intrinsics;
using mutualmocap::MeshRenderer;

namespace {

using Vertices = nb::ndarray<const float, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using Triangles = nb::ndarray<const std::int32_t, nb::shape<-1, 3>, nb::c_contig, nb::device::cpu>;
using Labels = nb::ndarray<const std::uint8_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Pose = nb::ndarray<const double, nb::shape<4, 4>, nb::c_contig, nb::device::cpu>;
using DepthOut = nb::ndarray<float, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using ByteImageOut = nb::ndarray<std::uint8_t, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

template <typename Array>
void check_image(const char* name, const Array& a, const Intrinsics& k) {
    if (a.shape(0) != static_cast<std::size_t>(k.height) ||
        a.shape(1) != static_cast<std::size_t>(k.width)) {
        std::ostringstream msg;
        msg << name << ": expected shape (" << k.height << ", " << k.width << "), got ("
            << a.shape(0) << ", " << a.shape(1) << ")";
        throw std::invalid_argument(msg.str());
    }
}

}  // namespace

void bind_mesh_renderer(nb::module_& m) {
    nb::class_<MeshRenderer>(m, "MeshRenderer")
        .def("__init__",
             [](MeshRenderer* self, nb::tuple camera) {
                 Intrinsics k;
                 k.fx = nb::cast<double>(camera[0]);
                 k.fy = nb::cast<double>(camera[1]);
                 k.cx = nb::cast<double>(camera[2]);
                 k.cy = nb::cast<double>(camera[3]);
                 k.width = nb::cast<int>(camera[4]);
                 k.height = nb::cast<int>(camera[5]);
                 new (self) MeshRenderer(k);
             },
             "camera"_a, "camera is an (fx, fy, cx, cy, width, height) tuple.")
        .def("clear", &MeshRenderer::clear)
        .def("draw",
             [](MeshRenderer& self, Vertices vertices, Triangles triangles,
                std::optional<Labels> labels, Pose camera_from_mesh, int object_id,
                bool cull_back_faces) {
                 if (object_id < 0 || object_id > 255) {
                     throw std::invalid_argument("object_id: expected an id in [0, 255], got " +
                                                 std::to_string(object_id));
                 }
                 if (labels && labels->shape(0) != vertices.shape(0)) {
                     std::ostringstream msg;
                     msg << "labels: expected one label per vertex (" << vertices.shape(0)
                         << "), got " << labels->shape(0);
                     throw std::invalid_argument(msg.str());
                 }
                 if (vertices.shape(0) > 0x7fffffff || triangles.shape(0) > 0x7fffffff) {
                     throw std::invalid_argument("mesh: expected fewer than 2^31 vertices and triangles");
                 }
                 mutualmocap::MeshView mesh;
                 mesh.vertices = vertices.data();
                 mesh.vertex_count = static_cast<int>(vertices.shape(0));
                 mesh.triangles = triangles.data();
                 mesh.triangle_count = static_cast<int>(triangles.shape(0));
                 mesh.vertex_labels = labels ? labels->data() : nullptr;
                 mesh.cull_back_faces = cull_back_faces;
                 mutualmocap::Matrix4 pose;
                 for (int i = 0; i < 16; ++i) pose[i] = camera_from_mesh.data()[i];
                 nb::gil_scoped_release release;
                 self.draw(mesh, pose, static_cast<std::uint8_t>(object_id));
             },
             "vertices"_a, "triangles"_a, "labels"_a.none(), "camera_from_mesh"_a, "object_id"_a,
             "cull_back_faces"_a = false)
        .def("read",
             [](const MeshRenderer& self, DepthOut depth, ByteImageOut labels, ByteImageOut ids) {
                 check_image("depth", depth, self.intrinsics());
                 check_image("labels", labels, self.intrinsics());
                 check_image("object_ids", ids, self.intrinsics());
                 self.read(depth.data(), labels.data(), ids.data());
             },
             "depth"_a, "labels"_a, "object_ids"_a);
}
