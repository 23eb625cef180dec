// Host-command code, not time-critical: loop optimisations cost flash here (docs/firmware-protocol.md).
#pragma GCC optimize("no-tree-loop-optimize")
#include "line_protocol.h"

bool LineReader::feed(char c) {
    if (c == '\n' || c == '\r') {
        buf_[len_] = 0;
        too_long_done_ = too_long_;
        len_ = 0;
        comment_ = false;
        too_long_ = false;
        return true;
    }
    if (comment_ || too_long_ || c == 0) return false;
    if (c == ';') {
        comment_ = true;
        return false;
    }
    if (len_ >= kMaxLine) {
        too_long_ = true;
        return false;
    }
    buf_[len_++] = c;
    return false;
}

uint8_t line_checksum(const char* begin, const char* end) {
    uint8_t cs = 0;
    while (begin < end) cs ^= static_cast<uint8_t>(*begin++);
    return cs;
}

uint32_t line_crc32(const char* begin, const char* end) {
    uint32_t crc = 0xFFFFFFFFUL;
    while (begin < end) {
        crc ^= static_cast<uint8_t>(*begin++);
        for (uint8_t bit = 0; bit < 8; ++bit) {
            const bool low = crc & 1;
            crc >>= 1;
            if (low) crc ^= 0xEDB88320UL;
        }
    }
    return ~crc;
}

void take_back(LineState* state) {
    state->recent_mask &= static_cast<uint8_t>(~(1 << (state->last_n & 3)));
    --state->last_n;
}

static bool is_digit(char c) { return c >= '0' && c <= '9'; }
static bool is_space(char c) { return c == ' ' || c == '\t'; }

// Reads decimal digits at *p into *value, saturating at 2^32 - 1; returns how many.
static uint8_t read_digits(const char** p, uint32_t* value) {
    const char* s = *p;
    uint32_t v = 0;
    uint8_t digits = 0;
    while (is_digit(*s)) {
        const uint8_t d = static_cast<uint8_t>(*s++ - '0');
        v = v > 429496729UL || (v == 429496729UL && d > 5) ? 0xFFFFFFFFUL : v * 10 + d;
        if (digits < 255) ++digits;
    }
    *p = s;
    *value = v;
    return digits;
}

// Reads an optionally negative decimal integer at *p (saturating at INT32_MAX in
// magnitude); false if none is there.
static bool read_int(const char** p, int32_t* value) {
    const char* s = *p;
    const bool negative = *s == '-';
    if (negative) ++s;
    uint32_t v = 0;
    if (!read_digits(&s, &v)) return false;
    if (v > INT32_MAX) v = INT32_MAX;
    *value = negative ? -static_cast<int32_t>(v) : static_cast<int32_t>(v);
    *p = s;
    return true;
}

// Reads the check after '*': decimal digits only, at most 10 (a CRC-32 is 4294967295).
static bool read_check(const char** p, uint32_t* value) {
    const uint8_t digits = read_digits(p, value);
    return digits && digits <= 10;
}

// Removes "( )" comments in place (an unclosed one runs to the end) and trims spaces.
static char* strip_parens(char* s) {
    char* out = s;
    bool inside = false;
    for (char* in = s; *in; ++in) {
        if (inside) {
            if (*in == ')') inside = false;
        } else if (*in == '(') {
            inside = true;
        } else {
            *out++ = *in;
        }
    }
    *out = 0;
    while (out > s && is_space(out[-1])) *--out = 0;
    while (is_space(*s)) ++s;
    return s;
}

// recent_mask's bit for "the last accepted line was a numbered M110".
constexpr uint8_t kM110Mark = 0x10;

// True if the command is M110 (not M1100): M110 sets the line number.
static bool is_m110(const char* cmd) {
    return cmd[0] == 'M' && cmd[1] == '1' && cmd[2] == '1' && cmd[3] == '0' && !is_digit(cmd[4]);
}

