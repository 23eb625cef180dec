// The whole G-code machine on the simulated board: what a host sees on the wire.
#include <doctest/doctest.h>
#include <string.h>

#include <initializer_list>
#include <string>

#include "core/line_protocol.h"
#include "core/machine.h"
#include "fake_board.h"

namespace {

std::string numbered(int n, const std::string& cmd) {
    const std::string body = "N" + std::to_string(n) + " " + cmd;
    return body + "*" + std::to_string(line_checksum(body.data(), body.data() + body.size())) + "\n";
}

struct Booted {
    Booted() {
        fake::erase_eeprom();
        fake::boot();
        fake::take_output();
    }
};

}  // namespace

TEST_CASE("boot greets like Marlin") {
    fake::erase_eeprom();
    fake::boot();
    CHECK(fake::take_output() ==
          "start\necho:Power-up\necho:btfrig firmware " BTFRIG_VERSION "; rig defaults azari2017\n");
}

TEST_CASE_FIXTURE(Booted, "M105 and M114 at rest") {
    CHECK(fake::run("M105\n") == "ok T:0\n");
    CHECK(fake::run("M114\n") ==
          "X:0.0000 Y:0.0000 Z:0.0000 A:0.0000 Count X:0 Y:0 Z:0 A:0\nok\n");
}

TEST_CASE_FIXTURE(Booted, "a coordinated move lands on the exact steps") {
    CHECK(fake::run("G1 X10 A20 F600\n") == "ok\n");
    CHECK(fake::count(0) == 89);     // round(10 * 80/9) = round(88.89)
    CHECK(fake::count(3) == 2370);   // round(20 * 3200/27) = round(2370.37)
    CHECK(fake::steps_taken(3) == 2370);
    CHECK(fake::enabled_mask() == 9);
    CHECK(fake::run("M114\n") ==
          "X:10.0125 Y:0.0000 Z:0.0000 A:19.9969 Count X:89 Y:0 Z:0 A:2370\nok\n");
}

TEST_CASE_FIXTURE(Booted, "relative moves accumulate exactly") {
    std::string script = "G1 A10\nG91\n";
    for (int i = 0; i < 30; ++i) script += "G1 A0.1\n";
    fake::run(script);
    CHECK(fake::count(3) == 1541);  // round(13 * 3200 / 27) = round(1540.74)
    fake::run("G90\nG1 A10\n");
    CHECK(fake::count(3) == 1185);  // round(10 * 3200 / 27) = round(1185.19)
}

TEST_CASE_FIXTURE(Booted, "line numbers, checksums and resends") {
    CHECK(fake::run("N0 M110 N0*125\n") == "ok\n");
    CHECK(fake::run(numbered(1, "G1 X1")) == "ok\n");
    CHECK(fake::run(numbered(3, "G1 X2")) ==
          "Error:Line Number is not Last Line Number+1, Last Line: 1\nResend: 2\nok\n");
    CHECK(fake::run("N2 G1 X2*0\n") == "Error:checksum mismatch, Last Line: 1\nResend: 2\nok\n");
    CHECK(fake::run("N2 G1 X2\n") == "Error:No Checksum with line number, Last Line: 1\nResend: 2\nok\n");
    CHECK(fake::run("G1 X2*5\n") == "Error:No Line Number with checksum, Last Line: 1\nResend: 2\nok\n");
    CHECK(fake::run(numbered(2, "G1 X2")) == "ok\n");
    CHECK(fake::count(0) == 18);
}

