// Interrupt-raised events, the light MOSFET, EEPROM and the watchdog.
#include <avr/eeprom.h>
#include <avr/wdt.h>
#include <util/atomic.h>

#include "core/hal.h"
#include "hw/board.h"
#include "hw/pins.h"

namespace {
volatile uint8_t events;
volatile uint8_t endstop_axis;
}  // namespace

void board_io_init() {
    LIGHT_PORT &= ~_BV(LIGHT_BIT);
    LIGHT_DDR |= _BV(LIGHT_BIT);
}

void board_emergency(uint8_t event) {
    if (event == hal::kEventKill) {
        stepper_halt();
        ir_halt();
    }
    events |= event;
}

void board_raise_endstop(uint8_t axis) {
    endstop_axis = axis;
    events |= hal::kEventEndstop;
}

bool board_events_pending() { return events != 0; }

namespace hal {

uint8_t take_events(uint8_t* axis) {
    uint8_t e;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        e = events;
        events = 0;
        *axis = endstop_axis;
    }
    return e;
}

void watchdog_kick() { wdt_reset(); }

// PORTH also holds the IR LED (PH3, driven by Timer4's OC4A). PORTH sits above the
// SBI/CBI range, so a bit write is a read-modify-write: done with interrupts off, and
// with PH3's latch written low (its idle level: OC4A drives the pin, the latch is never
// meant to be high). Copying back a latch bit that read high would, in simavr 1.6 (which
// re-drives every output pin from its latch on any PORTH write), put a short pulse on
// the IR LED that the camera could take for a frame.
void light_set(bool on) {
    static_assert(&LIGHT_PORT == &IR_PORT, "light and IR share PORTH");
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        const uint8_t rest = LIGHT_PORT & static_cast<uint8_t>(~(_BV(LIGHT_BIT) | _BV(IR_BIT)));
        LIGHT_PORT = on ? static_cast<uint8_t>(rest | _BV(LIGHT_BIT)) : rest;
    }
}

void eeprom_read(uint16_t address, void* data, uint16_t size) {
    eeprom_read_block(data, reinterpret_cast<const void*>(address), size);
}

void eeprom_write(uint16_t address, const void* data, uint16_t size) {
    // update: only changed bytes are written, sparing EEPROM wear.
    eeprom_update_block(data, reinterpret_cast<void*>(address), size);
}

}  // namespace hal
