# The twin: a simulated "true robot" and the tracker that watches it (tracker_sim_node), for
# testing without hardware. ROS 2 params-file format, for tracker_sim_node only (the key
# below): `cdsm run --twin config/twin.yaml`, `ros2 launch cdsm_ros cdsm.launch.py
# twin:=config/twin.yaml`, or `ros2 run cdsm_ros tracker_sim_node --ros-args --params-file
# config/cdsm.yaml --params-file config/twin.yaml` (this file wins where both set a value).
# SI units: metres, radians, seconds, hertz.
#
# The true robot is the configured one of config/cdsm.yaml made wrong on purpose, as a real
# robot is (cable routing, spool tolerances, encoder offsets): cable offset, rest lengths and
# spool radii 5 % off and the zero angles a few degrees off; each line says the configured
# value. Open loop (motor angles of the configured model) its tip is about 5 mm from the
# model's tip_pose.
/**/tracker_sim_node:
  ros__parameters:
    robot:
      section_count: 1                 # configured: 1
      cable_offset: [0.021]            # m, configured: [0.020] (+5 %)
      # rad, configured: the same (pi/2, 7pi/6, 11pi/6)
      cable_angles: [1.5707963267948966, 3.6651914291880923, 5.759586531581287]
    actuation:
      motor_names: [motor_1, motor_2, motor_3]   # configured: the same (motor i drives cable i)
      spool_radius: [0.0105, 0.0095, 0.0105]     # m, configured: [0.010, 0.010, 0.010] (+-5 %)
      winding_sign: [1.0, 1.0, 1.0]              # configured: [1.0, 1.0, 1.0]
      rest_length: [0.08925, 0.08925, 0.08925]   # m, configured: [0.085, 0.085, 0.085] (+5 %)
      # rad, configured: [0.0, 0.0, 0.0]; here +3, -2 and +4 degrees
      zero_angle: [0.05235987755982988, -0.03490658503988659, 0.06981317007977318]
    tracker:
      rate: 100.0                      # Hz, measurements per second
      latency: 0.01                    # s, from the moment a pose is true to its publication
      position_noise: 0.0002           # m, standard deviation per coordinate
      orientation_noise: 0.001         # rad, standard deviation per rotation-vector component
      seed: 0                          # noise RNG seed (the same noise every run)
      topic: tip_measured              # geometry_msgs/PoseStamped, in frame_id
      frame_id: tracker                # the tracker's frame (not the robot's base)
      # the pose of the robot base in the tracker frame, x, y, z [m], qx, qy, qz, qw: an
      # overhead tracker looking down, its z axis along the view; the base 0.6 m away along
      # it, 0.1 m and -0.05 m off in x and y, upside down to it (180 deg about x)
      base_to_tracker: [0.1, -0.05, 0.6, 1.0, 0.0, 0.0, 0.0]
