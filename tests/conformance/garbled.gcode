; Integrity past the XOR (docs/firmware-protocol.md, "Line protocol"): a numbered line
; whose checksum holds but which does not parse (what two flips of one bit make of a
; line) is asked for once more; the same bytes again run and are refused. An M110 that
; carries a CRC-32 switches the check; one with the XOR switches back. M84 leaves the
; axes untrusted until homed; M108 ends a dwell it arrives during.
;@ timeout 20
M110 N0
;@ numbered N1 G1 X1 A1!
;@ numbered N1 G1 X1 A11
;@ numbered N2 M9999
;@ numbered N2 M9999
;@ numbered N3 G1 x5
; while line 3 is asked for, a line numbered past it was sent before the Resend:
; answered, not asked again
;@ numbered N4 M114
;@ numbered N3 M400
; the stronger check
;@ crc N4 M110 N4
;@ crc N5 G1 X2
;@ numbered N6 G1 X3
;@ crc N6 G1 X3
; "X4 Y0" arriving as "X6 Y2" (two flips of bit 1, which keep the XOR): the CRC sees it
;@ raw N7 G1 X6 Y2*3477111662
;@ crc N7 G1 X4 Y0
;@ crc N8 M400
;@ crc N9 M114
;@ numbered N0 M110 N0
;@ numbered N1 M114
; the motors switched off: untrusted until homed
M84
G1 X5
M114
M119
G28 X
G1 X5
M400
M114
; M108 behind a full queue arrives while the first dwell runs, and ends it
;@ burst
G4 P3000
G4 P1
G4 P1
G4 P1
M108
;@ end
M108