TEST_CASE_FIXTURE(Booted, "a line error asks again once and empties the receive ring, as Marlin does") {
    // Whole lines received behind a wrong one are dropped unanswered (the host resends
    // from the Resend), so a host that sends a line on each Resend and each ok is not
    // driven past the ring's size.
    CHECK(fake::run(numbered(5, "M114") + "M105\n" + numbered(1, "G1 X1")) ==
          "Error:Line Number is not Last Line Number+1, Last Line: 0\nResend: 1\nok\n");
    CHECK(fake::count(0) == 0);
    CHECK(fake::run(numbered(1, "G1 X1")) == "ok\n");
    CHECK(fake::count(0) == 9);
    // While line 2 is asked for, valid lines numbered past it were sent before the host
    // saw the Resend: answered, but not asked again (printcore sends a line on every
    // Resend and every ok). A damaged copy is asked again (it may be line 2's).
    std::string bad = numbered(2, "G1 X2");
    bad[bad.size() - 3] ^= 1;  // a checksum digit
    CHECK(fake::run(bad) == "Error:checksum mismatch, Last Line: 1\nResend: 2\nok\n");
    CHECK(fake::run(numbered(3, "G1 X3")) == "Error:Line Number is not Last Line Number+1, Last Line: 1\nok\n");
    CHECK(fake::run(bad) == "Error:checksum mismatch, Last Line: 1\nResend: 2\nok\n");
    CHECK(fake::run(numbered(2, "G1 X2") + numbered(3, "G1 X3")) == "ok\nok\n");
    CHECK(fake::count(0) == 27);
    // Once line 2 is taken the rule is off: a wrong number is answered again.
    CHECK(fake::run(numbered(9, "G1 X3")) ==
          "Error:Line Number is not Last Line Number+1, Last Line: 3\nResend: 4\nok\n");
}

TEST_CASE_FIXTURE(Booted, "a checksum-valid line that does not parse is asked for once more") {
    // What two flips of one bit (which keep the XOR) can make of a move: its checksum
    // holds, its text does not parse. Most likely garbled in transit, so asked again.
    CHECK(fake::run(numbered(1, "G1 X1 A1!")) ==
          "echo:Not understood, asking again: \"G1 X1 A1!\"\nResend: 1\nok\n");
    CHECK(fake::run(numbered(1, "G1 X1")) == "ok\n");
    CHECK(fake::count(0) == 9);
    // An unknown command and a stray word: asked again; the same bytes again are the
    // host's own, and run (refused, as before).
    CHECK(fake::run(numbered(2, "M9999")) == "echo:Not understood, asking again: \"M9999\"\nResend: 2\nok\n");
    CHECK(fake::run(numbered(2, "M9999")) == "echo:Unknown command: \"M9999\"\nok\n");
    CHECK(fake::run(numbered(3, "G1 x5")) == "echo:Not understood, asking again: \"G1 x5\"\nResend: 3\nok\n");
    CHECK(fake::run(numbered(3, "G1 X2")) == "ok\n");
    CHECK(fake::count(0) == 18);
    // A copy of the line taken back is no duplicate: it runs.
    CHECK(fake::run(numbered(4, "M104 S0")) == "echo:Not understood, asking again: \"M104 S0\"\nResend: 4\nok\n");
    CHECK(fake::run(numbered(4, "M114")) ==
          "X:2.0250 Y:0.0000 Z:0.0000 A:0.0000 Count X:18 Y:0 Z:0 A:0\nok\n");
    // Plain lines (a person at a terminal) are refused at once, as before.
    CHECK(fake::run("M9999\n") == "echo:Unknown command: \"M9999\"\nok\n");
    // Every code the firmware has is understood on a numbered line.
    int n = 5;
    for (const char* code : {"G90", "G91", "G90", "G92", "M17", "M105", "M110 N5", "M114", "M115", "M119",
                             "M201", "M203", "M208", "M211", "M241", "M350", "M355", "M400", "M501",
                             "M503", "M730", "M731", "M92", "M999 S1", "G4 P0", "M108"}) {
        if (strncmp(code, "M110", 4) == 0) n = 5;
        const std::string out = fake::run(numbered(n++, code));
        CHECK_MESSAGE(out.find("Not understood") == std::string::npos, code);
        CHECK_MESSAGE(out.find("Unknown command") == std::string::npos, code);
    }
}

