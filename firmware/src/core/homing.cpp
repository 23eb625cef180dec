// G28: home X, Y and A against their switches; Z (the turntable) has none.
//
// Per axis: a fast approach towards the home switch for at most 1.5 x the axis's soft
// travel span, a 2 degree back-off, a slow re-bump at a quarter of the approach speed
// (which is half the axis's M203 speed), then the axis takes its M731 coordinate.
// Host-command code, not time-critical: loop optimisations cost flash here (docs/firmware-protocol.md).
#pragma GCC optimize("no-tree-loop-optimize")
#include "hal.h"
#include "machine.h"
#include "print.h"
#include "rig_defaults.h"

namespace machine_detail {

namespace {

enum class HomeResult : uint8_t { kHomed, kNotFound, kStuck, kAborted };

// Moves `axis` by udeg (signed) at speed; true if it ended on the switch (homing move).
bool home_move(uint8_t axis, int64_t udeg, float speed, bool homing, bool* aborted) {
    int32_t steps = 0;
    udeg_to_steps(udeg, g.settings.axis[axis].ratio, &steps);
    int32_t delta[kAxes] = {0, 0, 0, 0};
    delta[axis] = steps;
    hal::stepper_set_homing(homing);
    const bool ok = queue_move(delta, speed, homing) && wait_motion();
    const bool hit = hal::stepper_homing_hit();
    hal::stepper_set_homing(false);
    sync_to_steppers();
    *aborted = !ok;
    return hit;
}

HomeResult home_axis(uint8_t axis) {
    const AxisSettings& a = g.settings.axis[axis];
    const int8_t dir = rig_defaults::kHomeDir[axis];
    const float fast = deg(a.max_speed_udeg_s) / kHomingApproachSpeedDivisor;
    const int64_t span = static_cast<int64_t>(a.soft_max_udeg) - a.soft_min_udeg;
    bool aborted = false;
    const bool found = home_move(axis, dir * (span + span / 2), fast, true, &aborted);
    if (aborted) return HomeResult::kAborted;
    if (!found) return HomeResult::kNotFound;
    home_move(axis, -dir * kHomingBackOffUdeg, fast, false, &aborted);
    if (aborted) return HomeResult::kAborted;
    const uint8_t bit = static_cast<uint8_t>(1 << (2 * axis + (dir > 0 ? 1 : 0)));
    if (hal::endstops_triggered() & bit) return HomeResult::kStuck;
    const bool again = home_move(axis, dir * 2 * kHomingBackOffUdeg, fast / kHomingRebumpSpeedDivisor, true, &aborted);
    if (aborted) return HomeResult::kAborted;
    if (!again) return HomeResult::kNotFound;
    int32_t counts[kAxes];
    hal::stepper_counts(counts);
    udeg_to_steps(a.home_udeg, a.ratio, &counts[axis]);
    hal::stepper_set_counts(counts);
    g.planned_steps[axis] = counts[axis];
    g.position_udeg[axis] = a.home_udeg;
    g.homed |= static_cast<uint8_t>(1 << axis);
    g.motors_off &= static_cast<uint8_t>(~(1 << axis));
    return HomeResult::kHomed;
}

void set_zero(uint8_t axis) {
    int32_t counts[kAxes];
    hal::stepper_counts(counts);
    counts[axis] = 0;
    hal::stepper_set_counts(counts);
    g.planned_steps[axis] = 0;
    g.position_udeg[axis] = 0;
    g.homed |= static_cast<uint8_t>(1 << axis);
    g.motors_off &= static_cast<uint8_t>(~(1 << axis));
}

}  // namespace

void run_homing(const GcodeCommand& c) {
    uint8_t mask = 0;
    for (uint8_t i = 0; i < kAxes; ++i)
        if (c.has(kAxisLetters[i])) mask |= 1 << i;
    for (uint8_t i = 0; i < kAxes; ++i) {
        if (!(mask & (1 << i)) || rig_defaults::kHasEndstop[i] || c.has('P')) continue;
        print_refusal(FS(""));
        print_char(kAxisLetters[i]);
        print(FS(" has no endstop; use G28 "));
        print_char(kAxisLetters[i]);
        print(FS(" P to take the present position as zero\n"));
        return;
    }
    if (!mask) {
        for (uint8_t i = 0; i < kAxes; ++i) {
            if (rig_defaults::kHasEndstop[i]) {
                mask |= 1 << i;
            } else {
                print(FS("echo:"));
                print_char(kAxisLetters[i]);
                print(FS(" has no endstop, not homed\n"));
            }
        }
    }
    if (!wait_motion()) return;
    for (uint8_t i = 0; i < kAxes; ++i) {
        if (!(mask & (1 << i))) continue;
        if (!rig_defaults::kHasEndstop[i]) {
            set_zero(i);
            continue;
        }
        const HomeResult r = home_axis(i);
        if (r == HomeResult::kAborted) return;
        if (r == HomeResult::kHomed) continue;
        print(FS("Error:Homing failed: "));
        print_char(kAxisLetters[i]);
        print(r == HomeResult::kStuck ? FS(" endstop still triggered after backing off\n")
                                      : FS(" endstop not found\n"));
        enter_stopped();
        return;
    }
}

}  // namespace machine_detail
