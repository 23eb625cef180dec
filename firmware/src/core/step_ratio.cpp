// Host-command code, not time-critical: loop optimisations cost flash here (docs/firmware-protocol.md).
#pragma GCC optimize("no-tree-loop-optimize")
#include "step_ratio.h"

uint32_t gcd32(uint32_t a, uint32_t b) {
    while (b) {
        const uint32_t t = a % b;
        a = b;
        b = t;
    }
    return a;
}

static StepRatio reduced(uint64_t num, uint64_t den) {
    uint64_t a = num, b = den;
    while (b) {
        const uint64_t t = a % b;
        a = b;
        b = t;
    }
    return StepRatio{static_cast<uint32_t>(num / a), static_cast<uint32_t>(den / a)};
}

StepRatio gear_ratio(uint16_t full_steps_per_rev, uint16_t microsteps, uint16_t driven_teeth,
                     uint16_t pinion_teeth) {
    // Callers keep full steps <= 10000, microsteps <= 256, teeth <= 1000: both terms
    // fit in 32 bits once reduced by the gcd (numerator < 2.6e9, denominator < 3.6e5).
    const uint64_t num = static_cast<uint64_t>(full_steps_per_rev) * microsteps * driven_teeth;
    const uint64_t den = 360ull * pinion_teeth;
    return reduced(num, den);
}

bool ratio_from_micro(int64_t micro, StepRatio* out) {
    if (micro <= 0 || micro > 4000000000LL) return false;
    *out = reduced(static_cast<uint64_t>(micro), 1000000u);
    return true;
}

int64_t div_round_half_away(int64_t a, int64_t b) {
    const int64_t q = a / b;
    const int64_t r = a % b;
    // |r| * 2 >= b means the fraction is at least one half: move away from zero.
    const int64_t twice = (r < 0 ? -r : r) * 2;
    if (twice >= b) return a < 0 ? q - 1 : q + 1;
    return q;
}

bool udeg_to_steps(int64_t udeg, StepRatio r, int32_t* steps) {
    const int64_t limit = INT64_MAX / static_cast<int64_t>(r.num);
    if (udeg > limit || udeg < -limit) return false;
    const int64_t s = div_round_half_away(udeg * static_cast<int64_t>(r.num),
                                          static_cast<int64_t>(r.den) * 1000000);
    if (s > INT32_MAX || s < INT32_MIN) return false;
    *steps = static_cast<int32_t>(s);
    return true;
}

// |steps| < 2^31 and den < 2^19 keep steps * den * 10^6 below 2^70 ... too big, so
// divide in two stages: exact integer part first, then the remainder.
static int64_t scaled(int32_t steps, StepRatio r, int64_t scale) {
    const int64_t a = static_cast<int64_t>(steps) * r.den;  // < 2^51
    const int64_t whole = a / r.num;
    const int64_t rest = a % r.num;                          // |rest| < num < 2^32
    return whole * scale + div_round_half_away(rest * scale, r.num);
}

int64_t steps_to_udeg(int32_t steps, StepRatio r) { return scaled(steps, r, 1000000); }

int64_t steps_to_deg_e4(int32_t steps, StepRatio r) { return scaled(steps, r, 10000); }

int64_t ratio_micro(StepRatio r) {
    return div_round_half_away(static_cast<int64_t>(r.num) * 1000000, r.den);
}
