// The few things the portable core asks of the board. The AVR build implements them in
// src/hw/, the native unit tests with a simulated board in test/fake_board.cpp.
#pragma once
#include <stdint.h>

namespace hal {

// Serial transmit (blocks while the transmit ring is full).
void serial_put(char c);
// Serial receive: next byte from the receive ring, or -1 when it is empty.
int serial_get();
// The byte `offset` places after the next one serial_get() would return, without taking
// it; -1 past the last byte received.
int serial_peek(uint8_t offset);
// True (once) if the receive ring overflowed since the last call: bytes were lost.
bool serial_take_overflow();

// Milliseconds since boot (wraps after 49 days; compare with differences).
uint32_t millis();
// Kick the watchdog; called from every wait loop.
void watchdog_kick();

// Events raised in interrupts: the emergency parser (M112 has already stopped motion and
// the shutter; M410 is a line still to verify) and the end-stops.
enum Event : uint8_t { kEventKill = 1, kEventQuickStop = 2, kEventEndstop = 4 };
// Returns and clears the pending events; *endstop_axis gets the axis that hit.
uint8_t take_events(uint8_t* endstop_axis);

// Motion: the step interrupt consumes the planner's blocks on its own.
void stepper_wake();                  // start stepping if blocks wait and it is idle
bool stepper_busy();                  // a block is being stepped or waits
void stepper_quick_stop();            // stop at once and drop every block
void stepper_counts(int32_t out[4]);  // live step counts
void stepper_set_counts(const int32_t in[4]);
void steppers_enable(uint8_t axis_mask, bool on);
// Homing: while set, the watched switch stops the block instead of raising kEventEndstop,
// and stepper_homing_hit() tells whether it did.
void stepper_set_homing(bool on);
bool stepper_homing_hit();

// End-stops: bit (2 * axis + (max ? 1 : 0)) set when that switch is triggered.
uint8_t endstops_triggered();

// IR shutter: plays durations_us (marks at even index) `frames` times, `gap_ms` apart,
// on a carrier of carrier_hz. Returns at once; ir_busy() is true until it is done.
void ir_start(const uint16_t* durations_us, uint8_t count, uint8_t frames, uint16_t gap_ms,
              uint32_t carrier_hz);
bool ir_busy();
void ir_abort();

void light_set(bool on);

void eeprom_read(uint16_t address, void* data, uint16_t size);
void eeprom_write(uint16_t address, const void* data, uint16_t size);

}  // namespace hal
