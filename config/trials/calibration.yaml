# Trial file schema (cdsm trial FILE; the trial_runner node; see cdsm_ros/trials/schema.py):
#   name, description        optional text
#   length_unit: m | mm      unit of every length below (default m)
#   angle_unit: rad | deg    unit of every angle below (default rad)
#   ramp_time, hold_time     s, defaults of every step: linear ramp from the previous target,
#                            then hold; each step may override them, and set repeat (>= 1)
#   repeat                   play the whole step list this many times (>= 1)
#   steps                    list; each step has exactly one target key:
#     motor_angles: [a1, a2, a3]          -> motor_commands
#     cable_lengths: [L1, L2, L3]         -> cable_length_commands
#     bend: {bend_angle, bending_plane, arc_length (default: rest)}   PCC target -> lengths
#     bending_sweep: {bend_angle: [from, to|max], bending_plane, points, section}
#     circle: {bend_angle: x|max, bending_plane: [from, to], points, section}
#     random: {count, seed, fraction}     uniform motor angles inside the limits
# Every target is checked against actuation.angle_min/max, the spool length range and the PCC
# model before anything moves; a refusal names the step, the field, the value and the rule.
name: calibration
description: >-
  Calibration (cdsm calibrate): bend angle and bending plane swept over the workspace at
  three arc lengths, each pose held for the tracker. Excites every parameter cdsm calibrate
  fits: the bends in many planes the cable offset, the spool radii and the tracker's
  rotation, the arc lengths (shorter and longer than at rest) the rest lengths and the
  ratio of spool radius to cable offset.
ramp_time: 0.3
hold_time: 0.6
steps:
  - bend: {bend_angle: 0.0, bending_plane: 0.0}                     # straight, at rest
  - circle: {bend_angle: 0.25, bending_plane: [0.0, 5.235987755982989], points: 6}
  - circle: {bend_angle: 0.5, bending_plane: [0.5235987755982988, 5.759586531581287], points: 6}
  - circle: {bend_angle: max, bending_plane: [0.0, 5.235987755982989], points: 6}
  - bend: {bend_angle: 0.0, bending_plane: 0.0, arc_length: 0.078}  # straight, shorter
  - bend: {bend_angle: 0.3, bending_plane: 0.0, arc_length: 0.078}
  - bend: {bend_angle: 0.3, bending_plane: 2.0943951023931953, arc_length: 0.078}
  - bend: {bend_angle: 0.3, bending_plane: 4.1887902047863905, arc_length: 0.078}
  - bend: {bend_angle: 0.0, bending_plane: 0.0, arc_length: 0.092}  # straight, longer
  - bend: {bend_angle: 0.3, bending_plane: 1.0471975511965976, arc_length: 0.092}
  - bend: {bend_angle: 0.3, bending_plane: 3.141592653589793, arc_length: 0.092}
  - bend: {bend_angle: 0.3, bending_plane: 5.235987755982989, arc_length: 0.092}
  - bend: {bend_angle: 0.0, bending_plane: 0.0}                     # back to straight
