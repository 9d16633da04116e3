// e^-r for r >= 0, fast and branch-free (the body tracker's mean shift).
#pragma once

#include <cstdint>
#include <cstring>

#include "mutualmocap/cpu_dispatch.hpp"

namespace mutualmocap {

// e^-r for r >= 0 (clamped to [0, 80], NaN to 0), within 1.5e-6 relative for r <= 16 and 4e-6
// up to 80, from the rounding of x = -r log2(e) in floats: e^-r = 2^x, split into an integer
// n (the exponent bits) and f = x - n in [-0.5, 0.5], whose 2^f is the Taylor series of
// e^(f ln 2) to f^6 (the next term is under 1.2e-7). Branch-free, so that the mean shift's loop
// over votes vectorises; std::exp there was most of the mean shift's time.
MUTUALMOCAP_ALWAYS_INLINE float exp_negative(float r) {
    const float clamped = r > 0.0f ? (r < 80.0f ? r : 80.0f) : 0.0f;
    const float x = -clamped * 1.44269504f;
    constexpr float kRound = 12582912.0f;  // 1.5 * 2^23: x + kRound rounds x to an integer n ...
    const float shifted = x + kRound;
    const float f = x - (shifted - kRound);
    std::int32_t bits;
    std::memcpy(&bits, &shifted, sizeof bits);
    const std::int32_t n = bits - 0x4B400000;  // ... held in its mantissa's low bits
    const std::int32_t scale_bits = (n + 127) << 23;  // 2^n, n in [-116, 0]
    float scale;
    std::memcpy(&scale, &scale_bits, sizeof scale);
    const float p = 1.0f + f * (0.693147181f + f * (0.240226507f + f * (0.0555041087f + f * (0.00961812911f +
                    f * (0.00133335581f + f * 0.000154035304f)))));
    return p * scale;
}

}  // namespace mutualmocap
