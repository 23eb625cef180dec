// G0/G1, G4, G90/G91, G92, M17/M18/M84, M114, M119, M400.
// Host-command code, not time-critical: loop optimisations cost flash here (docs/firmware-protocol.md).
#pragma GCC optimize("no-tree-loop-optimize")
#include "hal.h"
#include "machine.h"
#include "print.h"

namespace machine_detail {

namespace {

// "echo:Refused: Out of travel: X 90 not in [-80, 80]"
void out_of_travel(uint8_t axis, int64_t target) {
    const AxisSettings& a = g.settings.axis[axis];
    print_refusal(FS("Out of travel: "));
    print_char(kAxisLetters[axis]);
    print_char(' ');
    print_micro(target);
    print(FS(" not in ["));
    print_micro(a.soft_min_udeg);
    print(FS(", "));
    print_micro(a.soft_max_udeg);
    print(FS("]\n"));
}

void bad_value(char letter, const GcodeWord& w) {
    print_refusal(FS("Bad value for "));
    print_char(letter);
    print(FS(": \""));
    print_text(w.text, w.text_len);
    print(FS("\"\n"));
}

void move(const GcodeCommand& c) {
    if (c.has_value('F')) {
        if (c.micro('F') <= 0) return bad_value('F', c['F']);
        g.feed_udeg_min = c.micro('F');
    }
    int64_t target[kAxes];
    int32_t steps[kAxes];
    for (uint8_t i = 0; i < kAxes; ++i) {
        const char letter = kAxisLetters[i];
        target[i] = g.position_udeg[i];
        steps[i] = g.planned_steps[i];
        if (!c.has_value(letter)) continue;
        if (g.motors_off >> i & 1) {
            // Without holding torque the arm may have moved: its count means nothing.
            print_refusal(FS("Motor off: home "));
            print_char(letter);
            print(FS(" first\n"));
            return;
        }
        target[i] = g.relative ? target[i] + c.micro(letter) : c.micro(letter);
        const AxisSettings& a = g.settings.axis[i];
        if (g.settings.soft_limits && (target[i] < a.soft_min_udeg || target[i] > a.soft_max_udeg))
            return out_of_travel(i, target[i]);
        if (!udeg_to_steps(target[i], a.ratio, &steps[i])) return bad_value(letter, c[letter]);
    }
    int32_t delta[kAxes];
    for (uint8_t i = 0; i < kAxes; ++i) delta[i] = steps[i] - g.planned_steps[i];
    if (!queue_move(delta, deg(g.feed_udeg_min) / 60.0f, false)) return;
    for (uint8_t i = 0; i < kAxes; ++i) g.position_udeg[i] = target[i];
}

void set_position(const GcodeCommand& c) {
    if (!wait_motion()) return;
    bool any = false;
    for (uint8_t i = 0; i < kAxes; ++i) any |= c.has_value(kAxisLetters[i]);
    int32_t counts[kAxes];
    hal::stepper_counts(counts);
    for (uint8_t i = 0; i < kAxes; ++i) {
        const char letter = kAxisLetters[i];
        if (any && !c.has_value(letter)) continue;
        const int64_t v = any ? c.micro(letter) : 0;
        int32_t s;
        if (!udeg_to_steps(v, g.settings.axis[i].ratio, &s)) return bad_value(letter, c[letter]);
        g.position_udeg[i] = v;
        g.planned_steps[i] = counts[i] = s;
    }
    hal::stepper_set_counts(counts);
}

uint8_t axis_mask(const GcodeCommand& c) {
    uint8_t mask = 0;
    for (uint8_t i = 0; i < kAxes; ++i)
        if (c.has(kAxisLetters[i])) mask |= 1 << i;
    return mask ? mask : 0x0F;
}

void report_position() {
    int32_t counts[kAxes];
    hal::stepper_counts(counts);
    for (uint8_t i = 0; i < kAxes; ++i) {
        print_char(kAxisLetters[i]);
        print_char(':');
        print_fixed(steps_to_deg_e4(g.planned_steps[i], g.settings.axis[i].ratio), 4);
        print_char(' ');
    }
    print(FS("Count"));
    for (uint8_t i = 0; i < kAxes; ++i) {
        print_char(' ');
        print_char(kAxisLetters[i]);
        print_char(':');
        print_int(counts[i]);
    }
    println();
    report_motors_off();
}

void report_endstops() {
    static const char kNames[] = "xya";
    const uint8_t triggered = hal::endstops_triggered();
    print(FS("Reporting endstop status\n"));
    for (uint8_t k = 0; k < 3; ++k) {
        const uint8_t axis = k == 2 ? 3 : k;
        for (uint8_t end = 0; end < 2; ++end) {
            print_char(kNames[k]);
            print(end ? FS("_max: ") : FS("_min: "));
            print((triggered >> (2 * axis + end)) & 1 ? FS("TRIGGERED\n") : FS("open\n"));
        }
    }
    report_motors_off();
}

}  // namespace

bool run_motion(const GcodeCommand& c) {
    if (c.letter == 'G') {
        switch (c.code) {
        case 0: case 1: move(c); return true;
        case 4: {
            const int64_t ms = c.has_value('P') ? c.integer('P') : c.micro('S') / 1000;
            if (ms > 0) dwell_ms(static_cast<uint32_t>(ms));
            return true;
        }
        case 28: run_homing(c); return true;
        case 90: g.relative = false; return true;
        case 91: g.relative = true; return true;
        case 92: set_position(c); return true;
        default: return false;
        }
    }
    switch (c.code) {
    case 17: hal::steppers_enable(axis_mask(c), true); return true;
    case 18: case 84: {
        if (!wait_motion()) return true;
        const uint8_t mask = axis_mask(c);
        hal::steppers_enable(mask, false);
        g.homed &= static_cast<uint8_t>(~mask);
        g.motors_off |= mask;
        return true;
    }
    case 114: report_position(); return true;
    case 119: report_endstops(); return true;
    case 400: wait_motion(); return true;
    default: return false;
    }
}

}  // namespace machine_detail