// The value of the first N word after the command word, if any.
static bool m110_number(const char* cmd, int32_t* n) {
    for (const char* p = cmd + 4; *p; ++p) {
        if (*p == 'N') {
            const char* q = p + 1;
            return read_int(&q, n);
        }
    }
    return false;
}

LineStatus frame_line(char* line, bool too_long, LineState* state, const char** command) {
    char* p = line;
    while (is_space(*p)) ++p;

    char* star = nullptr;
    for (char* q = line; *q; ++q) {
        if (*q == '*') star = q;
    }

    if (*p == 'N') {
        // Its checksum lies past the cut: a numbered line too long is a damaged line.
        if (too_long) return LineStatus::kBadChecksum;
        if (!star) return LineStatus::kNoChecksum;
        const char* cs_text = star + 1;
        while (is_space(*cs_text)) ++cs_text;
        uint32_t cs = 0;
        const char* after = cs_text;
        if (!read_check(&after, &cs)) return LineStatus::kBadChecksum;
        while (is_space(*after)) ++after;
        if (*after) return LineStatus::kBadChecksum;
        const bool xor_ok = cs == line_checksum(line, star);
        const char* q = p + 1;
        int32_t n = 0;
        const bool number_ok = read_int(&q, &n);  // not "N;...", "N G1", "N*cs"
        char* rest = const_cast<char*>(q);
        const char* first = rest;
        while (is_space(*first)) ++first;
        const bool m110 = number_ok && is_m110(first);
        // The CRC only where it can count: a host that never asked for it pays nothing.
        const bool crc_ok = (state->crc || m110) && cs == line_crc32(line, star);
        if (m110 ? !(xor_ok || crc_ok) : !(state->crc ? crc_ok : xor_ok)) return LineStatus::kBadChecksum;
        if (!number_ok) return LineStatus::kBadLineNumber;
        *star = 0;
        if (m110) {
            // A copy of the M110 just taken (a host resending it after a silence) would
            // answer a plain ok the host takes for its next line's: answer it as the
            // duplicate it is. Nothing but another line can come between, as the host
            // sends its next line only after this one's ok.
            if ((state->recent_mask & kM110Mark) && state->m110_n == n &&
                state->m110_sum == static_cast<uint8_t>(cs))
                return LineStatus::kDuplicate;
            state->m110_n = n;
            state->m110_sum = static_cast<uint8_t>(cs);
            state->crc = crc_ok;
            char* cmd = strip_parens(rest);
            m110_number(cmd, &n);
            state->last_n = n;
            state->recent_mask = kM110Mark;
            state->resend_asked = false;
            *command = cmd;
            return LineStatus::kCommand;
        }
        // Unsigned, so nothing overflows; after M110 N2147483647 no number follows.
        const uint32_t behind = static_cast<uint32_t>(state->last_n) - static_cast<uint32_t>(n);
        const uint8_t slot = static_cast<uint8_t>(n) & 3;
        if (behind == UINT32_MAX && state->last_n != INT32_MAX) {
            state->last_n = n;
            state->recent_sum[slot] = static_cast<uint8_t>(cs);
            state->recent_mask = static_cast<uint8_t>((state->recent_mask & 0x0F) | (1 << slot));
            state->resend_asked = false;
            *command = strip_parens(rest);  // may be empty: a numbered line always gets its ok
            return LineStatus::kCommand;
        }
        if (behind < 4 && (state->recent_mask >> slot & 1) && state->recent_sum[slot] == static_cast<uint8_t>(cs))
            return LineStatus::kDuplicate;
        if (state->resend_asked && static_cast<int32_t>(behind) < 0) return LineStatus::kBeyondResend;
        return LineStatus::kBadLineNumber;
    }
    if (too_long) return LineStatus::kTooLong;
    if (star) return LineStatus::kNoLineNumber;
    char* cmd = strip_parens(p);
    if (!*cmd) return LineStatus::kEmpty;
    int32_t n = 0;
    if (is_m110(cmd) && m110_number(cmd, &n)) {
        state->last_n = n;
        state->recent_mask = 0;
    }
    *command = cmd;
    return LineStatus::kCommand;
}
