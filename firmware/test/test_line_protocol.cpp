#include <doctest/doctest.h>
#include <string.h>

#include <string>

#include "core/line_protocol.h"

namespace {

struct Framed {
    LineStatus status;
    std::string command;
};

// Feeds `text` (one line, terminator included) through the reader and frames it.
Framed frame(const std::string& text, LineState* state) {
    LineReader reader;
    for (char c : text) {
        if (reader.feed(c)) {
            const char* cmd = nullptr;
            const LineStatus s = frame_line(reader.line(), reader.too_long(), state, &cmd);
            return Framed{s, s == LineStatus::kCommand ? std::string(cmd) : std::string()};
        }
    }
    FAIL("no line end in the input");
    return Framed{LineStatus::kEmpty, ""};
}

std::string with_checksum(const std::string& body) {
    return body + "*" + std::to_string(line_checksum(body.data(), body.data() + body.size()));
}

}  // namespace

TEST_CASE("the checksum is the XOR of the bytes before the star") {
    const char* hello = "N0 M110 N0";
    CHECK(line_checksum(hello, hello + strlen(hello)) == 125);  // Marlin's example: N0 M110 N0*125
    const char* printrun = "N-1 M110 N-1";
    CHECK(line_checksum(printrun, printrun + strlen(printrun)) == 125);
}

TEST_CASE("plain lines need no number") {
    LineState st;
    const Framed f = frame("G1 X1\n", &st);
    CHECK(f.status == LineStatus::kCommand);
    CHECK(f.command == "G1 X1");
    CHECK(st.last_n == 0);
}

TEST_CASE("comments are stripped and empty lines ignored") {
    LineState st;
    CHECK(frame("G1 X1 ; go\n", &st).command == "G1 X1");
    CHECK(frame("G1 (why) X2\r", &st).command == "G1  X2");
    CHECK(frame("   \n", &st).status == LineStatus::kEmpty);
    CHECK(frame("; only a comment\n", &st).status == LineStatus::kEmpty);
}

TEST_CASE("numbered lines advance the line number") {
    LineState st;
    st.last_n = 4;
    const Framed f = frame(with_checksum("N5 G1 X1") + "\n", &st);
    CHECK(f.status == LineStatus::kCommand);
    CHECK(f.command == "G1 X1");
    CHECK(st.last_n == 5);
}

TEST_CASE("the checksum covers spaces and comments before the star") {
    LineState st;
    CHECK(frame(with_checksum("N1 G1 X1 ") + "\n", &st).status == LineStatus::kCommand);
    CHECK(frame(with_checksum("N2 G1 (c) X1") + "\n", &st).command == "G1  X1");
    CHECK(st.last_n == 2);
}

TEST_CASE("line errors leave the number alone") {
    LineState st;
    st.last_n = 7;
    CHECK(frame(with_checksum("N9 G1 X1") + "\n", &st).status == LineStatus::kBadLineNumber);
    CHECK(frame("N8 G1 X1*0\n", &st).status == LineStatus::kBadChecksum);
    CHECK(frame("N8 G1 X1*abc\n", &st).status == LineStatus::kBadChecksum);
    CHECK(frame("N8 G1 X1\n", &st).status == LineStatus::kNoChecksum);
    CHECK(frame("G1 X1*12\n", &st).status == LineStatus::kNoLineNumber);
    CHECK(st.last_n == 7);
    CHECK(frame(with_checksum("N8 G1 X1") + "\n", &st).status == LineStatus::kCommand);
    CHECK(st.last_n == 8);
}

TEST_CASE("M110 sets the line number whatever the last one was") {
    LineState st;
    st.last_n = 41;
    CHECK(frame("N0 M110 N0*125\n", &st).status == LineStatus::kCommand);
    CHECK(st.last_n == 0);
    CHECK(frame("N-1 M110 N-1*125\n", &st).status == LineStatus::kCommand);
    CHECK(st.last_n == -1);
    CHECK(frame("M110 N100\n", &st).command == "M110 N100");
    CHECK(st.last_n == 100);
    // M1100 is not M110.
    CHECK(frame(with_checksum("N5 M1100") + "\n", &st).status == LineStatus::kBadLineNumber);
}

TEST_CASE("a copy of the numbered M110 just taken is a duplicate, not a second plain ok") {
    // A host that resends N0 M110 N0 after a silence (a slow board at boot) must not get
    // two plain oks: it would take the second for its next line's and every later reply
    // would belong to the line before.
    LineState st;
    st.last_n = 41;
    CHECK(frame("N0 M110 N0*125\n", &st).status == LineStatus::kCommand);
    CHECK(frame("N0 M110 N0*125\n", &st).status == LineStatus::kDuplicate);
    CHECK(frame("N0 M110 N0*125\n", &st).status == LineStatus::kDuplicate);
    CHECK(st.last_n == 0);
    CHECK(frame(with_checksum("N1 M114") + "\n", &st).status == LineStatus::kCommand);
    // Once another line is taken, an M110 renumbers again, the same text included.
    CHECK(frame("N0 M110 N0*125\n", &st).status == LineStatus::kCommand);
    CHECK(st.last_n == 0);
    // Another M110 (other number or text) is no copy: it runs.
    CHECK(frame(with_checksum("N0 M110 N5") + "\n", &st).status == LineStatus::kCommand);
    CHECK(st.last_n == 5);
    CHECK(frame(with_checksum("N6 G1 X1") + "\n", &st).status == LineStatus::kCommand);
    CHECK(frame(with_checksum("N6 M110 N6") + "\n", &st).status == LineStatus::kCommand);
    CHECK(frame(with_checksum("N6 M110 N6") + "\n", &st).status == LineStatus::kDuplicate);
    // A bare M110 with a number starts afresh: no numbered line before it is a copy.
    CHECK(frame("M110 N6\n", &st).status == LineStatus::kCommand);
    CHECK(frame(with_checksum("N6 M110 N6") + "\n", &st).status == LineStatus::kCommand);
}

