#include "emergency_parser.h"

EmergencyParser::Result EmergencyParser::finish() const {
    if (value_ == 112) return kKill;
    if (value_ == 410 || value_ == 108) return kQuickStop;  // both act once verified
    return kNone;
}

EmergencyParser::Result EmergencyParser::feed(char c) {
    const bool digit = c >= '0' && c <= '9';
    if (c == '\n' || c == '\r') {
        const Result r = state_ == kDigits ? finish() : kNone;
        state_ = kLineStart;
        return r;
    }
    switch (state_) {
    case kLineStart:
        if (c == 'N') state_ = kLineNumber;
        else if (c == 'M') state_ = kLetterM;
        else if (c != ' ' && c != '\t') state_ = kSkip;
        break;
    case kLineNumber:
        if (c == ' ' || c == '\t') state_ = kLineStart;
        else if (c == 'M') state_ = kLetterM;
        else if (!digit && c != '-') state_ = kSkip;
        break;
    case kLetterM:
        if (digit) {
            value_ = static_cast<uint16_t>(c - '0');
            state_ = kDigits;
        } else {
            state_ = kSkip;
        }
        break;
    case kDigits:
        if (digit) {
            value_ = value_ >= 1000 ? 10000 : static_cast<uint16_t>(value_ * 10 + (c - '0'));
        } else {
            state_ = kSkip;
            return finish();
        }
        break;
    case kSkip:
        break;
    }
    return kNone;
}
