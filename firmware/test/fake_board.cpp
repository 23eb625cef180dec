#include "fake_board.h"

#include <string.h>

#include <deque>

#include "core/emergency_parser.h"
#include "core/hal.h"
#include "core/machine.h"
#include "core/planner.h"

namespace {

std::deque<char> rx;
std::string tx;
uint32_t clock_ms;
uint8_t events;
uint8_t endstop_axis;
int32_t counts[kAxes];
uint32_t steps[kAxes];
int32_t switch_at[kAxes][2];
bool homing, homing_hit;
uint8_t enabled;
uint8_t eeprom[4096];
bool light_on;
uint32_t ir_frames;
EmergencyParser emergency;
uint32_t ms_per_look = 1;
uint32_t max_stepped = UINT32_MAX;

bool triggered(uint8_t axis, bool max) {
    const int32_t at = switch_at[axis][max];
    if (at == INT32_MIN) return false;
    return max ? counts[axis] >= at : counts[axis] <= at;
}

// What the step interrupt does, without the timing.
void run_blocks() {
    while (Block* b = g_blocks.current()) {
        if (b->events > max_stepped) {
            for (uint8_t i = 0; i < kAxes; ++i) {
                const int32_t n = static_cast<int32_t>(b->steps[i]);
                counts[i] += (b->negative >> i) & 1 ? -n : n;
                steps[i] += b->steps[i];
            }
            g_blocks.pop();
            continue;
        }
        int32_t error[kAxes];
        for (uint8_t i = 0; i < kAxes; ++i) error[i] = -static_cast<int32_t>(b->events >> 1);
        bool stop = false;
        for (uint32_t e = 0; e < b->events && !stop; ++e) {
            for (uint8_t i = 0; i < kAxes; ++i) {
                if ((error[i] += static_cast<int32_t>(b->steps[i])) > 0) {
                    error[i] -= static_cast<int32_t>(b->events);
                    counts[i] += (b->negative >> i) & 1 ? -1 : 1;
                    ++steps[i];
                }
            }
            for (uint8_t i = 0; i < kAxes && !stop; ++i) {
                if (!((b->moving >> i) & 1) || i == 2) continue;
                if (!triggered(i, !((b->negative >> i) & 1))) continue;
                if (homing && b->homing) {
                    homing_hit = true;
                    stop = true;
                } else {
                    g_blocks.clear();
                    endstop_axis = i;
                    events |= hal::kEventEndstop;
                    return;
                }
            }
        }
        g_blocks.pop();
    }
}

}  // namespace

namespace hal {
void serial_put(char c) { tx.push_back(c); }
int serial_peek(uint8_t offset) {
    if (offset >= rx.size()) return -1;
    return static_cast<unsigned char>(rx[offset]);
}
int serial_get() {
    if (rx.empty()) return -1;
    const char c = rx.front();
    rx.pop_front();
    return static_cast<unsigned char>(c);
}
bool serial_take_overflow() { return false; }
uint32_t millis() { return clock_ms += ms_per_look; }
void watchdog_kick() {}
uint8_t take_events(uint8_t* axis) {
    const uint8_t e = events;
    events = 0;
    *axis = endstop_axis;
    return e;
}
void stepper_wake() {
    if (!events) run_blocks();
}
bool stepper_busy() { return !g_blocks.empty(); }
void stepper_quick_stop() { g_blocks.clear(); }
void stepper_counts(int32_t out[4]) { memcpy(out, counts, sizeof(counts)); }
void stepper_set_counts(const int32_t in[4]) { memcpy(counts, in, sizeof(counts)); }
void steppers_enable(uint8_t mask, bool on) {
    enabled = on ? (enabled | mask) : (enabled & ~mask);
}
void stepper_set_homing(bool on) {
    homing = on;
    if (on) homing_hit = false;
}
bool stepper_homing_hit() { return homing_hit; }
uint8_t endstops_triggered() {
    uint8_t bits = 0;
    for (uint8_t i = 0; i < kAxes; ++i)
        for (uint8_t m = 0; m < 2; ++m)
            if (triggered(i, m)) bits |= 1 << (2 * i + m);
    return bits;
}
void ir_start(const uint16_t*, uint8_t, uint8_t, uint16_t, uint32_t) { ++ir_frames; }
bool ir_busy() { return false; }
void ir_abort() {}
void light_set(bool on) { light_on = on; }
void eeprom_read(uint16_t address, void* data, uint16_t size) { memcpy(data, eeprom + address, size); }
void eeprom_write(uint16_t address, const void* data, uint16_t size) {
    memcpy(eeprom + address, data, size);
}
}  // namespace hal

namespace fake {

void reset() {
    rx.clear();
    tx.clear();
    events = 0;
    memset(counts, 0, sizeof(counts));
    memset(steps, 0, sizeof(steps));
    for (auto& s : switch_at) s[0] = s[1] = INT32_MIN;
    homing = homing_hit = false;
    enabled = 0;
    light_on = false;
    ir_frames = 0;
    g_blocks.clear();
    emergency.reset();
}

void set_speed(uint32_t ms, uint32_t max_events) {
    ms_per_look = ms;
    max_stepped = max_events;
}

void erase_eeprom() { memset(eeprom, 0xFF, sizeof(eeprom)); }

void send(const std::string& bytes) {
    for (char c : bytes) {
        const uint8_t found = emergency.feed(c);
        if (found == EmergencyParser::kKill) g_blocks.clear();  // as the receive interrupt does
        events |= found;
        rx.push_back(c);
    }
}

std::string take_output() {
    std::string out;
    out.swap(tx);
    return out;
}

void set_switch(uint8_t axis, bool max, int32_t at) { switch_at[axis][max] = at; }
int32_t count(uint8_t axis) { return counts[axis]; }
uint32_t ir_frames_sent() { return ir_frames; }
bool light() { return light_on; }
uint8_t enabled_mask() { return enabled; }
uint32_t steps_taken(uint8_t axis) { return steps[axis]; }

void boot() {
    reset();
    machine::boot(FS("Power-up"));
}

std::string run(const std::string& lines) {
    send(lines);
    // Enough turns for every queued command: each poll runs at most one.
    for (int i = 0; i < 64 || !rx.empty(); ++i) machine::poll();
    return take_output();
}

}  // namespace fake
