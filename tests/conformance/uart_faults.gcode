; Bytes corrupted on the wire, by the same xorshift sequence in the harness and in the twin:
; a garbled numbered line is refused with a line error and a resend request (Marlin's words),
; a garbled bare one may run as something else. Each pair restarts the numbering.
;@ timeout 10
M110 N0
;@ fault uart corrupt 0.03
M110 N0
;@ numbered N1 G1 X1 Y2 Z3 A21
M110 N1
;@ numbered N2 G1 X2 Y3 Z4 A22
M110 N2
;@ numbered N3 G1 X3 Y4 Z5 A23
M110 N3
;@ numbered N4 G1 X4 Y5 Z6 A24
M110 N4
;@ numbered N5 G1 X5 Y6 Z7 A25
M110 N5
;@ numbered N6 G1 X6 Y7 Z8 A26
M110 N6
;@ numbered N7 G1 X7 Y8 Z9 A27
M110 N7
;@ numbered N8 G1 X8 Y9 Z10 A28
M110 N8
;@ numbered N9 G1 X9 Y10 Z11 A29
M110 N9
;@ numbered N10 G1 X10 Y11 Z12 A30
;@ fault uart corrupt 0
M110 N0
M400
M114
