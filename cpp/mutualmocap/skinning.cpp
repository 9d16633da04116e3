#include "mutualmocap/skinning.hpp"

#include <sstream>
#include <stdexcept>

namespace mutualmocap {

void blend_skin(const float* rest, int vertex_count, const std::int32_t* bones,
                const float* weights, int influences, const float* matrices, int bone_count,
                float* out) {
    if (vertex_count < 0 || influences < 0 || bone_count < 0) {
        throw std::invalid_argument("blend_skin: expected non-negative counts");
    }
    const long long slots = static_cast<long long>(vertex_count) * influences;
    for (long long i = 0; i < slots; ++i) {
        if (bones[i] < 0 || bones[i] >= bone_count) {
            std::ostringstream msg;
            msg << "bones: expected bone indices in [0, " << bone_count << "), got " << bones[i]
                << " for vertex " << i / influences;
            throw std::invalid_argument(msg.str());
        }
    }
    for (int v = 0; v < vertex_count; ++v) {
        float m[12] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
        for (int k = 0; k < influences; ++k) {
            const float w = weights[static_cast<long long>(v) * influences + k];
            if (w == 0.0f) continue;
            const float* bone = matrices + 12 * bones[static_cast<long long>(v) * influences + k];
            for (int i = 0; i < 12; ++i) m[i] += w * bone[i];
        }
        const float x = rest[3 * v], y = rest[3 * v + 1], z = rest[3 * v + 2];
        out[3 * v] = m[0] * x + m[1] * y + m[2] * z + m[3];
        out[3 * v + 1] = m[4] * x + m[5] * y + m[6] * z + m[7];
        out[3 * v + 2] = m[8] * x + m[9] * y + m[10] * z + m[11];
    }
}

}  // namespace mutualmocap
