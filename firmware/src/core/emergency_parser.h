// Spots M112 (kill), M410 (quick stop) and M108 (end a dwell) byte by byte as they arrive, so they work even
// when the command queue is full (Marlin's EMERGENCY_PARSER has the same aim). Only a
// line's first command word counts, after an optional line number: "M112", "N7 M112*cs".
// Pure; the RX interrupt feeds it. The interrupt acts on kKill at once (a kill does not
// wait for a checksum); kQuickStop only tells the main loop that an M410 or M108 line
// is arriving: it acts once that line has verified (machine.cpp, verify_quick_stops).
#pragma once
#include <stdint.h>

class EmergencyParser {
public:
    enum Result : uint8_t { kNone = 0, kKill = 1, kQuickStop = 2 };
    Result feed(char c);
    void reset() { state_ = kLineStart; }

private:
    enum State : uint8_t { kLineStart, kLineNumber, kLetterM, kDigits, kSkip };
    Result finish() const;
    State state_ = kLineStart;
    uint16_t value_ = 0;
};
