#include <gtest/gtest.h>

#include <limits>
#include <stdexcept>
#include <string>

#include "mutualmocap/intrinsics.hpp"
#include "test_helpers.hpp"

using mutualmocap::Intrinsics;

namespace {

Intrinsics good() { return mmtest::intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480); }

void expect_rejected(const Intrinsics& k, const std::string& name) {
    try {
        k.validate(name);
        FAIL() << "validate accepted fx=" << k.fx << " fy=" << k.fy << " cx=" << k.cx
               << " cy=" << k.cy << " size=" << k.width << "x" << k.height;
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
}

}  // namespace

TEST(Intrinsics, AcceptsTypicalAndEdgeValues) {
    EXPECT_NO_THROW(good().validate("intrinsics"));
    EXPECT_NO_THROW(mmtest::intrinsics(1.0, 1.0, 0.0, 0.0, 1, 1).validate("tiny"));
    EXPECT_NO_THROW(mmtest::intrinsics(Intrinsics::kMaxFocalPx, Intrinsics::kMaxFocalPx, 0, 0,
                                       Intrinsics::kMaxSide, Intrinsics::kMaxSide)
                        .validate("max"));
    // Principal point exactly one image size outside is still accepted.
    EXPECT_NO_THROW(mmtest::intrinsics(500, 500, -640, -480, 640, 480).validate("pp_low"));
    EXPECT_NO_THROW(mmtest::intrinsics(500, 500, 1280, 960, 640, 480).validate("pp_high"));
}

TEST(Intrinsics, RejectsBadFocalLengths) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    const double inf = std::numeric_limits<double>::infinity();
    for (double bad : {0.0, -0.0, -1.0, -525.0, nan, inf, -inf, Intrinsics::kMaxFocalPx * 1.01,
                       1e300}) {
        Intrinsics kx = good();
        kx.fx = bad;
        expect_rejected(kx, "camera_fx");
        Intrinsics ky = good();
        ky.fy = bad;
        expect_rejected(ky, "camera_fy");
    }
}

TEST(Intrinsics, RejectsAbsurdSizes) {
    for (int bad : {0, -1, -640, Intrinsics::kMaxSide + 1, 1 << 30}) {
        Intrinsics kw = good();
        kw.width = bad;
        expect_rejected(kw, "width_check");
        Intrinsics kh = good();
        kh.height = bad;
        expect_rejected(kh, "height_check");
    }
}

TEST(Intrinsics, RejectsPrincipalPointFarOutside) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    for (double bad : {-641.0, -1e6, 1281.0, 1e6, nan}) {
        Intrinsics k = good();
        k.cx = bad;
        expect_rejected(k, "pp_cx");
    }
    for (double bad : {-481.0, -1e6, 961.0, 1e6, nan}) {
        Intrinsics k = good();
        k.cy = bad;
        expect_rejected(k, "pp_cy");
    }
}