TEST_CASE_FIXTURE(Booted, "an M110 that carries a CRC-32 switches the check of the lines after it") {
    auto crc_line = [](int n, const std::string& cmd) {
        const std::string body = "N" + std::to_string(n) + " " + cmd;
        return body + "*" + std::to_string(line_crc32(body.data(), body.data() + body.size())) + "\n";
    };
    CHECK(line_crc32("123456789", "123456789" + 9) == 0xCBF43926UL);  // the standard check value
    CHECK(fake::run(crc_line(0, "M110 N0")) == "ok\n");
    CHECK(fake::run(crc_line(1, "G1 X1")) == "ok\n");
    // The XOR is no longer enough (a garble that keeps the XOR is caught now).
    CHECK(fake::run(numbered(2, "G1 X2")) == "Error:checksum mismatch, Last Line: 1\nResend: 2\nok\n");
    std::string garbled = crc_line(2, "G1 X2");
    garbled[garbled.find("X2") + 1] ^= 0x04;  // "X2" -> "X6"
    CHECK(fake::run(garbled) == "Error:checksum mismatch, Last Line: 1\nResend: 2\nok\n");
    CHECK(fake::run(crc_line(2, "G1 X2")) == "ok\n");
    CHECK(fake::run(crc_line(2, "G1 X2")) == "ok duplicate N2\n");
    CHECK(fake::count(0) == 18);
    // An M110 with the XOR (a host that never asked, connecting later) goes back to it.
    CHECK(fake::run("N0 M110 N0*125\n") == "ok\n");
    CHECK(fake::run(numbered(1, "G1 X1")) == "ok\n");
    CHECK(fake::count(0) == 9);
}

TEST_CASE_FIXTURE(Booted, "a malformed line number is refused with a resend, never run") {
    // The digit after N damaged into ';' leaves "N": not the command "N".
    CHECK(fake::run("N0 M110 N0*125\n") == "ok\n");
    const std::string refused = "Error:Line Number is not Last Line Number+1, Last Line: 0\nResend: 1\nok\n";
    const std::string no_sum = "Error:No Checksum with line number, Last Line: 0\nResend: 1\nok\n";
    CHECK(fake::run("N;1 G1 X1*99\n") == no_sum);
    CHECK(fake::run("N\n") == no_sum);
    CHECK(fake::run("N G1 X1*" + std::to_string(line_checksum("N G1 X1", "N G1 X1" + 7)) + "\n") == refused);
    CHECK(fake::run("N-*" + std::to_string(line_checksum("N-", "N-" + 2)) + "\n") == refused);
    CHECK(fake::count(0) == 0);
    // A numbered line cut at 96 characters lost its checksum: resent, not refused for good.
    CHECK(fake::run("N1 G1 X1" + std::string(100, ' ') + "*5\n") ==
          "Error:checksum mismatch, Last Line: 0\nResend: 1\nok\n");
    CHECK(fake::run(numbered(1, "G1 X1")) == "ok\n");
    CHECK(fake::count(0) == 9);
}

