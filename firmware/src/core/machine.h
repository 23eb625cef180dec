// The G-code machine: reads lines, queues commands, executes them and answers.
// Portable: it reaches the board only through hal.h, so the native tests run it whole.
#pragma once
#include <stdint.h>

#include "config.h"
#include "flash_str.h"
#include "gcode.h"
#include "settings.h"

namespace machine {

// Prints the greeting ("start", the reset cause, the version line) and loads settings.
void boot(FlashStr reset_cause);
// One turn of the main loop: events, serial input, one queued command.
void poll();

// State the tests look at.
const Settings& settings();
bool stopped();
uint32_t shutter_count();
uint8_t homed_mask();

}  // namespace machine

// --- shared between the machine's files (commands_*.cpp, homing.cpp) -------------------
namespace machine_detail {

struct State {
    Settings settings;
    int64_t position_udeg[kAxes];  // the G-code position: target of the last move
    int32_t planned_steps[kAxes];  // where the last queued block ends
    bool relative;
    int64_t feed_udeg_min;
    bool stopped;
    uint8_t homed;
    uint8_t motors_off;            // switched off (M18/M84) and not homed since: untrusted
    uint32_t shutter_count;
    bool light;
    uint8_t abort_epoch;           // bumped by M112, M410 and end-stop hits
};
extern State g;

// Waits (handling events, watchdog, busy keepalive) until done() is true. False if an
// abort (M112, M410, end-stop hit) happened meanwhile: the caller then gives up.
bool wait_for(bool (*done)());
bool wait_motion();             // until the planner is empty and the steppers still
bool wait_ms(uint32_t ms);
bool dwell_ms(uint32_t ms);     // G4: as wait_ms, but an M108 arriving meanwhile ends it
bool motion_idle();

// Queues a move by delta steps; waits for planner room. False if aborted.
bool queue_move(const int32_t delta[kAxes], float feed_deg_s, bool homing);
// After motion stopped early: the plan follows the steppers' counts again.
void sync_to_steppers();
// After a ratio change on the axes in mask: keep steps, recompute degrees, unhome.
void ratio_changed(uint8_t mask);
void enter_stopped();
// "echo:Motors were off, home before moving: XA" when some are (M114, M119).
void report_motors_off();

void print_error(FlashStr what);     // "Error:<what>\n"
void print_echo(FlashStr what);      // "echo:<what>\n"
// A refusal: the command is not run, nothing changes, the rig is not stopped. Marlin's
// hosts (OctoPrint) take "Error:" for a halt, so refusals go out as "echo:Refused: <what>"
// (no newline: the caller ends the line), like Marlin's `echo:Unknown command: "X"`.
void print_refusal(FlashStr what);
void print_text(const char* text, uint8_t len);  // received text: printable ASCII, '?' else; stops at NUL
int8_t axis_index(char letter);      // 'X' -> 0 ... 'A' -> 3, else -1
// True if w is in [lo, hi] (a whole number if integer); else prints
// "Error:M<code> <letter> out of range [lo, hi]: <text>" (bounds in micro-units
// printed as degrees unless integer) and returns false.
bool in_range(uint16_t code, char letter, const GcodeWord& w, int64_t lo, int64_t hi, bool integer);
float deg(int64_t micro);            // micro-units -> float degrees

// Command groups: each returns true if it knew the command.
bool run_motion(const GcodeCommand& c);
bool run_settings(const GcodeCommand& c);
bool run_io(const GcodeCommand& c);
void run_homing(const GcodeCommand& c);

}  // namespace machine_detail
