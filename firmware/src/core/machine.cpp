// Host-command code, not time-critical: loop optimisations cost flash here (docs/firmware-protocol.md).
#pragma GCC optimize("no-tree-loop-optimize")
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
// M410 lines the receive interrupt has spotted and the main loop has not taken yet;
// verify_quick_stops() acts on each once its line has arrived and verified.
uint8_t m410_pending = 0;
uint16_t lines_taken = 0;   // lines take_line() has had, empty ones included
// The line (by lines_taken) whose M410 has already acted while it waited in the receive
// ring: lines before it are dropped unanswered, like the queue.
uint16_t stopped_line = 0;
bool stopped_ahead = false;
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

bool is_code(const char* cmd, const char* code) {
    const size_t n = strlen(code);
    return strncmp(cmd, code, n) == 0 && !(cmd[n] >= '0' && cmd[n] <= '9') && cmd[n] != '.';
}

// An M410 acts only once its line verifies: frames every line waiting in the receive
// ring on copies of the reader and the line state, exactly as take_line() will frame
// them, and quick-stops at a waiting line that frames as an M410 command. So a line
// damaged into "M410" (a bit flipped in "N401 M400") never stops anything.
// The ring as verify_quick_stops() last framed it: no need again until a byte arrives or
// the main loop takes one.
uint8_t scanned_bytes = 0;
bool scan_current = false;
// An M108 line waiting in the receive ring has verified: the G4 dwell running, or the
// next to start before that line is read, ends. Cleared whenever a line is taken (the
// next scan of the ring says again whether one is there).
bool dwell_cancelled = false;

void verify_quick_stops() {
    if (scan_current && hal::serial_peek(scanned_bytes) < 0) return;
    LineReader r = reader;  // it may hold the start of the next line
    LineState s = lines;
    uint16_t index = lines_taken;
    for (uint8_t i = 0; i != 0xFF; ++i) {  // the ring holds 127 (the native fake more)
        const int c = hal::serial_peek(i);
        if (c < 0) {
            scanned_bytes = i;
            scan_current = true;
            return;
        }
        if (!r.feed(static_cast<char>(c))) continue;
        const char* cmd = nullptr;
        const bool framed = frame_line(r.line(), r.too_long(), &s, &cmd) == LineStatus::kCommand;
        if (framed && is_code(cmd, "M108")) dwell_cancelled = true;  // Marlin's "break out of a wait"
        const bool verified = framed && is_code(cmd, "M410");
        if (verified && !(stopped_ahead && static_cast<int16_t>(index - stopped_line) <= 0)) {
            quick_stop();
            stopped_line = index;
            stopped_ahead = true;
        }
        ++index;
    }
}