TEST_CASE_FIXTURE(Booted, "a line received again is answered, never run twice") {
    CHECK(fake::run(numbered(1, "G91") + numbered(2, "G1 X1")) == "ok\nok\n");
    CHECK(fake::count(0) == 9);
    // Its ok was lost and the host sends it again: answered, not moved again.
    CHECK(fake::run(numbered(2, "G1 X1")) == "ok duplicate N2\n");
    CHECK(fake::run(numbered(1, "G91")) == "ok duplicate N1\n");
    CHECK(fake::count(0) == 9);
    // The same number with other contents is not that line: a line error.
    CHECK(fake::run(numbered(2, "G1 X5")) ==
          "Error:Line Number is not Last Line Number+1, Last Line: 2\nResend: 3\nok\n");
    CHECK(fake::run(numbered(3, "G1 X1") + numbered(3, "G1 X1") + numbered(4, "M114")) ==
          "ok\nok duplicate N3\nX:2.0250 Y:0.0000 Z:0.0000 A:0.0000 Count X:18 Y:0 Z:0 A:0\nok\n");
    // Older than the last four lines: a line error (the host has lost its place).
    for (int n = 5; n <= 8; ++n) fake::run(numbered(n, "M400"));
    CHECK(fake::run(numbered(3, "G1 X1")) ==
          "Error:Line Number is not Last Line Number+1, Last Line: 8\nResend: 9\nok\n");
    // M110 starts a new numbering: nothing before it counts as received.
    CHECK(fake::run(numbered(9, "M110 N1")) == "ok\n");
    CHECK(fake::run(numbered(1, "M114")) ==
          "Error:Line Number is not Last Line Number+1, Last Line: 1\nResend: 2\nok\n");
    CHECK(fake::count(0) == 18);
}

TEST_CASE_FIXTURE(Booted, "M410 acts only once its line verifies") {
    // "N2 M400" with one bit flipped into "M410": its checksum no longer matches, so the
    // move before it is not stopped; the line is resent and runs as M400.
    std::string damaged = numbered(2, "M400");
    damaged[damaged.find("M400") + 2] = '1';
    // (A line error is answered when the line is read, a queued command when it has run.)
    CHECK(fake::run(numbered(1, "G1 X10") + damaged) ==
          "Error:checksum mismatch, Last Line: 1\nResend: 2\nok\nok\n");
    CHECK(fake::count(0) == 89);
    // A verified M410 behind the wrong line number does not act either.
    CHECK(fake::run(numbered(2, "M400") + numbered(3, "G1 X20") + numbered(5, "M410")) ==
          "Error:Line Number is not Last Line Number+1, Last Line: 3\nResend: 4\nok\nok\nok\n");
    CHECK(fake::count(0) == 178);
    CHECK(fake::run(numbered(4, "G1 X30") + numbered(5, "M410")) == "ok\n");
    CHECK(fake::count(0) == 178);  // the queued move was dropped before it ran
    CHECK_FALSE(machine::stopped());
}

TEST_CASE_FIXTURE(Booted, "unknown and malformed commands answer and move nothing") {
    CHECK(fake::run("M9999\n") == "echo:Unknown command: \"M9999\"\nok\n");
    CHECK(fake::run("hello there\n") == "echo:Unknown command: \"hello there\"\nok\n");
    CHECK(fake::run("G1 Xabc\n") == "echo:Refused: Bad number for X: \"abc\"\nok\n");
    CHECK(fake::run("G1 X5 Y1.2.3\n") == "echo:Refused: Bad number for Y: \"1.2.3\"\nok\n");
    CHECK(fake::run(std::string(100, 'M') + "\n") == "echo:Refused: Line too long\nok\n");
    CHECK(fake::count(0) == 0);
}

TEST_CASE_FIXTURE(Booted, "soft limits refuse a move outside travel") {
    CHECK(fake::run("G1 X90\n") == "echo:Refused: Out of travel: X 90 not in [-80, 80]\nok\n");
    CHECK(fake::run("G1 A5\n") == "echo:Refused: Out of travel: A 5 not in [10, 160]\nok\n");
    CHECK(fake::count(0) == 0);
    CHECK(fake::run("M211 S0\n") ==
          "echo:Soft endstops: Off Min: X-80 Y-80 Z-370 A10 Max: X80 Y80 Z370 A160\nok\n");
    CHECK(fake::run("G1 X90\n") == "ok\n");
    CHECK(fake::count(0) == 800);
}

