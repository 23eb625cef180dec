// Host-command code, not time-critical: loop optimisations cost flash here (docs/firmware-protocol.md).
#pragma GCC optimize("no-tree-loop-optimize")
#include "gcode.h"

static bool is_digit(char c) { return c >= '0' && c <= '9'; }
static bool is_upper(char c) { return c >= 'A' && c <= 'Z'; }
static bool is_space(char c) { return c == ' ' || c == '\t'; }

bool parse_micro(const char* text, uint8_t len, int64_t* micro) {
    uint8_t i = 0;
    bool negative = false;
    if (i < len && (text[i] == '-' || text[i] == '+')) {
        negative = text[i] == '-';
        ++i;
    }
    int64_t value = 0;
    uint8_t int_digits = 0, frac_digits = 0;
    while (i < len && is_digit(text[i])) {
        if (value > kMaxMicro / 10) return false;
        value = value * 10 + (text[i] - '0');
        ++int_digits;
        ++i;
    }
    if (value > kMaxMicro / 1000000) return false;
    value *= 1000000;
    if (i < len && text[i] == '.') {
        ++i;
        int64_t place = 100000;
        while (i < len && is_digit(text[i])) {
            if (frac_digits < 6) value += (text[i] - '0') * place;
            place /= 10;
            ++frac_digits;
            ++i;
        }
    }
    if (i != len || (int_digits == 0 && frac_digits == 0)) return false;
    *micro = negative ? -value : value;
    return true;
}

ParseResult parse_gcode(const char* line, GcodeCommand* out) {
    ParseResult result{ParseStatus::kOk, 0, nullptr, 0};
    for (GcodeWord& w : out->words) w = GcodeWord{false, false, 0, nullptr, 0};
    out->letter = 0;
    out->code = 0;

    const char* p = line;
    while (is_space(*p)) ++p;
    if ((*p != 'G' && *p != 'M') || !is_digit(p[1])) {
        result.status = ParseStatus::kNotACommand;
        return result;
    }
    out->letter = *p++;
    int32_t code = 0;
    while (is_digit(*p)) {
        if (code > 99999) {
            result.status = ParseStatus::kNotACommand;
            return result;
        }
        code = code * 10 + (*p++ - '0');
    }
    // The command number must end the word (M114X is fine, M11.4 is not a command).
    if (*p && !is_space(*p) && !is_upper(*p)) {
        result.status = ParseStatus::kNotACommand;
        return result;
    }
    out->code = code;

    while (*p) {
        if (is_space(*p)) {
            ++p;
            continue;
        }
        const char letter = *p;
        const char* start = ++p;
        if (!is_upper(letter)) {
            // A stray character where a word should begin: report it as the word's text.
            const char* end = start - 1;
            while (*end && !is_space(*end)) ++end;
            result = ParseResult{ParseStatus::kBadWord, letter, start - 1,
                                 static_cast<uint8_t>(end - (start - 1))};
            return result;
        }
        // The value runs to a space or to a capital letter that follows a digit or point.
        const char* end = start;
        while (*end && !is_space(*end)) {
            if (is_upper(*end) && end > start && (is_digit(end[-1]) || end[-1] == '.')) break;
            if (is_upper(*end) && end == start) break;
            ++end;
        }
        GcodeWord& w = out->words[letter - 'A'];
        w.present = true;
        w.text = start;
        w.text_len = static_cast<uint8_t>(end - start);
        w.has_value = end > start;
        w.micro = 0;
        if (w.has_value && !parse_micro(start, w.text_len, &w.micro)) {
            const char* bad_end = end;
            while (*bad_end && !is_space(*bad_end)) ++bad_end;
            result = ParseResult{ParseStatus::kBadNumber, letter, start,
                                 static_cast<uint8_t>(bad_end - start)};
            return result;
        }
        p = end;
    }
    return result;
}
