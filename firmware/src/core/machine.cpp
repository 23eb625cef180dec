#include "machine.h"

#include <string.h>

#include "emergency_parser.h"
#include "hal.h"
#include "line_protocol.h"
#include "planner.h"
#include "print.h"
#include "rig_defaults.h"

namespace machine_detail {

State g;

namespace {

LineReader reader;
LineState lines;
char queue[kCommandQueue][kMaxLine + 1];
uint8_t queue_head = 0;
uint8_t queue_count = 0;
// M410s seen by the receive interrupt whose lines the main loop has not read yet:
// lines received before them are dropped unanswered, like the queue.
uint8_t quick_stops_ahead = 0;
uint32_t busy_last = 0;

void clear_queue() { queue_count = 0; }

// M112 and end-stop hits keep the queue: the stopped state answers every command
// still in it (and every line still arriving) with an error and its "ok", so a host
// counting "ok"s stays in step, and nothing moves.
void kill() {
    hal::stepper_quick_stop();
    hal::ir_abort();
    sync_to_steppers();
    print_error(FS("Printer halted. kill() called!"));
    enter_stopped();
}

// M410 drops the queued commands unanswered: they must not move the rig, and the
// rig is not stopped, so there is no error to give them.
void quick_stop() {
    hal::stepper_quick_stop();
    clear_queue();
    sync_to_steppers();
    ++g.abort_epoch;
}

void handle_events() {
    uint8_t axis = 0;
    const uint8_t events = hal::take_events(&axis);
    if (events & hal::kEventKill) kill();
    if (events & hal::kEventQuickStop) {
        ++quick_stops_ahead;
        quick_stop();
    }
    if (events & hal::kEventEndstop) {
        hal::stepper_quick_stop();
        sync_to_steppers();
        print(FS("Error:Endstop hit: "));
        print_char(kAxisLetters[axis & 3]);
        println();
        enter_stopped();
    }
}

void idle() {
    // Kick once per millisecond, not per turn: simavr charges every WDR heavily.
    static uint32_t last_kick = 0;
    const uint32_t now = hal::millis();
    if (now != last_kick) {
        last_kick = now;
        hal::watchdog_kick();
    }
    handle_events();
    hal::stepper_wake();
}

void reply_line_error(FlashStr what) {
    print(FS("Error:"));
    print(what);
    print(FS(", Last Line: "));
    print_int(lines.last_n);
    println();
    hal::serial_flush_rx();
    print(FS("Resend: "));
    print_int(static_cast<int64_t>(lines.last_n) + 1);
    println();
    print(FS("ok\n"));
}

bool is_code(const char* cmd, const char* code) {
    const size_t n = strlen(code);
    return strncmp(cmd, code, n) == 0 && !(cmd[n] >= '0' && cmd[n] <= '9') && cmd[n] != '.';
}

// What the receive interrupt's emergency parser made of this line: every byte passed
// through it on arrival, so running the same parser over the line tells whether the
// line's M112/M410 has already acted.
EmergencyParser::Result caught_on_arrival(const char* line) {
    EmergencyParser p;
    uint8_t result = EmergencyParser::kNone;
    while (*line) result |= p.feed(*line++);
    return static_cast<EmergencyParser::Result>(result | p.feed('\n'));
}

void take_line() {
    handle_events();  // so an emergency's reply comes before this line's
    const EmergencyParser::Result caught = caught_on_arrival(reader.line());
    const char* cmd = nullptr;
    if (quick_stops_ahead) {
        if (!(caught & EmergencyParser::kQuickStop)) {
            // Received before the M410: dropped unanswered like the queue, but its line
            // number still counts, so the host's numbering stays in step.
            frame_line(reader.line(), reader.too_long(), &lines, &cmd);
            return;
        }
        --quick_stops_ahead;  // the M410's own line: framed and answered as usual
    }
    switch (frame_line(reader.line(), reader.too_long(), &lines, &cmd)) {
    case LineStatus::kEmpty:
        return;
    case LineStatus::kTooLong:
        print_error(FS("Line too long"));
        print(FS("ok\n"));
        return;
    case LineStatus::kBadLineNumber:
        reply_line_error(FS("Line Number is not Last Line Number+1"));
        return;
    case LineStatus::kBadChecksum:
        reply_line_error(FS("checksum mismatch"));
        return;
    case LineStatus::kNoChecksum:
        reply_line_error(FS("No Checksum with line number"));
        return;
    case LineStatus::kNoLineNumber:
        reply_line_error(FS("No Line Number with checksum"));
        return;
    case LineStatus::kCommand:
        break;
    }
    // Emergency codes never wait in the queue: the receive interrupt has already acted
    // (or, if it missed them, they act now), and they are answered at once.
    if (is_code(cmd, "M112")) {
        if (!(caught & EmergencyParser::kKill)) kill();
        print(FS("ok\n"));
        return;
    }
    if (is_code(cmd, "M410")) {
        if (!(caught & EmergencyParser::kQuickStop)) quick_stop();
        print(FS("ok\n"));
        return;
    }
    const uint8_t slot = (queue_head + queue_count) % kCommandQueue;
    strncpy(queue[slot], cmd, kMaxLine);
    queue[slot][kMaxLine] = 0;
    ++queue_count;
}

bool allowed_when_stopped(const GcodeCommand& c) {
    if (c.letter != 'M') return false;
    switch (c.code) {
    BTFRIG_CASES_ALLOWED_WHEN_STOPPED return true;
    default: return false;
    }
}

bool run_general(const GcodeCommand& c) {
    if (c.letter != 'M') return false;
    switch (c.code) {
    case 110:
        return true;  // the line protocol has already taken the number
    case 115:
        print(FS("FIRMWARE_NAME:btfrig " BTFRIG_VERSION " PROTOCOL_VERSION:1.0 MACHINE_TYPE:btfrig"
                 " AXIS_COUNT:4 EXTRUDER_COUNT:0\n" BTFRIG_CAPABILITIES));
        return true;
    case 999:
        g.stopped = false;
        if (!(c.has_value('S') && c.integer('S') == 1)) {
            print(FS("Resend: "));
            print_int(static_cast<int64_t>(lines.last_n) + 1);
            println();
        }
        return true;
    default:
        return false;
    }
}

void execute(const char* cmd) {
    if (!*cmd) {  // a numbered empty line
        print(FS("ok\n"));
        return;
    }
    GcodeCommand c;
    const ParseResult r = parse_gcode(cmd, &c);
    if (r.status == ParseStatus::kBadNumber) {
        print(FS("Error:Bad number for "));
        print_char(r.bad_letter);
        print(FS(": \""));
        print_text(r.bad_text, r.bad_len);
        print(FS("\"\nok\n"));
        return;
    }
    if (r.status == ParseStatus::kBadWord) {
        print(FS("Error:Bad word: \""));
        print_text(r.bad_text, r.bad_len);
        print(FS("\"\nok\n"));
        return;
    }
    if (r.status == ParseStatus::kOk && g.stopped && !allowed_when_stopped(c)) {
        print_error(FS("Printer stopped due to errors. Fix the error and use M999 to restart."));
        print(FS("ok\n"));
        return;
    }
    if (r.status == ParseStatus::kOk && c.letter == 'M' && c.code == 105) {
        print(FS("ok T:0\n"));
        return;
    }
    busy_last = hal::millis();
    const bool known = r.status == ParseStatus::kOk &&
                       (run_general(c) || run_motion(c) || run_settings(c) || run_io(c));
    if (!known) {
        print(FS("echo:Unknown command: \""));
        print(cmd);
        print(FS("\"\n"));
    }
    print(FS("ok\n"));
}

}  // namespace

bool wait_for(bool (*done)()) {
    const uint8_t epoch = g.abort_epoch;
    for (;;) {
        idle();
        if (g.abort_epoch != epoch) return false;
        if (done()) {
            // An interrupt may have stopped the motion (and raised its event) just
            // before done() looked: take that event now, so it is not reported late.
            handle_events();
            return g.abort_epoch == epoch;
        }
        const uint32_t now = hal::millis();
        if (now - busy_last >= kBusyIntervalMs) {
            busy_last = now;
            print(FS("echo:busy: processing\n"));
        }
    }
}

bool motion_idle() { return !hal::stepper_busy(); }

bool wait_motion() { return wait_for(motion_idle); }

static uint32_t wait_start, wait_length;
static bool wait_elapsed() { return hal::millis() - wait_start >= wait_length; }

bool wait_ms(uint32_t ms) {
    wait_start = hal::millis();
    wait_length = ms;
    return wait_for(wait_elapsed);
}

static bool planner_has_room() { return !g_blocks.full(); }

bool queue_move(const int32_t delta[kAxes], float feed_deg_s, bool homing) {
    AxisLimits limits[kAxes];
    for (uint8_t i = 0; i < kAxes; ++i) {
        const AxisSettings& a = g.settings.axis[i];
        limits[i] = AxisLimits{a.ratio, deg(a.max_speed_udeg_s), deg(a.max_accel_udeg_s2)};
    }
    if (!wait_for(planner_has_room)) return false;
    Block* b = g_blocks.next_free();
    if (!plan_block(delta, limits, feed_deg_s, b)) return true;
    b->homing = homing;
    hal::steppers_enable(b->moving, true);
    g_blocks.push();
    for (uint8_t i = 0; i < kAxes; ++i) g.planned_steps[i] += delta[i];
    hal::stepper_wake();
    return true;
}

void sync_to_steppers() {
    int32_t counts[kAxes];
    hal::stepper_counts(counts);
    for (uint8_t i = 0; i < kAxes; ++i) {
        if (counts[i] != g.planned_steps[i]) {
            g.planned_steps[i] = counts[i];
            g.position_udeg[i] = steps_to_udeg(counts[i], g.settings.axis[i].ratio);
        }
    }
}

void ratio_changed(uint8_t mask) {
    for (uint8_t i = 0; i < kAxes; ++i) {
        if (!(mask & (1 << i))) continue;
        g.position_udeg[i] = steps_to_udeg(g.planned_steps[i], g.settings.axis[i].ratio);
        g.homed &= static_cast<uint8_t>(~(1 << i));
    }
}

void enter_stopped() {
    g.stopped = true;
    g.homed = 0;
    ++g.abort_epoch;
}

void print_error(FlashStr what) {
    print(FS("Error:"));
    print(what);
    println();
}

void print_echo(FlashStr what) {
    print(FS("echo:"));
    print(what);
    println();
}

void print_text(const char* text, uint8_t len) {
    for (uint8_t i = 0; i < len; ++i) print_char(text[i]);
}

int8_t axis_index(char letter) {
    for (int8_t i = 0; i < kAxes; ++i)
        if (kAxisLetters[i] == letter) return i;
    return -1;
}

float deg(int64_t micro) { return static_cast<float>(micro) * 1e-6f; }

}  // namespace machine_detail