TEST_CASE_FIXTURE(Booted, "M112 halts, M999 resumes with a resend") {
    CHECK(fake::run("M112\n") == "Error:Printer halted. kill() called!\nok\n");
    CHECK(machine::stopped());
    CHECK(fake::run("G1 X1\n") ==
          "Error:Printer stopped due to errors. Fix the error and use M999 to restart.\nok\n");
    CHECK(fake::run("M105\n") == "ok T:0\n");
    CHECK(fake::run("M999\n") == "Resend: 1\nok\n");
    CHECK_FALSE(machine::stopped());
    CHECK(fake::run("M112\nM999 S1\n") == "Error:Printer halted. kill() called!\nok\nok\n");
}

TEST_CASE_FIXTURE(Booted, "M112 overtakes the queue: queued moves never run, each line gets its ok") {
    const std::string stopped =
        "Error:Printer stopped due to errors. Fix the error and use M999 to restart.\nok\n";
    CHECK(fake::run("G4 P10\nG1 X10\nG1 X20\nM112\n") ==
          "Error:Printer halted. kill() called!\nok\n" + stopped + stopped + stopped);
    CHECK(fake::count(0) == 0);
}

TEST_CASE_FIXTURE(Booted, "M410 drops the queue but does not stop the machine") {
    CHECK(fake::run("G4 P10\nG1 X10\nM410\n") == "ok\n");
    CHECK(fake::count(0) == 0);
    CHECK_FALSE(machine::stopped());
    CHECK(fake::run("G1 X1\n") == "ok\n");
    CHECK(fake::count(0) == 9);
}

TEST_CASE_FIXTURE(Booted, "an M112 the interrupt could not see still halts") {
    // A ( ) comment before the code hides it from the byte-level parser.
    CHECK(fake::run("(now) M112\n") == "Error:Printer halted. kill() called!\nok\n");
    CHECK(machine::stopped());
}

TEST_CASE_FIXTURE(Booted, "homing finds the switch, backs off, re-bumps and takes M731") {
    fake::set_switch(0, false, -300);  // x_min closes 300 steps below the start
    CHECK(fake::run("G28 X\n") == "ok\n");
    CHECK(fake::count(0) == -729);     // round(-82 * 80 / 9)
    CHECK(machine::homed_mask() == 1);
    CHECK(fake::run("M119\n") ==
          "Reporting endstop status\nx_min: TRIGGERED\nx_max: open\ny_min: open\ny_max: open\n"
          "a_min: open\na_max: open\nok\n");
    CHECK(fake::run("G1 X0\n") == "ok\n");
    CHECK(fake::count(0) == 0);
}

TEST_CASE_FIXTURE(Booted, "G28 without letters homes X, Y, A and says Z is not homed") {
    fake::set_switch(0, false, -10);
    fake::set_switch(1, false, -20);
    fake::set_switch(3, false, -30);
    CHECK(fake::run("G28\n") == "echo:Z has no endstop, not homed\nok\n");
    CHECK(machine::homed_mask() == 0x0B);
    CHECK(fake::count(3) == 948);      // round(8 * 3200 / 27)
}

TEST_CASE_FIXTURE(Booted, "homing Z needs P") {
    CHECK(fake::run("G28 Z\n") ==
          "echo:Refused: Z has no endstop; use G28 Z P to take the present position as zero\nok\n");
    fake::run("M211 S0\nG1 Z5\n");
    CHECK(fake::count(2) == 44);
    CHECK(fake::run("G28 Z P\n") == "ok\n");
    CHECK(fake::count(2) == 0);
    CHECK(machine::homed_mask() == 4);
}

TEST_CASE_FIXTURE(Booted, "a switch that never closes fails the homing") {
    CHECK(fake::run("G28 Y\n") == "Error:Homing failed: Y endstop not found\nok\n");
    CHECK(machine::stopped());
    CHECK(fake::count(1) == -2133);    // 1.5 * 160 deg = 240 deg of travel, then it stops
}

