// The IR shutter: Nikon ML-L3 frames from the settings' timing table.
//
// Timer4 makes the carrier in hardware: CTC mode, no prescaler, toggling OC4A (D6 =
// PH3) at each match, so OCR4A = F_CPU / (2 * carrier) - 1 (207 for 38.4 kHz gives
// 38.46 kHz). A mark sets OC4A to toggle, a space to clear (see carrier()). Timer5 (CTC, clk/8 = 2 ticks per us) times the marks and
// spaces: its compare interrupt moves to the next duration, and because the hardware
// restarts the count at each match, interrupt latency never adds up along the frame.
#include <avr/interrupt.h>
#include <util/atomic.h>

#include "core/config.h"
#include "core/hal.h"
#include "hw/board.h"
#include "hw/pins.h"

namespace {

constexpr uint16_t kMaxChunkUs = 30000;  // Timer5 at 2 MHz counts at most 32.7 ms

uint16_t table[kShutterMaxEntries];
uint8_t entries;
uint8_t frames_left;
uint8_t index;            // the duration being played
uint32_t gap_us;
bool in_gap;
uint32_t remaining_us;    // of the current duration
volatile bool busy;

// A mark toggles OC4A at every match, starting at once (the count is set just below
// the match). A space switches OC4A to "clear on match" rather than disconnecting it:
// the pin then falls at the next match (within half a carrier period) and stays low,
// whatever level the toggling had left it at. (Disconnected, the datasheet's pin falls
// back to PORTH3, but simavr 1.6 keeps the last level, so a space could read as a mark.)
inline void carrier(bool on) {
    if (on) {
        TCNT4 = OCR4A - 1;
        TCCR4A = _BV(COM4A0);
    } else {
        TCCR4A = _BV(COM4A1);
    }
}

// Loads the next chunk of the current duration into Timer5.
void load_chunk() {
    const uint16_t chunk = remaining_us > kMaxChunkUs ? kMaxChunkUs : static_cast<uint16_t>(remaining_us);
    remaining_us -= chunk;
    OCR5A = static_cast<uint16_t>(chunk * 2 - 1);
}

void finish() {
    TIMSK5 = 0;
    TCCR5B = 0;
    carrier(false);
    busy = false;
}

// Starts duration `index` of the frame (marks at even index).
void begin_entry() {
    carrier((index & 1) == 0);
    remaining_us = table[index];
    load_chunk();
}

}  // namespace

static_assert(IR_PORT_LETTER == 'H' && IR_BIT == 3, "Timer4 drives the carrier on OC4A, which is PH3");

void ir_init() {
    IR_PORT &= ~_BV(IR_BIT);
    IR_DDR |= _BV(IR_BIT);
    OCR4A = 207;
    TCCR4A = _BV(COM4A1);             // OC4A held low until a mark
    TCCR4B = _BV(WGM42) | _BV(CS40);  // CTC on OCR4A, clk/1
    TCCR5A = 0;
    TCCR5B = 0;
}

ISR(TIMER5_COMPA_vect) {
    if (remaining_us) {
        load_chunk();
        return;
    }
    if (in_gap) {
        in_gap = false;
        index = 0;
        begin_entry();
        return;
    }
    if (++index < entries) {
        begin_entry();
        return;
    }
    if (--frames_left == 0) {
        finish();
        return;
    }
    in_gap = true;
    carrier(false);
    remaining_us = gap_us;
    if (!remaining_us) remaining_us = 1;
    load_chunk();
}

void ir_halt() {
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { finish(); }
}

namespace hal {

void ir_start(const uint16_t* durations_us, uint8_t count, uint8_t frames, uint16_t gap_ms,
              uint32_t carrier_hz) {
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        for (uint8_t i = 0; i < count; ++i) table[i] = durations_us[i] ? durations_us[i] : 1;
        entries = count;
        frames_left = frames;
        gap_us = static_cast<uint32_t>(gap_ms) * 1000;
        in_gap = false;
        index = 0;
        uint32_t top = (F_CPU + carrier_hz) / (2 * carrier_hz);  // rounded F_CPU / (2 f)
        OCR4A = static_cast<uint16_t>(top - 1);
        busy = true;
        TCNT5 = 0;
        begin_entry();
        TIFR5 = _BV(OCF5A);
        TIMSK5 = _BV(OCIE5A);
        TCCR5B = _BV(WGM52) | _BV(CS51);  // CTC on OCR5A, clk/8
    }
}

bool ir_busy() { return busy; }

void ir_abort() { ir_halt(); }

}  // namespace hal
