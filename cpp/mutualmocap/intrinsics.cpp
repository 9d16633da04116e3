#include "mutualmocap/intrinsics.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace mutualmocap {

void Intrinsics::validate(const std::string& name) const {
    auto fail = [&](const std::string& what) {
        throw std::invalid_argument(name + ": " + what);
    };
    if (width < 1 || width > kMaxSide || height < 1 || height > kMaxSide) {
        std::ostringstream msg;
        msg << "expected width and height in [1, " << kMaxSide << "] pixels, got " << width
            << "x" << height;
        fail(msg.str());
    }
    const double values[] = {fx, fy, cx, cy};
    const char* names[] = {"fx", "fy", "cx", "cy"};
    for (int i = 0; i < 4; ++i) {
        if (!std::isfinite(values[i])) {
            fail(std::string("expected a finite ") + names[i] + ", got " + std::to_string(values[i]));
        }
    }
    if (!(fx > 0.0 && fx <= kMaxFocalPx && fy > 0.0 && fy <= kMaxFocalPx)) {
        std::ostringstream msg;
        msg << "expected focal lengths in (0, " << kMaxFocalPx << "] pixels, got fx=" << fx
            << " fy=" << fy;
        fail(msg.str());
    }
    if (cx < -width || cx > 2.0 * width || cy < -height || cy > 2.0 * height) {
        std::ostringstream msg;
        msg << "expected the principal point within one image size of the " << width << "x"
            << height << " image, got cx=" << cx << " cy=" << cy;
        fail(msg.str());
    }
}

}  // namespace mutualmocap
