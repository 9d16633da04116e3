#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>

#include "mutualmocap/rigid.hpp"
#include "test_helpers.hpp"

using mutualmocap::compose;
using mutualmocap::identity4;
using mutualmocap::invert_rigid;
using mutualmocap::Matrix4;
using mutualmocap::validate_rigid;

namespace {

// Expects validate_rigid to throw std::invalid_argument whose message names `name`.
void expect_rejected(const Matrix4& m, const std::string& name) {
    try {
        validate_rigid(m, name);
        FAIL() << "validate_rigid accepted a bad matrix";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
}

}  // namespace

TEST(Rigid, AcceptsIdentityAndRandomRigid) {
    EXPECT_NO_THROW(validate_rigid(identity4(), "pose"));
    std::mt19937 rng(7);
    for (int i = 0; i < 200; ++i) {
        EXPECT_NO_THROW(validate_rigid(mmtest::random_rigid(rng, 100.0), "pose"));
    }
}

TEST(Rigid, RejectsNaNAndInf) {
    for (int i = 0; i < 16; ++i) {
        Matrix4 m = identity4();
        m[i] = std::numeric_limits<double>::quiet_NaN();
        expect_rejected(m, "world_from_nan");
        m[i] = std::numeric_limits<double>::infinity();
        expect_rejected(m, "world_from_inf");
        m[i] = -std::numeric_limits<double>::infinity();
        expect_rejected(m, "world_from_minus_inf");
    }
}

TEST(Rigid, RejectsNonOrthonormal) {
    Matrix4 scaled = identity4();
    scaled[0] = 1.01;
    expect_rejected(scaled, "scaled_pose");
    Matrix4 sheared = identity4();
    sheared[1] = 0.05;
    expect_rejected(sheared, "sheared_pose");
    Matrix4 zero = identity4();
    zero[0] = zero[5] = zero[10] = 0.0;
    expect_rejected(zero, "zero_pose");
    // A small, within-tolerance perturbation is fine.
    Matrix4 nearly = identity4();
    nearly[0] = 1.0 + 1e-8;
    EXPECT_NO_THROW(validate_rigid(nearly, "nearly"));
}

TEST(Rigid, RejectsReflection) {
    Matrix4 mirror = identity4();
    mirror[10] = -1.0;
    expect_rejected(mirror, "mirror_pose");
    Matrix4 swap = identity4();  // swapping two axes: orthonormal, det -1
    swap[0] = 0.0;
    swap[1] = 1.0;
    swap[4] = 1.0;
    swap[5] = 0.0;
    expect_rejected(swap, "swapped_axes");
    expect_rejected(compose(mmtest::rot_x(0.3), mirror), "rotated_mirror");
}

TEST(Rigid, RejectsBadLastRow) {
    for (int i = 12; i < 16; ++i) {
        Matrix4 m = identity4();
        m[i] += 0.1;
        expect_rejected(m, "last_row_pose");
    }
    Matrix4 projective = identity4();
    projective[14] = 1.0;
    projective[15] = 0.0;
    expect_rejected(projective, "projective");
}

TEST(Rigid, InvertComposeRoundTrip) {
    std::mt19937 rng(11);
    for (int i = 0; i < 500; ++i) {
        const Matrix4 m = mmtest::random_rigid(rng, 100.0);
        const Matrix4 inv = invert_rigid(m);
        EXPECT_NO_THROW(validate_rigid(inv, "inverse"));
        const Matrix4 left = compose(m, inv);
        const Matrix4 right = compose(inv, m);
        const Matrix4 id = identity4();
        for (int k = 0; k < 16; ++k) {
            EXPECT_NEAR(left[k], id[k], 1e-12) << "entry " << k;
            EXPECT_NEAR(right[k], id[k], 1e-12) << "entry " << k;
        }
        const Matrix4 back = invert_rigid(inv);
        for (int k = 0; k < 16; ++k) EXPECT_NEAR(back[k], m[k], 1e-12) << "entry " << k;
    }
}

TEST(Rigid, ComposeAppliesRightThenLeft) {
    // a_from_c * p_c == a_from_b * (b_from_c * p_c).
    const Matrix4 a_from_b = mmtest::translation(1.0, 2.0, 3.0);
    const Matrix4 b_from_c = mmtest::rot_z(mmtest::kPi / 2);
    const Matrix4 a_from_c = compose(a_from_b, b_from_c);
    // p_c = (1, 0, 0): rotated to (0, 1, 0), then translated to (1, 3, 3).
    EXPECT_NEAR(a_from_c[0] * 1 + a_from_c[3], 1.0, 1e-12);
    EXPECT_NEAR(a_from_c[4] * 1 + a_from_c[7], 3.0, 1e-12);
    EXPECT_NEAR(a_from_c[8] * 1 + a_from_c[11], 3.0, 1e-12);
    const Matrix4 id = compose(identity4(), identity4());
    for (int k = 0; k < 16; ++k) EXPECT_EQ(id[k], identity4()[k]);
}
