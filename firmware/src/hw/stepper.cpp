// The step interrupt: Timer1 in CTC mode, prescaler 8 (2 MHz), firing at the block's
// tick rate (4 to 40 kHz, chosen by the planner). Each tick adds the block's rate to a
// phase accumulator; a carry is one step of the dominant axis, and Bresenham decides
// which other axes step with it. The rate ramps by a constant per tick, so the
// trapezoid needs no division here: the planner did the dividing. Pins are toggled
// through the PINx registers (one atomic write per port) and the end-stops in the
// direction of motion are checked per step.
#include <avr/interrupt.h>
#include <util/atomic.h>

#include "core/hal.h"
#include "core/planner.h"
#include "core/rig_defaults.h"
#include "hw/board.h"
#include "hw/pins.h"

namespace {

// What the interrupt works from, copied from the block when it starts.
struct Run {
    Block* block;
    uint32_t phase;
    uint32_t rate;
    uint32_t done;      // step events so far
    int32_t error[kAxes];
    int8_t dir[kAxes];  // +1 / -1 added to the count per step
    uint8_t watch_e, watch_j, watch_d;  // end-stop bits to watch on X's, Y's and A's switch port
};

Run run;
volatile int32_t counts[kAxes];
volatile bool running;
volatile bool homing;
volatile bool homing_hit;

// A switch reads "triggered" when its pin is low for an active-low switch.
constexpr uint8_t active_xor(uint8_t axis, uint8_t bit_min, uint8_t bit_max) {
    return rig_defaults::kEndstopActiveLow[axis] ? static_cast<uint8_t>(_BV(bit_min) | _BV(bit_max)) : 0;
}
// The interrupt reads each axis's two switches with one port read, steps X and Y with
// one write, and sets up each port's pins together: the pin map must keep them so.
static_assert(X_MIN_PORT_LETTER == X_MAX_PORT_LETTER && Y_MIN_PORT_LETTER == Y_MAX_PORT_LETTER &&
              A_MIN_PORT_LETTER == A_MAX_PORT_LETTER, "an axis's switches share a port");
static_assert(X_STEP_PORT_LETTER == Y_STEP_PORT_LETTER && X_DIR_PORT_LETTER == X_STEP_PORT_LETTER &&
              Y_DIR_PORT_LETTER == X_STEP_PORT_LETTER && Y_EN_PORT_LETTER == X_STEP_PORT_LETTER &&
              Z_DIR_PORT_LETTER == Z_STEP_PORT_LETTER && A_DIR_PORT_LETTER == A_STEP_PORT_LETTER &&
              A_EN_PORT_LETTER == A_STEP_PORT_LETTER, "pins set up together share a port");
static_assert(TIMER1_COMPA_vect_num == kStepIsrVector, "the simavr profiler measures this vector");
constexpr uint8_t kXorE = active_xor(0, X_MIN_BIT, X_MAX_BIT);
constexpr uint8_t kXorJ = active_xor(1, Y_MIN_BIT, Y_MAX_BIT);
constexpr uint8_t kXorD = active_xor(3, A_MIN_BIT, A_MAX_BIT);

// DIR high = towards higher counts (Marlin's convention), unless the rig inverts it.
inline void set_dir(volatile uint8_t& port, uint8_t bit, bool negative, bool invert) {
    if (negative == invert) port |= _BV(bit);
    else port &= ~_BV(bit);
}

void start_block(Block* b) {
    run.block = b;
    // Called right after a compare match, so the count is far below any new top.
    OCR1A = b->timer_top;
    run.phase = 0;
    run.rate = b->initial_rate;
    run.done = 0;
    const int32_t half = static_cast<int32_t>(b->events >> 1);
    for (uint8_t i = 0; i < kAxes; ++i) {
        run.error[i] = -half;
        run.dir[i] = (b->negative >> i) & 1 ? -1 : 1;
    }
    set_dir(X_DIR_PORT, X_DIR_BIT, b->negative & 1, rig_defaults::kInvertDir[0]);
    set_dir(Y_DIR_PORT, Y_DIR_BIT, b->negative & 2, rig_defaults::kInvertDir[1]);
    set_dir(Z_DIR_PORT, Z_DIR_BIT, b->negative & 4, rig_defaults::kInvertDir[2]);
    set_dir(A_DIR_PORT, A_DIR_BIT, b->negative & 8, rig_defaults::kInvertDir[3]);
    // Watch the switch each moving axis is heading for.
    run.watch_e = run.watch_j = run.watch_d = 0;
    if (b->moving & 1) run.watch_e = _BV((b->negative & 1) ? X_MIN_BIT : X_MAX_BIT);
    if (b->moving & 2) run.watch_j = _BV((b->negative & 2) ? Y_MIN_BIT : Y_MAX_BIT);
    if (b->moving & 8) run.watch_d = _BV((b->negative & 8) ? A_MIN_BIT : A_MAX_BIT);
    if (!rig_defaults::kHasEndstop[0]) run.watch_e = 0;
    if (!rig_defaults::kHasEndstop[1]) run.watch_j = 0;
    if (!rig_defaults::kHasEndstop[3]) run.watch_d = 0;
}

void stop_timer() {
    TIMSK1 &= ~_BV(OCIE1A);
    running = false;
    run.block = nullptr;
}

// Ends the current block and starts the next one, or stops.
void next_block() {
    g_blocks.pop();
    Block* b = g_blocks.current();
    if (b) start_block(b);
    else stop_timer();
}

}  // namespace

