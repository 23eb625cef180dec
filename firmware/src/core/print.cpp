// Host-command code, not time-critical: loop optimisations cost flash here (docs/firmware-protocol.md).
#pragma GCC optimize("no-tree-loop-optimize")
#include "print.h"

#include "hal.h"

void print(FlashStr s) {
    for (const char* p = s.p;; ++p) {
        const char c = flash_char(p);
        if (!c) return;
        hal::serial_put(c);
    }
}

void print(const char* s) {
    while (*s) hal::serial_put(*s++);
}

void print_char(char c) { hal::serial_put(c); }

void println() { hal::serial_put('\n'); }

static void print_unsigned(uint64_t v, uint8_t min_digits) {
    char digits[21];
    uint8_t n = 0;
    do {
        digits[n++] = static_cast<char>('0' + v % 10);
        v /= 10;
    } while (v || n < min_digits);
    while (n) hal::serial_put(digits[--n]);
}

static uint64_t magnitude(int64_t v) {
    return v < 0 ? static_cast<uint64_t>(-(v + 1)) + 1 : static_cast<uint64_t>(v);
}

void print_int(int64_t v) {
    if (v < 0) hal::serial_put('-');
    print_unsigned(magnitude(v), 1);
}

void print_fixed(int64_t v, uint8_t decimals) {
    uint64_t scale = 1;
    for (uint8_t i = 0; i < decimals; ++i) scale *= 10;
    const uint64_t m = magnitude(v);
    if (v < 0) hal::serial_put('-');
    print_unsigned(m / scale, 1);
    if (decimals) {
        hal::serial_put('.');
        print_unsigned(m % scale, decimals);
    }
}

void print_micro(int64_t v) {
    const uint64_t m = magnitude(v);
    if (v < 0) hal::serial_put('-');
    print_unsigned(m / 1000000u, 1);
    uint32_t frac = static_cast<uint32_t>(m % 1000000u);
    if (!frac) return;
    uint8_t digits = 6;
    while (frac % 10 == 0) {
        frac /= 10;
        --digits;
    }
    hal::serial_put('.');
    print_unsigned(frac, digits);
}