TEST_CASE_FIXTURE(Booted, "an end-stop hit outside homing stops everything") {
    fake::set_switch(0, true, 100);    // x_max closes at +100 steps
    CHECK(fake::run("G1 X20\n") == "ok\nError:Endstop hit: X\n");
    CHECK(fake::count(0) == 100);
    CHECK(fake::run("M114\n") ==
          "X:11.2500 Y:0.0000 Z:0.0000 A:0.0000 Count X:100 Y:0 Z:0 A:0\nok\n");
    CHECK(machine::stopped());
}

TEST_CASE_FIXTURE(Booted, "M240 fires the shutter and counts it") {
    CHECK(fake::run("M240 P5\n") == "echo:Shutter:1\nok\n");
    CHECK(fake::run("M240\n") == "echo:Shutter:2\nok\n");
    CHECK(fake::ir_frames_sent() == 2);
    CHECK(fake::run("M241\n") ==
          "echo:Shutter:2 C38400 R2 G63 T2000,27830,390,1580,410,3580,400\nok\n");
    CHECK(fake::run("M241 N2 I1 D1000 G70\nM241\n") ==
          "ok\necho:Shutter:2 C38400 R2 G70 T2000,1000\nok\n");
    CHECK(fake::run("M241 R0\n") == "echo:Refused: M241 R out of range [1, 10]: 0\nok\n");
}

TEST_CASE_FIXTURE(Booted, "M355 switches the light") {
    CHECK(fake::run("M355 S1\n") == "echo:Light: on\nok\n");
    CHECK(fake::light());
    CHECK(fake::run("M355 S0\n") == "echo:Light: off\nok\n");
    CHECK_FALSE(fake::light());
}

TEST_CASE_FIXTURE(Booted, "gear and microsteps set the ratio") {
    CHECK(fake::run("M92\n") == "echo:M92 X8.888889 Y8.888889 Z8.888889 A118.518519\nok\n");
    CHECK(fake::run("M730 A\n") == "echo:M730 A S200 T120 P9\nok\n");
    fake::run("M730 A T60 P9\nM350 X8\n");
    CHECK(fake::run("M92\n") == "echo:M92 X4.444444 Y8.888889 Z8.888889 A59.259259\nok\n");
    CHECK(fake::run("M350 X0\n") == "echo:Refused: M350 X out of range [1, 256]: 0\nok\n");
    CHECK(fake::run("M730 X Y S1\n") == "echo:Refused: M730 takes one axis letter\nok\n");
}

TEST_CASE_FIXTURE(Booted, "settings survive M500, M502, M501; a corrupt EEPROM is refused") {
    fake::run("M203 A12.5\nM208 S1 X-70\n");
    CHECK(fake::run("M500\n") == "echo:Settings stored\nok\n");
    CHECK(fake::run("M502\n") == "echo:Hardcoded default settings loaded\nok\n");
    CHECK(machine::settings().axis[3].max_speed_udeg_s == 15000000);
    CHECK(fake::run("M501\n") == "echo:Settings loaded\nok\n");
    CHECK(machine::settings().axis[3].max_speed_udeg_s == 12500000);
    CHECK(machine::settings().axis[0].soft_min_udeg == -70000000);
    fake::boot();  // settings load at boot
    CHECK(machine::settings().axis[3].max_speed_udeg_s == 12500000);
    fake::erase_eeprom();
    fake::take_output();
    CHECK(fake::run("M501\n") ==
          "echo:Refused: EEPROM settings invalid (magic, version or CRC); kept the current settings\nok\n");
}

