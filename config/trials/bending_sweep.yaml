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
#     tip: [x, y, z] or {position: [x, y, z], orientation: [qx, qy, qz, qw]}   solved by
#                                     IK into cable lengths (from the previous step's)
#     tip_path: [[x, y, z], ...] or {circle: {center, radius, angle: [from, to], points}}
# Every target is checked against actuation.angle_min/max, the spool length range and the PCC
# model before anything moves; a refusal names the step, the field, the value and the rule
# (an unreachable tip: the nearest reachable one, its distance and the limit that binds).
name: bending_sweep
description: Bend angle from 0 to the largest the limits allow, in bending plane 0 (Fig. 8a).
ramp_time: 0.5
hold_time: 1.0
steps:
  - bending_sweep:
      bend_angle: [0.0, max]
      bending_plane: 0.0
      points: 8
  - bend: {bend_angle: 0.0, bending_plane: 0.0}    # back to straight