TEST_CASE("a line over 96 characters is reported and dropped whole") {
    LineState st;
    CHECK(frame(std::string(96, 'G') + "\n", &st).status == LineStatus::kCommand);
    CHECK(frame(std::string(97, 'G') + "\n", &st).status == LineStatus::kTooLong);
    // A long comment does not count.
    CHECK(frame("M114 ;" + std::string(200, 'c') + "\n", &st).command == "M114");
}

TEST_CASE("the reader starts clean after a too-long line") {
    LineReader reader;
    LineState st;
    for (char c : std::string(120, 'x') + "\n") reader.feed(c);
    CHECK(reader.too_long());
    bool done = false;
    for (char c : std::string("M114\n")) done = reader.feed(c);
    REQUIRE(done);
    CHECK_FALSE(reader.too_long());
    CHECK(std::string(reader.line()) == "M114");
}

TEST_CASE("a line number at the top of the range does not overflow") {
    // Found by the fuzzer: after M110 N<huge> (clamped to INT32_MAX) the check for
    // last + 1 overflowed an int32. Nothing can follow it, and nothing is undefined.
    LineState state;
    CHECK(frame("M110 N99999999999\n", &state).status == LineStatus::kCommand);
    CHECK(state.last_n == INT32_MAX);
    CHECK(frame(with_checksum("N2147483647 G1 X1") + "\n", &state).status == LineStatus::kBadLineNumber);
    CHECK(frame(with_checksum("N-2147483648 G1 X1") + "\n", &state).status == LineStatus::kBadLineNumber);
    CHECK(state.last_n == INT32_MAX);
}

TEST_CASE("a line starting with N is a numbered line, its number well formed or not") {
    LineState st;
    st.last_n = 3;
    // The digit after N damaged into ';': the rest is a comment, "N" is left.
    CHECK(frame("N;4 G1 X1*20\n", &st).status == LineStatus::kNoChecksum);
    CHECK(frame(with_checksum("N G1 X1") + "\n", &st).status == LineStatus::kBadLineNumber);
    CHECK(frame(with_checksum("N") + "\n", &st).status == LineStatus::kBadLineNumber);
    CHECK(frame(with_checksum("N-") + "\n", &st).status == LineStatus::kBadLineNumber);
    CHECK(frame(with_checksum("NX4 G1") + "\n", &st).status == LineStatus::kBadLineNumber);
    CHECK(st.last_n == 3);
}

TEST_CASE("the checksum is checked before the number") {
    LineState st;
    st.last_n = 3;
    // A damaged line's number cannot be trusted: it is a checksum error, whatever it says.
    CHECK(frame("N9 G1 X1*0\n", &st).status == LineStatus::kBadChecksum);
    CHECK(frame("N3 G1 X1*0\n", &st).status == LineStatus::kBadChecksum);
}

TEST_CASE("a numbered line over 96 characters is a damaged line") {
    LineState st;
    CHECK(frame("N1 G1" + std::string(100, ' ') + "*1\n", &st).status == LineStatus::kBadChecksum);
    CHECK(st.last_n == 0);
}

TEST_CASE("one of the last four lines again, same checksum, is a duplicate") {
    LineState st;
    for (int n = 1; n <= 6; ++n)
        REQUIRE(frame(with_checksum("N" + std::to_string(n) + " G1 X" + std::to_string(n)) + "\n", &st).status ==
                LineStatus::kCommand);
    for (int n = 3; n <= 6; ++n)
        CHECK(frame(with_checksum("N" + std::to_string(n) + " G1 X" + std::to_string(n)) + "\n", &st).status ==
              LineStatus::kDuplicate);
    CHECK(frame(with_checksum("N2 G1 X2") + "\n", &st).status == LineStatus::kBadLineNumber);    // too old
    CHECK(frame(with_checksum("N6 G1 X60") + "\n", &st).status == LineStatus::kBadLineNumber);   // other text
    CHECK(st.last_n == 6);
    CHECK(frame(with_checksum("N7 G1 X7") + "\n", &st).status == LineStatus::kCommand);
    // M110 starts afresh: no line before it is a duplicate any more.
    CHECK(frame(with_checksum("N8 M110 N6") + "\n", &st).status == LineStatus::kCommand);
    CHECK(frame(with_checksum("N6 G1 X6") + "\n", &st).status == LineStatus::kBadLineNumber);
    CHECK(frame(with_checksum("N7 G1 X7") + "\n", &st).status == LineStatus::kCommand);
    CHECK(frame(with_checksum("N7 G1 X7") + "\n", &st).status == LineStatus::kDuplicate);
}