TEST_CASE_FIXTURE(Booted, "M503 replayed reproduces the settings") {
    fake::run("M92 Z10\nM201 X55.5\nM731 A9\nM241 C40000\n");
    const Settings changed = machine::settings();
    std::string report = fake::run("M503\n");
    fake::run("M502\n");
    std::string replay;
    size_t pos = 0;
    while ((pos = report.find("echo:", pos)) != std::string::npos) {
        const size_t end = report.find('\n', pos);
        replay += report.substr(pos + 5, end - pos - 5) + "\n";
        pos = end;
    }
    CHECK(report.find("echo:M92 Z10.000000\n") != std::string::npos);
    fake::run(replay);
    const Settings& now = machine::settings();
    for (uint8_t i = 0; i < kAxes; ++i) {
        CAPTURE(i);
        CHECK(now.axis[i].ratio.num == changed.axis[i].ratio.num);
        CHECK(now.axis[i].ratio.den == changed.axis[i].ratio.den);
        CHECK(now.axis[i].max_accel_udeg_s2 == changed.axis[i].max_accel_udeg_s2);
        CHECK(now.axis[i].home_udeg == changed.axis[i].home_udeg);
    }
    CHECK(now.shutter.carrier_hz == 40000);
    CHECK(memcmp(&changed, &now, sizeof(Settings)) == 0);
}

TEST_CASE_FIXTURE(Booted, "M503 ends with what the build fixed: the rig, DIR inversion, home side, switch polarity") {
    const std::string report = fake::run("M503\n");
    CHECK(report.find("echo:; rig azari2017: X I0 H-1 L1 Y I0 H-1 L1 Z I0 H0 A I0 H-1 L1\nok\n") !=
          std::string::npos);
    CHECK(fake::run("; rig azari2017: X I1\n") == "");  // replayed, it is a comment
}

TEST_CASE_FIXTURE(Booted, "M208 keeps minima below maxima") {
    CHECK(fake::run("M208 X-90\n") == "echo:Refused: M208: X minimum must be below maximum\nok\n");
    CHECK(machine::settings().axis[0].soft_max_udeg == 80000000);
    CHECK(fake::run("M208\n") ==
          "echo:M208 S1 X-80 Y-80 Z-370 A10\necho:M208 X80 Y80 Z370 A160\nok\n");
}

TEST_CASE_FIXTURE(Booted, "M115 announces the capabilities hosts look for") {
    const std::string out = fake::run("M115\n");
    CHECK(out.find("FIRMWARE_NAME:btfrig") == 0);
    for (const char* cap : {"Cap:EEPROM:1", "Cap:EMERGENCY_PARSER:1", "Cap:IR_SHUTTER:1",
                            "Cap:LIGHT_GEAR:1", "Cap:ENDSTOP_HOMING:1", "Cap:LINE_CRC32:1"})
        CHECK(out.find(cap) != std::string::npos);
}

TEST_CASE_FIXTURE(Booted, "M18 releases the motors and forgets homing") {
    fake::set_switch(0, false, -5);
    fake::run("G28 X\n");
    CHECK(machine::homed_mask() == 1);
    fake::run("M18 X\n");
    CHECK(machine::homed_mask() == 0);
    CHECK((fake::enabled_mask() & 1) == 0);
    fake::run("M17\n");
    CHECK(fake::enabled_mask() == 0x0F);
}

TEST_CASE_FIXTURE(Booted, "after M84 the axes are untrusted: moves refused until homed, and reported") {
    fake::set_switch(0, false, -5);
    CHECK(fake::run("M84\n") == "ok\n");
    CHECK(fake::run("G1 X5\n") == "echo:Refused: Motor off: home X first\nok\n");
    CHECK(fake::run("G1 A20\n") == "echo:Refused: Motor off: home A first\nok\n");
    const std::string m114 = fake::run("M114\n");
    CHECK(m114.find("\necho:Motors off, home first: X Y Z A\nok\n") != std::string::npos);
    CHECK(fake::run("M119\n").find("echo:Motors off, home first: X Y Z A\n") != std::string::npos);
    fake::run("M17\n");  // holding torque again does not say where the arm is
    CHECK(fake::run("G1 X5\n") == "echo:Refused: Motor off: home X first\nok\n");
    fake::run("G28 X\n");
    CHECK(fake::run("G1 X5\n") == "ok\n");
    CHECK(fake::run("M114\n").find("home first: Y Z A\n") != std::string::npos);
}

