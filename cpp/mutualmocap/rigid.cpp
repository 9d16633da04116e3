#include "mutualmocap/rigid.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace mutualmocap {

Matrix4 identity4() {
    return {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
}

void validate_rigid(const Matrix4& m, const std::string& name) {
    for (int i = 0; i < 16; ++i) {
        if (!std::isfinite(m[i])) {
            std::ostringstream msg;
            msg << name << ": expected a finite rigid 4x4 matrix, got " << m[i] << " at row "
                << i / 4 << ", column " << i % 4;
            throw std::invalid_argument(msg.str());
        }
    }
    const double last_row_error = std::fabs(m[12]) + std::fabs(m[13]) + std::fabs(m[14]) +
                                  std::fabs(m[15] - 1.0);
    if (last_row_error > kRigidTolerance) {
        std::ostringstream msg;
        msg << name << ": expected the last row to be 0 0 0 1, got " << m[12] << " " << m[13]
            << " " << m[14] << " " << m[15];
        throw std::invalid_argument(msg.str());
    }
    double worst = 0.0;
    for (int a = 0; a < 3; ++a) {
        for (int b = 0; b < 3; ++b) {
            double dot = 0.0;
            for (int k = 0; k < 3; ++k) dot += m[4 * k + a] * m[4 * k + b];
            worst = std::fmax(worst, std::fabs(dot - (a == b ? 1.0 : 0.0)));
        }
    }
    const double det = m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8]) +
                       m[2] * (m[4] * m[9] - m[5] * m[8]);
    if (worst > kRigidTolerance || det < 0.0) {
        std::ostringstream msg;
        msg << name << ": expected a rotation (orthonormal within " << kRigidTolerance
            << ", determinant +1), got |R^T R - I| = " << worst << " and det = " << det;
        throw std::invalid_argument(msg.str());
    }
}

Matrix4 invert_rigid(const Matrix4& m) {
    Matrix4 r = identity4();
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) r[4 * i + j] = m[4 * j + i];
    }
    for (int i = 0; i < 3; ++i) {
        r[4 * i + 3] = -(r[4 * i] * m[3] + r[4 * i + 1] * m[7] + r[4 * i + 2] * m[11]);
    }
    return r;
}

Matrix4 compose(const Matrix4& a, const Matrix4& b) {
    Matrix4 r{};
    for (int i = 0; i < 4; ++i) {
        for (int j = 0; j < 4; ++j) {
            double s = 0.0;
            for (int k = 0; k < 4; ++k) s += a[4 * i + k] * b[4 * k + j];
            r[4 * i + j] = s;
        }
    }
    return r;
}

}  // namespace mutualmocap
