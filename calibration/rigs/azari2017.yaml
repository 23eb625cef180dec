# The thesis rig (Azari 2018, chapter 5 and appendix C), with the default geometry of
# docs/architecture.md: world origin at the sample centre, +Z towards the fixed camera.
#
# This file is the one source of truth for the rig. The host validates it (pydantic
# models in btfrig.rig), pushes its values to the firmware at connect, and the
# simulators build their rig from it. Angles are degrees, times seconds.
name: azari2017
description: >
  Arduino Mega 2560 + RAMPS 1.4 with A4988 drivers. S1/S2 tilt the sample holder,
  S3 turns it, S4 swings the LED light arm through a 9:120 gear. Nikon D750 fixed
  1 m in front of the sample, fired by an IR LED (ML-L3 protocol).

# Sample orientation R = R(S1) . R(S2) . R(S3): outermost joint first.
# The light arm carries the lamp at l(alpha) = (sin a, 0, cos a) in the world frame.
kinematics:
  sample_chain: [S1, S2, S3]
  light_chain: [S4]

joints:
  S1:
    name: sample tilt about x
    gcode_axis: X
    ramps_socket: X
    rotation_axis: [1, 0, 0]     # world X (outer ring)
    motor: SM42051
    full_steps_per_rev: 200
    microsteps: 16
    gear: {driven_teeth: 1, pinion_teeth: 1}
    travel_deg: {min: -80.0, max: 80.0}
    # The switch closes a little beyond soft travel, so normal moves never touch it;
    # a hit outside homing means lost steps. Homing runs towards `home`.
    endstop: {min_deg: -82.0, max_deg: 82.0, home: min, active_low: true}
    max_speed_deg_s: 40.0
    max_accel_deg_s2: 80.0
    backlash_deg: 0.10
    invert_direction: false
  S2:
    name: sample tilt about y
    gcode_axis: Y
    ramps_socket: Y
    rotation_axis: [0, 1, 0]     # the outer ring's Y (inner ring)
    motor: SM42051
    full_steps_per_rev: 200
    microsteps: 16
    gear: {driven_teeth: 1, pinion_teeth: 1}
    travel_deg: {min: -80.0, max: 80.0}
    endstop: {min_deg: -82.0, max_deg: 82.0, home: min, active_low: true}
    max_speed_deg_s: 40.0
    max_accel_deg_s2: 80.0
    backlash_deg: 0.10
    invert_direction: false
  S3:
    name: sample turntable
    gcode_axis: Z
    ramps_socket: Z
    rotation_axis: [0, 0, 1]     # the sample normal
    motor: E7126-0140
    full_steps_per_rev: 200
    microsteps: 16
    gear: {driven_teeth: 1, pinion_teeth: 1}
    # No end-stop: the cable allows a little more than one turn either way.
    travel_deg: {min: -370.0, max: 370.0}
    endstop: null
    max_speed_deg_s: 60.0
    max_accel_deg_s2: 120.0
    backlash_deg: 0.05
    invert_direction: false
  S4:
    name: light arm altitude
    gcode_axis: A
    ramps_socket: E0
    rotation_axis: [0, 1, 0]     # world Y through the origin
    motor: E7126-0140
    full_steps_per_rev: 200
    microsteps: 16
    # 9-tooth pinion on the motor drives a 120-tooth wheel on the arm:
    # one pinion tooth = 3 degrees of light = 200/9 full steps.
    gear: {driven_teeth: 120, pinion_teeth: 9}
    travel_deg: {min: 10.0, max: 160.0}
    endstop: {min_deg: 8.0, max_deg: 162.0, home: min, active_low: true}
    max_speed_deg_s: 15.0
    max_accel_deg_s2: 30.0
    backlash_deg: 0.20
    invert_direction: false

camera:
  model: Nikon D750
  direction: [0, 0, 1]           # from the sample towards the camera, world frame
  distance_m: 1.0
  focal_length_mm: 105
  exposure_s: 0.5
  exposure_margin_s: 0.02        # the next move waits this long after the exposure ends
  buffer_frames: 15              # 14-bit lossless compressed RAW (Nikon's D750 manual; docs/rig-file.md)
  write_s: 1.5                   # card write per RAW frame, overlapping later moves
  shutter: ml-l3

light:
  model: LED spot
  arm_axis: [0, 1, 0]
  zero_direction: [0, 0, 1]      # alpha = 0 would put the lamp in front of the lens
  radius_m: 1.0
  min_separation_deg: 10.0       # the light head cannot stand in front of the lens

timing:
  settle_s: 0.5                  # wait after every move before the shutter (vibration)

sample:
  size_mm: [100.0, 100.0]
  holder_mm: [140.0, 140.0]
  markers: {dictionary: DICT_4X4_50, ids: [0, 1, 2, 3], size_mm: 15.0}
