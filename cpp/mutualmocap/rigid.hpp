// Rigid 4x4 transforms named a_from_b: p_a = a_from_b * p_b (row-major, float64).
#pragma once

#include <array>
#include <string>

namespace mutualmocap {

using Matrix4 = std::array<double, 16>;  // row-major

// Tolerance on |R^T R - I| (max entry) and on the last row for a matrix to count as rigid.
inline constexpr double kRigidTolerance = 1e-6;

Matrix4 identity4();

// Throws std::invalid_argument naming `name` unless the matrix is finite, its rotation block is
// orthonormal with determinant +1 within kRigidTolerance, and its last row is 0 0 0 1.
void validate_rigid(const Matrix4& a_from_b, const std::string& name);

// b_from_a from a_from_b, using R^T (exact for a rigid matrix).
Matrix4 invert_rigid(const Matrix4& a_from_b);

// a_from_c = a_from_b * b_from_c.
Matrix4 compose(const Matrix4& a_from_b, const Matrix4& b_from_c);

}  // namespace mutualmocap
