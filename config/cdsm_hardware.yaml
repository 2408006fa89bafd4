# cdsm_ros parameters for real hardware: ODrive CANSimple 0.6 drives on SocketCAN can0.
# Same format and keys as cdsm.yaml (the robot block is a copy of it); SI units throughout.
# Bring the link up first, e.g.:  sudo ip link set can0 up type can bitrate 1000000
# Configure each drive's node id (1, 2, 3), its cyclic rates (encoder 10 ms, heartbeat
# 100 ms) and its own velocity/current limits with the vendor tool: velocity_limit 0 below
# keeps them. The drives stay idle until ~/enable.
# The actuator node refuses to start if the worst-case bus load exceeds max_bus_load.
/**:
  ros__parameters:
    # --- robot geometry (kinematics) ---------------------------------------------------------
    robot:
      section_count: 1                 # number of constant-curvature sections, >= 1
      cable_offset: [0.020]            # m, distance d of the cables from the backbone, per section
      # rad, angle of each cable around the backbone from the base x axis, three per section,
      # section-major (pi/2, 7pi/6, 11pi/6: the paper's eqs. 4-6)
      cable_angles: [1.5707963267948966, 3.6651914291880923, 5.759586531581287]
      # names of the cables in sensor_msgs/JointState, section-major, 3 per section
      cable_names: [cable_1, cable_2, cable_3]
      backbone_samples: 20             # poses per section in the backbone path, >= 1
    base_frame: cdsm_base              # frame of the manipulator base (REP 103: z along the
    tip_frame: cdsm_tip                #   straight backbone), and of the tip
    # --- actuation: motors on CAN, one motor per cable, same order as robot.cable_names ------
    actuation:
      interface: socketcan             # python-can interface: virtual | socketcan | ...
      channel: can0                    # CAN channel (virtual channel name, or can0/vcan0)
      bitrate: 1000000                 # bit/s (for the bus-load budget; socketcan sets its own)
      protocol: odrive_cansimple       # motor protocol module
      node_ids: [1, 2, 3]              # CAN node id of each motor
      motor_names: [motor_1, motor_2, motor_3]
      simulate: false                  # real drives on the bus
      enable_on_start: false           # drives stay idle until `ros2 service call ~/enable`
      control_rate: 100.0              # Hz, setpoint send rate
      thread_priority: 0               # 1-99: SCHED_FIFO control threads (needs rtprio); 0: off
      switch_interval: 0.0005          # s, longest wait for the GIL (Python's is 0.005); 0: its own
      # safety: a drive that faults, reports a state other than the commanded one, or sends
      # no encoder frame (feedback_timeout) or no heartbeat (heartbeat_timeout) for longer
      # puts the whole robot in its safe state; recovery: ~/clear_errors, then ~/enable
      feedback_timeout: 0.5            # s, longest silence of a drive's encoder frames
      heartbeat_timeout: 0.5           # s, longest silence of a drive's heartbeats
      on_fault: idle                   # safe state: idle (all drives) | hold (healthy ones hold)
      # spool mapping: L = rest_length - winding_sign * spool_radius * (angle - zero_angle)
      spool_radius: [0.010, 0.010, 0.010]  # m
      winding_sign: [1.0, 1.0, 1.0]    # +1: a positive angle winds the cable (shortens it)
      rest_length: [0.085, 0.085, 0.085]   # m, cable length at the zero angle
      zero_angle: [0.0, 0.0, 0.0]      # rad
      angle_min: [-2.0, -2.0, -2.0]    # rad, allowed motor angles
      angle_max: [2.0, 2.0, 2.0]       # rad
      # cyclic feedback the drives send (ODrive: <axis>.config.can.encoder_msg_rate_ms and
      # heartbeat_msg_rate_ms); used for the bus-load budget and by the simulator
      encoder_rate: 100.0              # Hz, Get_Encoder_Estimates per motor
      heartbeat_rate: 10.0             # Hz, Heartbeat per motor
      max_bus_load: 0.5                # refuse a worst-case bus load above this fraction
      velocity_limit: 0.0              # rad/s, sent with Set_Limits on enable (0: keep drive's)
      current_limit: 10.0              # A, sent with velocity_limit
      accel_limit: 200.0               # rad/s^2, simulated drives only
      send_timeout: 0.01               # s, timeout of each CAN send
      diagnostics_period: 1.0          # s, period of /diagnostics
    # --- workspace ---------------------------------------------------------------------------
    workspace:
      samples: 200000                  # actuator-space samples
      seed: 0                          # RNG seed (reproducible statistics)
      voxel_size: 0.002                # m, edge of the occupancy voxels
