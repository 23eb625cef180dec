// The serial line protocol (Marlin's): framing, comments, line numbers, checksums.
//
// LineReader collects bytes into lines: a line ends at '\n' or '\r', a ';'
// comment runs to the end of the line, and at most kMaxLine characters are kept.
// frame_line() then checks the optional "N<n> ... *<cs>" envelope against the last line
// number, strips "( )" comments and returns the bare command. Both are pure and tested
// natively. The rules are in docs/firmware-protocol.md ("Line protocol").
#pragma once
#include <stdint.h>

constexpr uint8_t kMaxLine = 96;

class LineReader {
public:
    // Feeds one received byte; true when a line is complete (see line(), too_long()).
    bool feed(char c);
    char* line() { return buf_; }
    bool too_long() const { return too_long_done_; }
    // Some bytes of a line have come and its end has not.
    bool partial() const { return len_ || comment_ || too_long_; }
    void reset() { len_ = 0; comment_ = false; too_long_ = false; }

private:
    char buf_[kMaxLine + 1] = {};
    uint8_t len_ = 0;
    bool comment_ = false;
    bool too_long_ = false;
    bool too_long_done_ = false;
};

enum class LineStatus : uint8_t {
    kEmpty,            // nothing but spaces and comments: ignored, no reply
    kCommand,          // *command is the bare command
    kDuplicate,        // a numbered line already received again: answered, not run
    kTooLong,          // a plain line over kMaxLine: refused (a numbered one: kBadChecksum)
    kBadLineNumber,    // Error:Line Number is not Last Line Number+1, Last Line: n
    kBadChecksum,      // Error:checksum mismatch, Last Line: n
    kNoChecksum,       // Error:No Checksum with line number, Last Line: n
    kNoLineNumber,     // Error:No Line Number with checksum, Last Line: n
    kBeyondResend,     // a resend is asked for and this line's number is past it: the
                       // host sent it before it saw the Resend. The line-number error,
                       // and ok, without a second Resend
};

struct LineState {
    int32_t last_n = 0;       // the last accepted line number (M110 sets it)
    // The checksums of the last four accepted numbered lines (slot n & 3) and which
    // slots hold one: a line that comes again, same number and checksum, is a duplicate.
    uint8_t recent_sum[4] = {};
    uint8_t recent_mask = 0;
    // The last accepted line was a numbered M110 (bit 0x10 of recent_mask; its number
    // and checksum below): a copy of it that comes again is a duplicate, not run again.
    int32_t m110_n = 0;
    uint8_t m110_sum = 0;
    // The check numbered lines carry: false the XOR (Marlin's), true a CRC-32. A numbered
    // M110 may carry either, and its own check chooses the one for the lines after it.
    bool crc = false;
    // A Resend is asked for (set by the caller when it asks): until line last + 1 or an
    // M110 is accepted, valid lines numbered past it are kBeyondResend.
    bool resend_asked = false;
};

// Frames one line from LineReader (modified in place). On kCommand, *command points
// into `line`. Updates state.last_n for accepted numbered lines and for M110.
// A line whose first character (after spaces) is 'N' is a numbered line: its checksum is
// checked first (nothing in a damaged line can be trusted, its number included), then
// its number: last + 1 is accepted; one of the last four accepted lines, with the same
// checksum, is kDuplicate; anything else, a malformed number included, kBadLineNumber.
// A numbered M110 is accepted at any number, except a copy of the M110 accepted last
// (same number and checksum, nothing accepted since): that is kDuplicate too. The check
// of other numbered lines is the one in force (state->crc); an M110 may carry either.
LineStatus frame_line(char* line, bool too_long, LineState* state, const char** command);

// XOR of the bytes in [begin, end): the checksum hosts append after '*'.
uint8_t line_checksum(const char* begin, const char* end);
// CRC-32 of the bytes in [begin, end) (IEEE 802.3, reflected, as zlib's crc32): the
// stronger check a host asks for by sending its M110 with it (docs/firmware-protocol.md).
uint32_t line_crc32(const char* begin, const char* end);

// Takes back the numbered line frame_line() accepted last (it did not parse): the same
// number is expected again, and a copy of it is no duplicate.
void take_back(LineState* state);
