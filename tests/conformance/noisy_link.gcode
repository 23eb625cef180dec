; A noisy link, with the rules of docs/firmware-protocol.md ("Line protocol"): damaged
; checksums, damaged and dropped line numbers, duplicates, bad framing, and several lines
; in flight behind a damaged one. Every line read gets exactly one ok, nothing damaged
; runs, nothing runs twice, and the motors end where the good lines put them.
;@ timeout 20
M110 N0
;@ numbered N1 G1 X1
; its ok was lost and the host sends the line again: answered, not run again
;@ numbered N1 G1 X1
;@ numbered N2 M400
;@ numbered N2 M400
; a bit flipped in the line number, in the command, in the checksum
;@ flip 1 N3 G1 X2
;@ flip 3 N3 G1 X2
;@ flip 9 N3 G1 X2
;@ numbered N3 G1 X2
; the digit after N damaged into ';' (the rest reads as a comment): resent, not run as "N"
;@ raw N;4 G1 X3*99
; no checksum, no line number
;@ raw N4 G1 X3
;@ raw G1 X3*5
;@ numbered N4 G1 X3
; "N6 M400" damaged into "M410" right behind a move: the move is not stopped
;@ numbered N5 G1 X10
;@ flip 5 N6 M400
;@ numbered N6 M400
;@ numbered N7 M114
; a line lost on the wire: the next one is out of sequence and the host resends from it
;@ numbered N9 G1 X11
;@ numbered N8 G1 X12
;@ numbered N9 G1 X11
; a numbered line cut at 96 characters: its checksum went with the cut
;@ raw N10 G1 X13                                                                                          *5
;@ numbered N10 G1 X13
; an old number, not one of the last four lines: a line error, not a duplicate
;@ numbered N3 G1 X2
; several lines in flight behind a damaged one: the host sent them before it saw the
; Resend, so each is answered with its line error but no second Resend
;@ burst
;@ badsum N11 G1 X14
;@ numbered N12 G1 X15
;@ numbered N13 M400
;@ end
;@ burst
;@ numbered N11 G1 X14
;@ numbered N12 G1 X15
;@ numbered N13 M400
;@ numbered N13 M400
;@ end
;@ numbered N14 M114
;@ motors