void stepper_init() {
    X_STEP_DDR |= _BV(X_STEP_BIT) | _BV(X_DIR_BIT) | _BV(Y_STEP_BIT) | _BV(Y_DIR_BIT) | _BV(Y_EN_BIT);
    X_EN_DDR |= _BV(X_EN_BIT);
    Z_STEP_DDR |= _BV(Z_STEP_BIT) | _BV(Z_DIR_BIT);
    Z_EN_DDR |= _BV(Z_EN_BIT);
    A_STEP_DDR |= _BV(A_STEP_BIT) | _BV(A_DIR_BIT) | _BV(A_EN_BIT);
    hal::steppers_enable(0x0F, false);
    // Switch inputs with pull-ups.
    X_MIN_DDR &= ~(_BV(X_MIN_BIT) | _BV(X_MAX_BIT));
    X_MIN_PORT |= _BV(X_MIN_BIT) | _BV(X_MAX_BIT);
    Y_MIN_DDR &= ~(_BV(Y_MIN_BIT) | _BV(Y_MAX_BIT));
    Y_MIN_PORT |= _BV(Y_MIN_BIT) | _BV(Y_MAX_BIT);
    A_MIN_DDR &= ~(_BV(A_MIN_BIT) | _BV(A_MAX_BIT));
    A_MIN_PORT |= _BV(A_MIN_BIT) | _BV(A_MAX_BIT);
    TCCR1A = 0;
    TCCR1B = _BV(WGM12) | _BV(CS11);  // CTC on OCR1A, clk/8
    OCR1A = F_CPU / 8 / kStepTickHz - 1;
}

ISR(TIMER1_COMPA_vect) {
    Block* b = run.block;
    if (!b) {
        b = g_blocks.current();
        if (!b) {
            stop_timer();
            return;
        }
        start_block(b);
    }
    // Trapezoid: ramp up until accelerate_until, hold, ramp down after decelerate_after.
    const uint32_t done = run.done;
    if (done < b->accelerate_until) {
        const uint32_t r = run.rate + b->accel;
        run.rate = (r > b->nominal_rate || r < run.rate) ? b->nominal_rate : r;
    } else if (done >= b->decelerate_after) {
        const uint32_t r = run.rate - b->accel;
        run.rate = (r < b->initial_rate || r > run.rate) ? b->initial_rate : r;
    }
    const uint32_t before = run.phase;
    run.phase = before + run.rate;
    if (run.phase >= before) return;  // no carry: no step this tick

    // One step event: Bresenham over the four axes.
    const int32_t events = static_cast<int32_t>(b->events);
    uint8_t f = 0, l = 0, a = 0;
    uint8_t stepped = 0;
    if ((run.error[0] += static_cast<int32_t>(b->steps[0])) > 0) {
        run.error[0] -= events;
        f |= _BV(X_STEP_BIT);
        stepped |= 1;
    }
    if ((run.error[1] += static_cast<int32_t>(b->steps[1])) > 0) {
        run.error[1] -= events;
        f |= _BV(Y_STEP_BIT);
        stepped |= 2;
    }
    if ((run.error[2] += static_cast<int32_t>(b->steps[2])) > 0) {
        run.error[2] -= events;
        l = _BV(Z_STEP_BIT);
        stepped |= 4;
    }
    if ((run.error[3] += static_cast<int32_t>(b->steps[3])) > 0) {
        run.error[3] -= events;
        a = _BV(A_STEP_BIT);
        stepped |= 8;
    }
    // Rising edges (writing 1 to PINx toggles the pin)...
    X_STEP_PIN = f;
    Z_STEP_PIN = l;
    A_STEP_PIN = a;
    // ... held while the counts update (well over the A4988's 1 us minimum) ...
    if (stepped & 1) counts[0] += run.dir[0];
    if (stepped & 2) counts[1] += run.dir[1];
    if (stepped & 4) counts[2] += run.dir[2];
    if (stepped & 8) counts[3] += run.dir[3];
    const uint8_t hit_e = (X_MIN_PIN ^ kXorE) & run.watch_e;
    const uint8_t hit_j = (Y_MIN_PIN ^ kXorJ) & run.watch_j;
    const uint8_t hit_d = (A_MIN_PIN ^ kXorD) & run.watch_d;
    // ... then falling edges.
    X_STEP_PIN = f;
    Z_STEP_PIN = l;
    A_STEP_PIN = a;

    if (hit_e | hit_j | hit_d) {
        if (homing && b->homing) {
            homing_hit = true;
            next_block();
        } else {
            stepper_halt();
            board_raise_endstop(hit_e ? 0 : hit_j ? 1 : 3);
        }
        return;
    }
    run.done = done + 1;
    if (run.done >= b->events) next_block();
}

