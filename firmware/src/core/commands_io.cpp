// M240 (IR shutter), M241 (its timing table), M355 (light).
// Host-command code, not time-critical: loop optimisations cost flash here (docs/firmware-protocol.md).
#pragma GCC optimize("no-tree-loop-optimize")
#include "hal.h"
#include "machine.h"
#include "print.h"

namespace machine_detail {

namespace {

bool ir_done() { return !hal::ir_busy(); }

void report_shutter() {
    const ShutterSettings& t = g.settings.shutter;
    print(FS("echo:Shutter:"));
    print_int(g.shutter_count);
    print(FS(" C"));
    print_int(t.carrier_hz);
    print(FS(" R"));
    print_int(t.frames);
    print(FS(" G"));
    print_int(t.gap_ms);
    print(FS(" T"));
    for (uint8_t i = 0; i < t.count; ++i) {
        if (i) print_char(',');
        print_int(t.durations_us[i]);
    }
    println();
}

bool check(char letter, const GcodeCommand& c, int64_t lo, int64_t hi) {
    return !c.has_value(letter) || in_range(241, letter, c[letter], lo, hi, true);
}

void m241(const GcodeCommand& c) {
    static const char kLetters[] = "CRGNID";
    bool any = false;
    for (const char* l = kLetters; *l; ++l) any |= c.has_value(*l);
    if (!any) return report_shutter();
    if (!check('C', c, kCarrierHzMin, kCarrierHzMax) || !check('R', c, kFramesMin, kFramesMax) ||
        !check('G', c, kGapMsMin, kGapMsMax) ||
        !check('N', c, 1, kShutterMaxEntries) || !check('I', c, 0, kShutterMaxEntries - 1) ||
        !check('D', c, kDurationUsMin, kDurationUsMax))
        return;
    if (c.has_value('I') != c.has_value('D')) return print_refusal(FS("M241: I and D go together\n"));
    ShutterSettings& t = g.settings.shutter;
    if (c.has_value('C')) t.carrier_hz = static_cast<uint32_t>(c.integer('C'));
    if (c.has_value('R')) t.frames = static_cast<uint8_t>(c.integer('R'));
    if (c.has_value('G')) t.gap_ms = static_cast<uint16_t>(c.integer('G'));
    if (c.has_value('N')) t.count = static_cast<uint8_t>(c.integer('N'));
    if (c.has_value('I')) t.durations_us[c.integer('I')] = static_cast<uint16_t>(c.integer('D'));
}

void m240(const GcodeCommand& c) {
    if (!wait_motion()) return;
    if (c.has_value('P') && c.integer('P') > 0 && !wait_ms(static_cast<uint32_t>(c.integer('P'))))
        return;
    const ShutterSettings& t = g.settings.shutter;
    hal::ir_start(t.durations_us, t.count, t.frames, t.gap_ms, t.carrier_hz);
    if (!wait_for(ir_done)) {
        hal::ir_abort();
        return;
    }
    ++g.shutter_count;
    print(FS("echo:Shutter:"));
    print_int(g.shutter_count);
    println();
}

}  // namespace

bool run_io(const GcodeCommand& c) {
    if (c.letter != 'M') return false;
    switch (c.code) {
    case 240: m240(c); return true;
    case 241: m241(c); return true;
    case 355:
        if (c.has_value('S')) {
            g.light = c.integer('S') != 0;
            hal::light_set(g.light);
        }
        print(g.light ? FS("echo:Light: on\n") : FS("echo:Light: off\n"));
        return true;
    default: return false;
    }
}

}  // namespace machine_detail