TEST_CASE_FIXTURE(Booted, "M108 arriving during a dwell ends it; one read before the dwell does not") {
    // Four dwells fill the queue, so the M108 behind them waits in the receive ring while
    // the first runs: the interrupt spots it, the main loop verifies it and ends the dwell.
    std::string out = fake::run("G4 P5000\nG4 P1\nG4 P1\nG4 P1\nM108\n");
    CHECK(out == "ok\nok\nok\nok\nok\n");  // no busy keepalive: the 5 s dwell ended at once
    out = fake::run("M108\nG4 P5000\n");
    CHECK(out == "ok\necho:busy: processing\necho:busy: processing\nok\n");
    // A damaged M108 line ends nothing.
    std::string damaged = numbered(1, "M108");
    damaged[damaged.size() - 2] ^= 1;
    out = fake::run("G4 P5000\nG4 P1\nG4 P1\nG4 P1\n" + damaged);
    CHECK(out.find("echo:busy: processing\necho:busy: processing\nok\n") == 0);
}

TEST_CASE_FIXTURE(Booted, "long waits say they are busy every 2 s") {
    // The simulated clock moves 1 ms per look; G4 P5000 looks about 5000 times.
    const std::string out = fake::run("G4 P5000\n");
    CHECK(out == "echo:busy: processing\necho:busy: processing\nok\n");
}

TEST_CASE_FIXTURE(Booted, "G92 sets coordinates without moving") {
    fake::run("G1 A20\n");
    CHECK(fake::run("G92 A90\n") == "ok\n");
    CHECK(fake::count(3) == 10667);  // round(90 * 3200 / 27)
    CHECK(fake::steps_taken(3) == 2370);
    CHECK(fake::run("M114\n") ==
          "X:0.0000 Y:0.0000 Z:0.0000 A:90.0028 Count X:0 Y:0 Z:0 A:10667\nok\n");
    CHECK(fake::run("G92\n") == "ok\n");
    CHECK(fake::count(3) == 0);
}

TEST_CASE_FIXTURE(Booted, "a numbered empty line is acknowledged, an empty one is not") {
    CHECK(fake::run("N1*" + std::to_string('N' ^ '1') + "\n") == "ok\n");
    CHECK(fake::run("\n\r\n   \n") == "");
}

TEST_CASE_FIXTURE(Booted, "the stopped state still answers reports") {
    fake::run("M112\n");
    CHECK(fake::run("M119\n").find("Reporting endstop status\n") == 0);
    CHECK(fake::run("M115\n").find("FIRMWARE_NAME:btfrig") == 0);
    CHECK(fake::run("M110 N10\n") == "ok\n");
    CHECK(fake::run("M355 S1\n") ==
          "Error:Printer stopped due to errors. Fix the error and use M999 to restart.\nok\n");
    CHECK(fake::run("M999\n") == "Resend: 11\nok\n");
}

TEST_CASE_FIXTURE(Booted, "F must be positive") {
    CHECK(fake::run("G1 X1 F0\n") == "echo:Refused: Bad value for F: \"0\"\nok\n");
    CHECK(fake::run("G1 X1 F-5\n") == "echo:Refused: Bad value for F: \"-5\"\nok\n");
    CHECK(fake::count(0) == 0);
}

TEST_CASE_FIXTURE(Booted, "a numbered M410 keeps the line numbers in step") {
    CHECK(fake::run(numbered(1, "G1 X10") + numbered(2, "M410")) == "ok\n");
    CHECK(fake::run(numbered(3, "G1 X1")) == "ok\n");
    CHECK(fake::count(0) == 9);
}

TEST_CASE_FIXTURE(Booted, "M112 acts even in a line that fails its checksum") {
    CHECK(fake::run("N1 M112*0\n") ==
          "Error:Printer halted. kill() called!\nError:checksum mismatch, Last Line: 0\nResend: 1\nok\n");
    CHECK(machine::stopped());
}