namespace machine {

using namespace machine_detail;

void boot(FlashStr reset_cause) {
    memset(&g, 0, sizeof(g));
    reader.reset();
    lines = LineState();
    queue_count = 0;
    quick_stops_ahead = 0;
    g.feed_udeg_min = kDefaultFeedUdegMin;
    uint8_t image[kSettingsImageSize];
    hal::eeprom_read(0, image, kSettingsImageSize);
    if (!settings_from_image(image, &g.settings)) default_settings(&g.settings);
    print(FS("start\necho:"));
    print(reset_cause);
    print(FS("\necho:btfrig firmware " BTFRIG_VERSION "; rig defaults "));
    print(rig_defaults::kRigName);
    println();
}

void poll() {
    idle();
    while (queue_count < kCommandQueue) {
        const int c = hal::serial_get();
        if (c < 0) break;
        if (reader.feed(static_cast<char>(c))) take_line();
    }
    if (hal::serial_take_overflow()) {
        quick_stops_ahead = 0;  // the M410 line itself may be among the lost bytes
        print_error(FS("Serial receive overflow, bytes lost"));
    }
    if (queue_count) {
        char cmd[kMaxLine + 1];
        memcpy(cmd, queue[queue_head], sizeof(cmd));
        queue_head = (queue_head + 1) % kCommandQueue;
        --queue_count;
        execute(cmd);
    }
}

const Settings& settings() { return g.settings; }
bool stopped() { return g.stopped; }
uint32_t shutter_count() { return g.shutter_count; }
uint8_t homed_mask() { return g.homed; }

}  // namespace machine
