// The private extension mutualmocap._core: nanobind glue only, one file per core module.
#include <nanobind/nanobind.h>

namespace nb = nanobind;

void bind_depth_corrector(nb::module_& m);
void bind_mesh_renderer(nb::module_& m);
void bind_sensor_noise(nb::module_& m);
void bind_skinning(nb::module_& m);
void bind_body_forest(nb::module_& m);
void bind_body_tracking(nb::module_& m);

NB_MODULE(_core, m) {
    m.doc() = "mutualmocap's C++ core (private: import the public names from mutualmocap)";
    bind_depth_corrector(m);
    bind_mesh_renderer(m);
    bind_sensor_noise(m);
    bind_skinning(m);
    bind_body_forest(m);
    bind_body_tracking(m);
}
