// UART0 at 115200 baud: interrupt-driven receive and transmit rings.
//
// Transmit runs from the UDRE interrupt rather than by polling: simavr 1.6 stops
// raising UDRE0 for polled writes once the transmitter has been re-enabled. The
// receive interrupt also feeds the emergency parser, so M112 (at once) and M410 (once
// its line has verified) act even while the command queue is full and the main loop is
// not reading. The ring is never flushed: a line error costs only the damaged line.
#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "hw/board.h"
#include "core/emergency_parser.h"
#include "core/hal.h"

namespace {

constexpr uint8_t kRxSize = 128;  // Marlin's RX_BUFFER_SIZE on AVR
constexpr uint8_t kTxSize = 128;
static_assert((kRxSize & (kRxSize - 1)) == 0 && (kTxSize & (kTxSize - 1)) == 0, "powers of two");

volatile uint8_t rx_buf[kRxSize];
volatile uint8_t rx_head, rx_tail;
volatile bool rx_overflow;
volatile uint8_t tx_buf[kTxSize];
volatile uint8_t tx_head, tx_tail;
EmergencyParser emergency;

}  // namespace

void serial_init() {
    UBRR0 = 16;  // U2X: 16 MHz / (8 * 17) = 117647 baud, 2.1 % off 115200 (as the Arduino core)
    UCSR0A = _BV(U2X0);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

ISR(USART0_RX_vect) {
    const uint8_t c = UDR0;
    const uint8_t found = emergency.feed(static_cast<char>(c));
    if (found) board_emergency(found == EmergencyParser::kKill ? hal::kEventKill : hal::kEventQuickStop);
    const uint8_t next = (rx_head + 1) & (kRxSize - 1);
    if (next == rx_tail) {
        rx_overflow = true;
        return;
    }
    rx_buf[rx_head] = c;
    rx_head = next;
}

ISR(USART0_UDRE_vect) {
    if (tx_head == tx_tail) {
        UCSR0B &= ~_BV(UDRIE0);
        return;
    }
    UDR0 = tx_buf[tx_tail];
    tx_tail = (tx_tail + 1) & (kTxSize - 1);
}

namespace hal {

void serial_put(char c) {
    const uint8_t next = (tx_head + 1) & (kTxSize - 1);
    while (next == tx_tail) {
        // Full: wait for the UDRE interrupt to drain it. Should interrupts be off, feed
        // the data register by hand so a report never deadlocks.
        if (!(SREG & _BV(SREG_I)) && (UCSR0A & _BV(UDRE0))) {
            UDR0 = tx_buf[tx_tail];
            tx_tail = (tx_tail + 1) & (kTxSize - 1);
        }
    }
    tx_buf[tx_head] = static_cast<uint8_t>(c);
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        tx_head = next;
        UCSR0B |= _BV(UDRIE0);
    }
}

int serial_peek(uint8_t offset) {
    const uint8_t head = rx_head;
    const uint8_t at = (rx_tail + offset) & (kRxSize - 1);
    if (offset >= ((head - rx_tail) & (kRxSize - 1))) return -1;
    return rx_buf[at];
}

int serial_get() {
    if (rx_head == rx_tail) return -1;
    const uint8_t c = rx_buf[rx_tail];
    rx_tail = (rx_tail + 1) & (kRxSize - 1);
    return c;
}

bool serial_take_overflow() {
    if (!rx_overflow) return false;
    rx_overflow = false;
    return true;
}

}  // namespace hal
