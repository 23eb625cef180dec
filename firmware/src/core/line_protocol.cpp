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

static bool is_digit(char c) { return c >= '0' && c <= '9'; }
static bool is_space(char c) { return c == ' ' || c == '\t'; }

// Reads an optionally negative decimal integer at *p; false if none is there.
static bool read_int(const char** p, int32_t* value) {
    const char* s = *p;
    bool negative = false;
    if (*s == '-') {
        negative = true;
        ++s;
    }
    if (!is_digit(*s)) return false;
    int64_t v = 0;
    while (is_digit(*s)) {
        if (v < 10000000000LL) v = v * 10 + (*s - '0');
        ++s;
    }
    if (v > INT32_MAX) v = INT32_MAX;
    *value = static_cast<int32_t>(negative ? -v : v);
    *p = s;
    return true;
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
        int32_t cs = 0;
        const char* after = cs_text;
        if (!read_int(&after, &cs)) return LineStatus::kBadChecksum;
        while (is_space(*after)) ++after;
        if (*after || cs != line_checksum(line, star)) return LineStatus::kBadChecksum;
        const char* q = p + 1;
        int32_t n = 0;
        if (!read_int(&q, &n)) return LineStatus::kBadLineNumber;  // "N;...", "N G1", "N*cs"
        char* rest = const_cast<char*>(q);
        const char* first = rest;
        while (is_space(*first)) ++first;
        *star = 0;
        if (is_m110(first)) {
            // A copy of the M110 just taken (a host resending it after a silence) would
            // answer a plain ok the host takes for its next line's: answer it as the
            // duplicate it is. Nothing but another line can come between, as the host
            // sends its next line only after this one's ok.
            if ((state->recent_mask & kM110Mark) && state->m110_n == n && state->m110_sum == cs)
                return LineStatus::kDuplicate;
            state->m110_n = n;
            state->m110_sum = static_cast<uint8_t>(cs);
            char* cmd = strip_parens(rest);
            m110_number(cmd, &n);
            state->last_n = n;
            state->recent_mask = kM110Mark;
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
            *command = strip_parens(rest);  // may be empty: a numbered line always gets its ok
            return LineStatus::kCommand;
        }
        if (behind < 4 && (state->recent_mask >> slot & 1) && state->recent_sum[slot] == cs)
            return LineStatus::kDuplicate;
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
