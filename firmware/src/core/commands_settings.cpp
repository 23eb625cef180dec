// M92, M350, M730, M731, M201, M203, M208, M211, M500-M503: the rig's numbers.
// Host-command code, not time-critical: loop optimisations cost flash here (docs/firmware-protocol.md).
#pragma GCC optimize("no-tree-loop-optimize")
#include "hal.h"
#include "machine.h"
#include "print.h"
#include "rig_defaults.h"

namespace machine_detail {

// "echo:Refused: M350 X out of range [1, 256]: 0"
bool in_range(uint16_t code, char letter, const GcodeWord& w, int64_t lo, int64_t hi,
              bool integer) {
    const bool whole = !integer || w.micro % 1000000 == 0;
    const int64_t v = integer ? w.micro / 1000000 : w.micro;
    if (whole && v >= lo && v <= hi) return true;
    print_refusal(FS("M"));
    print_int(code);
    print_char(' ');
    print_char(letter);
    print(FS(" out of range ["));
    if (integer) {
        print_int(lo);
        print(FS(", "));
        print_int(hi);
    } else {
        print_micro(lo);
        print(FS(", "));
        print_micro(hi);
    }
    print(FS("]: "));
    print_text(w.text, w.text_len);
    println();
    return false;
}

namespace {

void echo_code(uint16_t code) {
    print(FS("echo:M"));
    print_int(code);
}

// Reports "echo:M<code> X<v> Y<v> Z<v> A<v>" of a per-axis micro-unit field.
void report_axes(uint16_t code, int32_t AxisSettings::*field, bool skip_no_endstop = false) {
    echo_code(code);
    for (uint8_t i = 0; i < kAxes; ++i) {
        if (skip_no_endstop && i == 2) continue;
        print_char(' ');
        print_char(kAxisLetters[i]);
        print_micro(g.settings.axis[i].*field);
    }
    println();
}

// Sets a per-axis micro-unit field from the axis words, each in [lo, hi].
void set_axes(const GcodeCommand& c, uint16_t code, int32_t AxisSettings::*field, int64_t lo,
              int64_t hi) {
    for (uint8_t i = 0; i < kAxes; ++i) {
        const char l = kAxisLetters[i];
        if (c.has_value(l) && !in_range(code, l, c[l], lo, hi, false)) return;
    }
    for (uint8_t i = 0; i < kAxes; ++i)
        if (c.has_value(kAxisLetters[i]))
            g.settings.axis[i].*field = static_cast<int32_t>(c.micro(kAxisLetters[i]));
}

bool any_axis(const GcodeCommand& c) {
    for (uint8_t i = 0; i < kAxes; ++i)
        if (c.has_value(kAxisLetters[i])) return true;
    return false;
}

void report_m92(uint8_t mask = 0x0F) {
    echo_code(92);
    for (uint8_t i = 0; i < kAxes; ++i) {
        if (!(mask & (1 << i))) continue;
        print_char(' ');
        print_char(kAxisLetters[i]);
        print_fixed(ratio_micro(g.settings.axis[i].ratio), 6);
    }
    println();
}

void report_m350() {
    echo_code(350);
    for (uint8_t i = 0; i < kAxes; ++i) {
        print_char(' ');
        print_char(kAxisLetters[i]);
        print_int(g.settings.axis[i].microsteps);
    }
    println();
}

void report_m730(uint8_t i) {
    const AxisSettings& a = g.settings.axis[i];
    echo_code(730);
    print_char(' ');
    print_char(kAxisLetters[i]);
    print(FS(" S"));
    print_int(a.full_steps_per_rev);
    print(FS(" T"));
    print_int(a.driven_teeth);
    print(FS(" P"));
    print_int(a.pinion_teeth);
    println();
}

void report_m208() {
    echo_code(208);
    print(FS(" S1"));
    for (uint8_t i = 0; i < kAxes; ++i) {
        print_char(' ');
        print_char(kAxisLetters[i]);
        print_micro(g.settings.axis[i].soft_min_udeg);
    }
    println();
    report_axes(208, &AxisSettings::soft_max_udeg);
}

void report_m211() {
    print(FS("echo:Soft endstops: "));
    print(g.settings.soft_limits ? FS("On") : FS("Off"));
    print(FS(" Min:"));
    for (uint8_t i = 0; i < kAxes; ++i) {
        print_char(' ');
        print_char(kAxisLetters[i]);
        print_micro(g.settings.axis[i].soft_min_udeg);
    }
    print(FS(" Max:"));
    for (uint8_t i = 0; i < kAxes; ++i) {
        print_char(' ');
        print_char(kAxisLetters[i]);
        print_micro(g.settings.axis[i].soft_max_udeg);
    }
    println();
}

void recompute_gear(uint8_t i) {
    AxisSettings& a = g.settings.axis[i];
    a.ratio = gear_ratio(a.full_steps_per_rev, a.microsteps, a.driven_teeth, a.pinion_teeth);
}

void m92(const GcodeCommand& c) {
    if (!any_axis(c)) return report_m92();
    StepRatio r[kAxes];
    for (uint8_t i = 0; i < kAxes; ++i) {
        const char l = kAxisLetters[i];
        if (c.has_value(l) && (!in_range(92, l, c[l], kStepsPerDegreeMicroMin, kStepsPerDegreeMicroMax, false) ||
                               !ratio_from_micro(c.micro(l), &r[i])))
            return;
    }
    if (!wait_motion()) return;
    uint8_t mask = 0;
    for (uint8_t i = 0; i < kAxes; ++i) {
        if (!c.has_value(kAxisLetters[i])) continue;
        g.settings.axis[i].ratio = r[i];
        mask |= 1 << i;
    }
    ratio_changed(mask);
}

void m350(const GcodeCommand& c) {
    if (!any_axis(c)) return report_m350();
    for (uint8_t i = 0; i < kAxes; ++i) {
        const char l = kAxisLetters[i];
        if (c.has_value(l) && !in_range(350, l, c[l], kMicrostepsMin, kMicrostepsMax, true)) return;
    }
    if (!wait_motion()) return;
    uint8_t mask = 0;
    for (uint8_t i = 0; i < kAxes; ++i) {
        if (!c.has_value(kAxisLetters[i])) continue;
        g.settings.axis[i].microsteps = static_cast<uint16_t>(c.integer(kAxisLetters[i]));
        recompute_gear(i);
        mask |= 1 << i;
    }
    ratio_changed(mask);
}

void m730(const GcodeCommand& c) {
    int8_t axis = -1;
    for (uint8_t i = 0; i < kAxes; ++i) {
        if (!c.has(kAxisLetters[i])) continue;
        if (axis >= 0) return print_refusal(FS("M730 takes one axis letter\n"));
        axis = static_cast<int8_t>(i);
    }
    const bool setting = c.has_value('S') || c.has_value('T') || c.has_value('P');
    if (axis < 0) {
        if (setting) return print_refusal(FS("M730 needs an axis letter: M730 A S200 T120 P9\n"));
        for (uint8_t i = 0; i < kAxes; ++i) report_m730(i);
        return;
    }
    if (!setting) return report_m730(static_cast<uint8_t>(axis));
    if ((c.has_value('S') && !in_range(730, 'S', c['S'], kFullStepsPerRevMin, kFullStepsPerRevMax, true)) ||
        (c.has_value('T') && !in_range(730, 'T', c['T'], kGearTeethMin, kGearTeethMax, true)) ||
        (c.has_value('P') && !in_range(730, 'P', c['P'], kGearTeethMin, kGearTeethMax, true)))
        return;
    if (!wait_motion()) return;
    AxisSettings& a = g.settings.axis[axis];
    if (c.has_value('S')) a.full_steps_per_rev = static_cast<uint16_t>(c.integer('S'));
    if (c.has_value('T')) a.driven_teeth = static_cast<uint16_t>(c.integer('T'));
    if (c.has_value('P')) a.pinion_teeth = static_cast<uint16_t>(c.integer('P'));
    recompute_gear(static_cast<uint8_t>(axis));
    ratio_changed(static_cast<uint8_t>(1 << axis));
}

void m208(const GcodeCommand& c) {
    if (!any_axis(c)) return report_m208();
    const bool minima = c.has_value('S') && c.integer('S') == 1;
    Settings before = g.settings;
    set_axes(c, 208, minima ? &AxisSettings::soft_min_udeg : &AxisSettings::soft_max_udeg,
             kAngleMicroMin, kAngleMicroMax);
    for (uint8_t i = 0; i < kAxes; ++i) {
        const AxisSettings& a = g.settings.axis[i];
        if (a.soft_min_udeg < a.soft_max_udeg) continue;
        g.settings = before;
        print_refusal(FS("M208: "));
        print_char(kAxisLetters[i]);
        print(FS(" minimum must be below maximum\n"));
        return;
    }
}

void store() {
    uint8_t image[kSettingsImageSize];
    settings_to_image(g.settings, image);
    hal::eeprom_write(0, image, kSettingsImageSize);
    print_echo(FS("Settings stored"));
}

void apply(const Settings& s) {
    if (!wait_motion()) return;
    uint8_t mask = 0;
    for (uint8_t i = 0; i < kAxes; ++i) {
        const StepRatio a = g.settings.axis[i].ratio, b = s.axis[i].ratio;
        if (a.num != b.num || a.den != b.den) mask |= 1 << i;
    }
    g.settings = s;
    ratio_changed(mask);
}

void load() {
    uint8_t image[kSettingsImageSize];
    hal::eeprom_read(0, image, kSettingsImageSize);
    Settings s;
    if (!settings_from_image(image, &s))
        return print_refusal(FS("EEPROM settings invalid (magic, version or CRC); kept the current settings\n"));
    apply(s);
    print_echo(FS("Settings loaded"));
}

// What this build fixed at compile time (rig_defaults.h), so the host can refuse a board
// built for another rig: a comment line (a replayed M503 skips it), per axis I = DIR
// inverted, H = home side (-1 min, 1 max, 0 no switch), L = switch active low.
constexpr uint8_t mask_of(const bool (&flags)[kAxes]) {
    return static_cast<uint8_t>(flags[0] | flags[1] << 1 | flags[2] << 2 | flags[3] << 3);
}
constexpr uint8_t kInvertMask = mask_of(rig_defaults::kInvertDir);
constexpr uint8_t kSwitchMask = mask_of(rig_defaults::kHasEndstop);
constexpr uint8_t kActiveLowMask = mask_of(rig_defaults::kEndstopActiveLow);
constexpr uint8_t kHomeMaxMask = static_cast<uint8_t>(
    (rig_defaults::kHomeDir[0] > 0) | (rig_defaults::kHomeDir[1] > 0) << 1 |
    (rig_defaults::kHomeDir[2] > 0) << 2 | (rig_defaults::kHomeDir[3] > 0) << 3);

void report_rig() {
    print(FS("echo:; rig "));
    print(rig_defaults::kRigName);
    print_char(':');
    for (uint8_t i = 0; i < kAxes; ++i) {
        const uint8_t bit = static_cast<uint8_t>(1 << i);
        const bool has_switch = kSwitchMask & bit;
        print_char(' ');
        print_char(kAxisLetters[i]);
        print(FS(" I"));
        print_char((kInvertMask & bit) ? '1' : '0');
        print(FS(" H"));
        if (has_switch && !(kHomeMaxMask & bit)) print_char('-');
        print_char(has_switch ? '1' : '0');
        if (has_switch) {
            print(FS(" L"));
            print_char((kActiveLowMask & bit) ? '1' : '0');
        }
    }
    println();
}

void report_all() {
    report_m350();
    for (uint8_t i = 0; i < kAxes; ++i) report_m730(i);
    // M92 only for axes where it overrides the gear, so replaying the report is exact
    // (an M92 value has at most 6 decimals; a gear ratio such as 3200/27 has more).
    uint8_t overridden = 0;
    for (uint8_t i = 0; i < kAxes; ++i) {
        const AxisSettings& a = g.settings.axis[i];
        const StepRatio r = gear_ratio(a.full_steps_per_rev, a.microsteps, a.driven_teeth, a.pinion_teeth);
        if (r.num != a.ratio.num || r.den != a.ratio.den) overridden |= 1 << i;
    }
    if (overridden) report_m92(overridden);
    report_axes(731, &AxisSettings::home_udeg, true);
    report_axes(201, &AxisSettings::max_accel_udeg_s2);
    report_axes(203, &AxisSettings::max_speed_udeg_s);
    report_m208();
    print(FS("echo:M211 S"));
    print_int(g.settings.soft_limits);
    println();
    const ShutterSettings& t = g.settings.shutter;
    print(FS("echo:M241 C"));
    print_int(t.carrier_hz);
    print(FS(" R"));
    print_int(t.frames);
    print(FS(" G"));
    print_int(t.gap_ms);
    print(FS(" N"));
    print_int(t.count);
    println();
    for (uint8_t i = 0; i < t.count; ++i) {
        print(FS("echo:M241 I"));
        print_int(i);
        print(FS(" D"));
        print_int(t.durations_us[i]);
        println();
    }
    report_rig();
}

}  // namespace

bool run_settings(const GcodeCommand& c) {
    if (c.letter != 'M') return false;
    switch (c.code) {
    case 92: m92(c); return true;
    case 350: m350(c); return true;
    case 730: m730(c); return true;
    case 731:
        if (!any_axis(c)) {
            report_axes(731, &AxisSettings::home_udeg, true);
        } else if (c.has('Z')) {
            print_refusal(FS("M731: Z has no endstop\n"));
        } else {
            set_axes(c, 731, &AxisSettings::home_udeg, kAngleMicroMin, kAngleMicroMax);
        }
        return true;
    case 201:
        if (!any_axis(c)) report_axes(201, &AxisSettings::max_accel_udeg_s2);
        else set_axes(c, 201, &AxisSettings::max_accel_udeg_s2, kRateMicroMin, kRateMicroMax);
        return true;
    case 203:
        if (!any_axis(c)) report_axes(203, &AxisSettings::max_speed_udeg_s);
        else set_axes(c, 203, &AxisSettings::max_speed_udeg_s, kRateMicroMin, kRateMicroMax);
        return true;
    case 208: m208(c); return true;
    case 211:
        if (c.has_value('S')) g.settings.soft_limits = c.integer('S') ? 1 : 0;
        report_m211();
        return true;
    case 500: store(); return true;
    case 501: load(); return true;
    case 502: {
        Settings s;
        default_settings(&s);
        apply(s);
        print_echo(FS("Hardcoded default settings loaded"));
        return true;
    }
    case 503: report_all(); return true;
    default: return false;
    }
}

}  // namespace machine_detail
