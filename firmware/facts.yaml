# The firmware's fixed facts: the one source the firmware, the simavr harness, the twin
# and the host are generated from (firmware/tools/gen_facts.py writes
# firmware/src/core/facts.h, firmware/src/hw/pins.h, simulator/simavr/src/firmware_facts.h
# and host/btfrig/firmware_facts.py; tests/test_firmware_facts.py fails when any of them
# drifts). The rig's own numbers (gears, limits, speeds, switches) are not here: they are
# the rig file's (calibration/rigs/*.yaml) and reach the firmware through rig_defaults.h.
# Sources of the facts are credited in docs/firmware-protocol.md and docs/wiring.md.

firmware:
  version: "0.1.0"
  axis_letters: XYZA           # the firmware's axis order: X (S1), Y (S2), Z (S3), A (S4)
  planner_blocks: 16           # must be a power of two
  step_tick_hz: 40000          # the step interrupt's highest rate (Timer1)
  min_step_rate: 100           # steps/s where a move starts and ends
  busy_interval_ms: 2000       # "echo:busy: processing" cadence while a command waits
  line_end_timeout_ms: 500     # a line left unfinished this long (its end lost) is ended
  default_feed_deg_min: 6000   # F before the first G0/G1 F: 100 deg/s, the axis limits rule
  # M-codes answered while stopped (after an error or M112); everything else is refused.
  allowed_when_stopped: [105, 110, 114, 115, 119, 503, 999]
  capabilities: [EEPROM, EMERGENCY_PARSER, IR_SHUTTER, LIGHT_GEAR, ENDSTOP_HOMING, LINE_CRC32]

homing:
  back_off_deg: 2              # after the first touch, before the slow re-bump
  approach_speed_divisor: 2    # the fast approach runs at M203 / 2 ...
  rebump_speed_divisor: 4      # ... the re-bump at a quarter of the approach speed

# The Nikon ML-L3 frame the shutter sends by default (M241 changes it): mark, space,
# mark, ... in microseconds, sent `frames` times `gap_ms` apart on the carrier.
# multiCameraIrControl's timings (mark 2000, space 27830, mark 390, space 1580, mark 410,
# space 3580, mark 400 us), sent twice about 63 ms apart as the remote does
# (rei-labs.net measured a 62 ms gap), on a 38.4 kHz carrier.
ir_shutter:
  carrier_hz: 38400
  frames: 2
  gap_ms: 63
  durations_us: [2000, 27830, 390, 1580, 410, 3580, 400]
  max_entries: 16

# What the settings commands accept; a settings image loaded from EEPROM is checked
# against the same ranges. Angle-like values are micro-units (1e-6 deg, deg/s, deg/s^2).
settings:
  eeprom_magic: BT
  eeprom_version: 1
  full_steps_per_rev: [1, 10000]         # M730 S
  microsteps: [1, 256]                   # M350
  gear_teeth: [1, 1000]                  # M730 T, P
  steps_per_degree_micro: [1, 4000000000]  # M92
  rate_micro: [1, 2000000000]            # M201, M203
  angle_micro: [-2000000000, 2000000000]  # M208, M731
  carrier_hz: [1000, 500000]             # M241 C
  frames: [1, 10]                        # M241 R
  gap_ms: [0, 65535]                     # M241 G
  duration_us: [1, 65535]                # M241 D

# The RAMPS 1.4 pin map on the Arduino Mega 2560: Arduino pin and AVR port bit. Source
# of the RAMPS assignments: the RAMPS 1.4 schematic (as tabulated in Marlin's
# pins_RAMPS.h); Arduino pin -> AVR port from the Mega 2560's pin mapping.
pins:
  sockets:                     # STEP, DIR, EN of each stepper driver socket
    X:  {step: D54 PF0, dir: D55 PF1, en: D38 PD7}
    Y:  {step: D60 PF6, dir: D61 PF7, en: D56 PF2}
    Z:  {step: D46 PL3, dir: D48 PL1, en: D62 PK0}
    E0: {step: D26 PA4, dir: D28 PA6, en: D24 PA2}
    E1: {step: D36 PC1, dir: D34 PC3, en: D30 PC7}
  switches:                    # end-stop inputs by socket; E0 (S4) uses RAMPS's Z connectors
    X:  {connector: X, min: D3 PE5, max: D2 PE4}
    Y:  {connector: Y, min: D14 PJ1, max: D15 PJ0}
    E0: {connector: Z, min: D18 PD3, max: D19 PD2}
  ir: {pin: D6 PH3, note: "OC4A: Timer4 makes the carrier", header: servo}
  light: {pin: D9 PH6, note: "the RAMPS MOSFET on the 5 A input"}

# Which joint the firmware drives as which G-code axis on which socket (fixed in the
# firmware; a rig file that wires them otherwise is refused by gen_rig_defaults.py).
wiring:
  S1: {axis: X, socket: X}
  S2: {axis: Y, socket: Y}
  S3: {axis: Z, socket: Z}
  S4: {axis: A, socket: E0}

# The step interrupt: TIMER1_COMPA, vector 17 on the ATmega2560 (the simavr profiler
# measures it by number).
step_isr_vector: 17