void stepper_halt() {
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        stop_timer();
        g_blocks.clear();
    }
}

namespace hal {

void stepper_wake() {
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        if (!running && !g_blocks.empty() && !board_events_pending()) {
            running = true;
            OCR1A = g_blocks.current()->timer_top;
            TCNT1 = 0;
            TIFR1 = _BV(OCF1A);
            TIMSK1 |= _BV(OCIE1A);
        }
    }
}

bool stepper_busy() { return running || !g_blocks.empty(); }

void stepper_quick_stop() { stepper_halt(); }

void stepper_counts(int32_t out[kAxes]) {
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        for (uint8_t i = 0; i < kAxes; ++i) out[i] = counts[i];
    }
}

void stepper_set_counts(const int32_t in[kAxes]) {
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        for (uint8_t i = 0; i < kAxes; ++i) counts[i] = in[i];
    }
}

void steppers_enable(uint8_t mask, bool on) {
    // A4988 enable is active low. Atomic: the step interrupt writes these ports too.
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        if (mask & 1) { if (on) X_EN_PORT &= ~_BV(X_EN_BIT); else X_EN_PORT |= _BV(X_EN_BIT); }
        if (mask & 2) { if (on) Y_EN_PORT &= ~_BV(Y_EN_BIT); else Y_EN_PORT |= _BV(Y_EN_BIT); }
        if (mask & 4) { if (on) Z_EN_PORT &= ~_BV(Z_EN_BIT); else Z_EN_PORT |= _BV(Z_EN_BIT); }
        if (mask & 8) { if (on) A_EN_PORT &= ~_BV(A_EN_BIT); else A_EN_PORT |= _BV(A_EN_BIT); }
    }
}

void stepper_set_homing(bool on) {
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        homing = on;
        if (on) homing_hit = false;
    }
}

bool stepper_homing_hit() { return homing_hit; }

uint8_t endstops_triggered() {
    uint8_t bits = 0;
    const uint8_t e = X_MIN_PIN ^ kXorE, j = Y_MIN_PIN ^ kXorJ, d = A_MIN_PIN ^ kXorD;
    if (rig_defaults::kHasEndstop[0]) {
        if (e & _BV(X_MIN_BIT)) bits |= 1 << 0;
        if (e & _BV(X_MAX_BIT)) bits |= 1 << 1;
    }
    if (rig_defaults::kHasEndstop[1]) {
        if (j & _BV(Y_MIN_BIT)) bits |= 1 << 2;
        if (j & _BV(Y_MAX_BIT)) bits |= 1 << 3;
    }
    if (rig_defaults::kHasEndstop[3]) {
        if (d & _BV(A_MIN_BIT)) bits |= 1 << 6;
        if (d & _BV(A_MAX_BIT)) bits |= 1 << 7;
    }
    return bits;
}

}  // namespace hal
