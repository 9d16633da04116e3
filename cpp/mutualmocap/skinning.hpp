// Linear blend skinning: posed vertices from rest vertices, per-vertex bone weights and one
// 3x4 matrix per bone. For the synthetic world's bodies (mutualmocap/synth/makehuman.py).
#pragma once

#include <cstdint>

namespace mutualmocap {

// out[v] = sum_k weights[v][k] * (M[bones[v][k]] * [rest[v]; 1]) for k < influences.
// rest, out: vertex_count x 3; bones, weights: vertex_count x influences (unused slots have
// weight 0); matrices: bone_count x 12, row-major 3x4 [R | t]. Throws std::invalid_argument for
// a bone index outside [0, bone_count) or negative counts, having written nothing.
void blend_skin(const float* rest, int vertex_count, const std::int32_t* bones,
                const float* weights, int influences, const float* matrices, int bone_count,
                float* out);

}  // namespace mutualmocap
