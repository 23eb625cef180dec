#include <doctest/doctest.h>

#include <string>

#include "core/emergency_parser.h"

static int feed_all(const std::string& s) {
    EmergencyParser p;
    int result = EmergencyParser::kNone;
    for (char c : s) result |= p.feed(c);
    return result;
}

TEST_CASE("M112 and M410 are caught as the bytes arrive") {
    CHECK(feed_all("M112\n") == EmergencyParser::kKill);
    CHECK(feed_all("N12 M112*19\n") == EmergencyParser::kKill);
    CHECK(feed_all("  M112 ; now\n") == EmergencyParser::kKill);
    CHECK(feed_all("M410\n") == EmergencyParser::kQuickStop);
    CHECK(feed_all("G1 X1\nM410\n") == EmergencyParser::kQuickStop);
}

TEST_CASE("look-alikes are ignored") {
    CHECK(feed_all("M1120\n") == EmergencyParser::kNone);
    CHECK(feed_all("M11\n") == EmergencyParser::kNone);
    CHECK(feed_all("G1 M112\n") == EmergencyParser::kNone);
    CHECK(feed_all("; M112\n") == EmergencyParser::kNone);
    CHECK(feed_all("M999\n") == EmergencyParser::kNone);
}

TEST_CASE("the kill fires before the line ends") {
    EmergencyParser p;
    int seen = 0;
    for (char c : std::string("M112*")) seen |= p.feed(c);
    CHECK(seen == EmergencyParser::kKill);
}

TEST_CASE("an M410 line is only spotted here: the main loop verifies it before acting") {
    // Spotted, whatever its checksum; machine.cpp's verify_quick_stops() decides.
    CHECK(feed_all("N5 M410*0\n") == EmergencyParser::kQuickStop);
    CHECK(feed_all("M410.5\n") == EmergencyParser::kQuickStop);
}