void handle_events() {
    uint8_t axis = 0;
    const uint8_t events = hal::take_events(&axis);
    if (events & hal::kEventKill) kill();
    if (events & hal::kEventQuickStop) ++m410_pending;
    if (m410_pending) verify_quick_stops();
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

// A line error asks for the line again and drops the whole lines waiting in the receive
// ring behind it (Marlin empties the ring): each would get its own error and Resend, and
// a host that sends a line on every Resend and every ok (printcore) would be driven past
// the ring's size. The line still arriving is kept: cut, its tail would be a fragment
// with an error of its own. A host with one line in flight loses nothing; one with more
// resends from the Resend.
void discard_received() {
    uint8_t whole = 0;
    for (uint8_t i = 0; i != 0xFF; ++i) {
        const int c = hal::serial_peek(i);
        if (c < 0) break;
        if (c == '\n' || c == '\r') whole = static_cast<uint8_t>(i + 1);
    }
    while (whole--) hal::serial_get();
    scan_current = false;
}

void ask_again() {
    discard_received();
    lines.resend_asked = true;
    print(FS("Resend: "));
    print_int(static_cast<int64_t>(lines.last_n) + 1);
    print(FS("\nok\n"));
}

// A line error; `ask`: with the Resend (and the ring's whole lines dropped). A line
// numbered past a Resend still asked for was sent before the host saw it: answered, so
// a host counting oks stays in step, but not asked again (the request stands, and a
// second Resend would make printcore send two lines for one).
void reply_line_error(FlashStr what, bool ask = true) {
    print(FS("Error:"));
    print(what);
    print(FS(", Last Line: "));
    print_int(lines.last_n);
    println();
    if (ask) {
        ask_again();
    } else {
        print(FS("ok\n"));
    }
}

// What the receive interrupt's emergency parser made of this line: every byte passed
// through it on arrival, so running the same parser over the line tells whether the
// line's M112 has already acted, and whether it was spotted as an M410 line.
uint8_t caught_on_arrival(const char* line) {
    EmergencyParser p;
    uint8_t result = EmergencyParser::kNone;
    while (*line) result |= p.feed(*line++);
    return result | p.feed('\n');
}

void enqueue(const char* cmd) {
    const uint8_t slot = (queue_head + queue_count) % kCommandQueue;
    strncpy(queue[slot], cmd, kMaxLine);
    queue[slot][kMaxLine] = 0;
    ++queue_count;
}

// A queued duplicate: kDuplicateMark, then the line's number as it was written.
constexpr char kDuplicateMark = 1;

// The codes this firmware has (execute() and its run_* groups, plus the ones take_line
// answers itself): M codes as they are, G codes + 1000. Kept in step with them by the
// native test and tests/test_twin_protocol.py (the twin's handlers).
const uint16_t kKnownCodes[] FLASH_TABLE = {
    1000, 1001, 1004, 1028, 1090, 1091, 1092, 17, 18, 84, 92, 105, 108, 110, 112, 114, 115, 119,
    201, 203, 208, 211, 240, 241, 350, 355, 400, 410, 500, 501, 502, 503, 730, 731, 999};

// Whether a command parses and names a code this firmware has.
__attribute__((noinline)) bool understood(const char* cmd) {
    if (!*cmd) return true;  // a numbered empty line
    GcodeCommand c;
    if (parse_gcode(cmd, &c).status != ParseStatus::kOk) return false;
    if (c.code > 999) return false;
    const uint16_t code = static_cast<uint16_t>(c.code + (c.letter == 'G' ? 1000 : 0));
    for (uint8_t i = 0; i < sizeof(kKnownCodes) / sizeof(kKnownCodes[0]); ++i)
        if (flash_word(&kKnownCodes[i]) == code) return true;
    return false;
}

// The numbered line asked for again because it did not parse: its number and the CRC of
// its command. The same bytes again are taken (and refused when they run): the host
// really sent them.
int32_t asked_n = 0;
uint32_t asked_sum = 0;

void take_line() {
    dwell_cancelled = false;  // the scan in handle_events says again whether one waits
    handle_events();  // so an emergency's reply comes before this line's
    const uint8_t caught = caught_on_arrival(reader.line());
    if ((caught & EmergencyParser::kQuickStop) && m410_pending) --m410_pending;
    const int16_t to_stop = static_cast<int16_t>(lines_taken++ - stopped_line);
    const char* cmd = nullptr;
    if (stopped_ahead && to_stop < 0) {
        // Received before an M410 that has acted: dropped unanswered like the queue, but
        // its line number still counts, so the host's numbering stays in step.
        frame_line(reader.line(), reader.too_long(), &lines, &cmd);
        return;
    }
    const bool stopped_early = stopped_ahead && to_stop == 0;  // that M410's own line
    if (stopped_early) stopped_ahead = false;
    const char* first = reader.line();
    while (*first == ' ' || *first == '\t') ++first;
    const LineStatus status = frame_line(reader.line(), reader.too_long(), &lines, &cmd);
    switch (status) {
    case LineStatus::kEmpty:
        return;
    case LineStatus::kTooLong:
        print_refusal(FS("Line too long\nok\n"));
        return;
    case LineStatus::kDuplicate: {
        // Answered in its turn (after the lines queued before it), never run again.
        char mark[12] = {kDuplicateMark};
        const char* p = first;
        for (uint8_t i = 1; i < sizeof(mark) - 1 && (*++p == '-' || (*p >= '0' && *p <= '9')); ++i) mark[i] = *p;
        enqueue(mark);
        return;
    }
    case LineStatus::kBadLineNumber:
    case LineStatus::kBeyondResend:
        reply_line_error(FS("Line Number is not Last Line Number+1"), status == LineStatus::kBadLineNumber);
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
    // (or, if it could not, they act now), and they are answered at once.
    if (is_code(cmd, "M112")) {
        if (!(caught & EmergencyParser::kKill)) kill();
        print(FS("ok\n"));
        return;
    }
    if (is_code(cmd, "M410")) {
        if (!stopped_early) quick_stop();
        print(FS("ok\n"));
        return;
    }
    if (is_code(cmd, "M108")) {  // it ended the dwell it arrived during, if any
        print(FS("ok\n"));
        return;
    }
    if (*first == 'N' && !understood(cmd)) {
        // Checksum-valid but not a command we know: most likely garbled in transit (the
        // XOR misses two flips of one bit). Asked for once more; the same bytes again run
        // (and are refused), other bytes are a new chance.
        const uint32_t sum = line_crc32(cmd, cmd + strlen(cmd));
        if (asked_n != lines.last_n || asked_sum != sum) {
            asked_n = lines.last_n;
            asked_sum = sum;
            take_back(&lines);
            print(FS("echo:Not understood, asking again: \""));
            print_text(cmd, kMaxLine);
            print(FS("\"\n"));
            ask_again();
            return;
        }
    }
    enqueue(cmd);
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
    if (*cmd == kDuplicateMark) {
        print(FS("ok duplicate N"));
        print(cmd + 1);
        println();
        return;
    }
    if (!*cmd) {  // a numbered empty line
        print(FS("ok\n"));
        return;
    }
    GcodeCommand c;
    const ParseResult r = parse_gcode(cmd, &c);
    if (r.status == ParseStatus::kBadNumber) {
        print_refusal(FS("Bad number for "));
        print_char(r.bad_letter);
        print(FS(": \""));
        print_text(r.bad_text, r.bad_len);
        print(FS("\"\nok\n"));
        return;
    }
    if (r.status == ParseStatus::kBadWord) {
        print_refusal(FS("Bad word: \""));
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
        print_text(cmd, kMaxLine);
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

static bool dwell_over() { return wait_elapsed() || dwell_cancelled; }

bool dwell_ms(uint32_t ms) {
    wait_start = hal::millis();
    wait_length = ms;
    return wait_for(dwell_over);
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

void report_motors_off() {
    if (!g.motors_off) return;
    print(FS("echo:Motors off, home first:"));
    for (uint8_t i = 0; i < kAxes; ++i)
        if (g.motors_off >> i & 1) {
            print_char(' ');
            print_char(kAxisLetters[i]);
        }
    println();
}

void print_error(FlashStr what) {
    print(FS("Error:"));
    print(what);
    println();
}

void print_refusal(FlashStr what) {
    print(FS("echo:Refused: "));
    print(what);
}

void print_echo(FlashStr what) {
    print(FS("echo:"));
    print(what);
    println();
}

void print_text(const char* text, uint8_t len) {
    // Received text is quoted back as printable ASCII only: a garbled byte (0xAD) is not
    // UTF-8, and printcore's reader thread dies on a reply it cannot decode.
    for (uint8_t i = 0; i < len && text[i]; ++i) print_char(text[i] >= ' ' && text[i] < 0x7F ? text[i] : '?');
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
    m410_pending = 0;
    lines_taken = 0;
    stopped_ahead = false;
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
    static uint32_t last_byte_ms = 0;
    idle();
    while (queue_count < kCommandQueue) {
        const int c = hal::serial_get();
        if (c < 0) break;
        scan_current = false;
        last_byte_ms = hal::millis();
        if (reader.feed(static_cast<char>(c))) take_line();
    }
    // A line whose end was lost on the wire is ended after a quiet spell: a host that
    // sends its next line only after this one's ok (printcore) would wait for ever.
    if (queue_count < kCommandQueue && reader.partial() && hal::millis() - last_byte_ms >= kLineEndTimeoutMs &&
        reader.feed('\n'))
        take_line();
    if (hal::serial_take_overflow()) {
        m410_pending = 0;  // the M410 line itself may be among the lost bytes
        print_echo(FS("Serial receive overflow, bytes lost"));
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
