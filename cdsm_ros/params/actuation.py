"""The ``actuation.*`` parameters: CAN bus, drives, spool mapping, safety timeouts.

:class:`cdsm_ros.actuation.config.ActuationConfig` takes its defaults and its range checks
from here; the defaults are the ``actuation:`` block of config/cdsm.yaml (a test checks it),
so that no parameters at all run the simulated robot.
"""

from __future__ import annotations

from cdsm_ros.params.spec import Param, PER_MOTOR, Spec

#: The ``actuation.*`` parameters. All read-only (the CAN set-up and the spool mapping need a
#: restart), but for ``zero_angle`` on the actuator node, which ``~/zero`` stores there.
ACTUATION = Spec('actuation', 'actuation.', [
    Param('actuation.interface', 'str', 'virtual',
          'python-can interface: virtual | socketcan | ...', read_only=True),
    Param('actuation.channel', 'str', 'cdsm_sim',
          'CAN channel (virtual channel name, or can0 / vcan0)', read_only=True),
    Param('actuation.bitrate', 'int', 1000000,
          'CAN bitrate (bus-load budget; socketcan sets its own)', 'bit/s', 1, 8000000,
          read_only=True),
    Param('actuation.protocol', 'str', 'odrive_cansimple', 'motor protocol module',
          read_only=True),
    Param('actuation.node_ids', 'int[]', (1, 2, 3), 'CAN node id of each motor',
          minimum=0, maximum=63, read_only=True, length=PER_MOTOR),
    Param('actuation.motor_names', 'str[]', ('motor_1', 'motor_2', 'motor_3'),
          'motor names (JointState names), distinct', read_only=True, length=PER_MOTOR),
    Param('actuation.simulate', 'bool', True,
          'run the motor simulator in this process on interface/channel', read_only=True),
    Param('actuation.enable_on_start', 'bool', True,
          'activate enables the drives (closed loop; false: activate leaves them idle '
          'until ~/enable)', read_only=True),
    Param('actuation.control_rate', 'float', 100.0,
          'control loop rate (safety checks; setpoints per second on average: commands go '
          'out at once within it)', 'Hz', 0.1, 1000.0, read_only=True),
    Param('actuation.thread_priority', 'int', 0,
          'SCHED_FIFO priority of the control loop, CAN receive, simulator and executor '
          "threads (as ros2_control's thread_priority); 0: normal scheduling. Needs root, "
          'CAP_SYS_NICE or an rtprio limit, else a warning', '', 0, 99, read_only=True),
    Param('actuation.switch_interval', 'float', 0.0005,
          "longest a thread of the actuator's process waits for Python's GIL while another "
          'runs (sys.setswitchinterval, while the actuation runs): a late control tick waits '
          "that long; 0: the interpreter's (5 ms)", 's', 0.0, 0.005, read_only=True),
    Param('actuation.feedback_timeout', 'float', 0.5,
          'a motor without an encoder frame for longer is stale, and the robot goes safe; '
          'at least two periods of encoder_rate', 's', 0.001, 60.0, read_only=True),
    Param('actuation.heartbeat_timeout', 'float', 0.5,
          'a motor without a heartbeat (its state and errors) for longer is stale, and the '
          'robot goes safe; at least two periods of heartbeat_rate', 's', 0.001, 60.0,
          read_only=True),
    Param('actuation.on_fault', 'str', 'idle',
          'safe state on any drive fault, silence or wrong state: idle (every drive idle) | '
          'hold (healthy drives hold their position, the others idle)', read_only=True),
    Param('actuation.spool_radius', 'float[]', (0.010, 0.010, 0.010),
          'spool radius of each motor, > 0', 'm', read_only=True, length=PER_MOTOR),
    Param('actuation.winding_sign', 'float[]', (1.0, 1.0, 1.0),
          '+1: a positive angle winds the cable (shortens it), or -1', read_only=True,
          length=PER_MOTOR),
    Param('actuation.rest_length', 'float[]', (0.085, 0.085, 0.085),
          'cable length at the zero angle', 'm', read_only=True, length=PER_MOTOR),
    Param('actuation.zero_angle', 'float[]', (0.0, 0.0, 0.0),
          'motor angle of the rest length (~/zero stores the current angles here)', 'rad',
          read_only=True, length=PER_MOTOR),
    Param('actuation.angle_min', 'float[]', (-2.0, -2.0, -2.0),
          "lowest allowed motor angle, absolute (the drive's encoder frame)", 'rad',
          read_only=True, length=PER_MOTOR),
    Param('actuation.angle_max', 'float[]', (2.0, 2.0, 2.0),
          "highest allowed motor angle, absolute (the drive's encoder frame)", 'rad',
          read_only=True, length=PER_MOTOR),
    Param('actuation.encoder_rate', 'float', 100.0,
          'cyclic encoder feedback rate of each drive (bus-load budget, simulator; '
          'motor_states and cable_lengths follow it)', 'Hz',
          0.1, 1000.0, read_only=True),
    Param('actuation.heartbeat_rate', 'float', 10.0,
          'cyclic heartbeat rate of each drive (bus-load budget, simulator)', 'Hz',
          0.1, 1000.0, read_only=True),
    Param('actuation.max_bus_load', 'float', 0.5,
          'refuse configurations above this worst-case bus load (a fraction of the bitrate)',
          '', 0.01, 1.0, read_only=True),
    Param('actuation.velocity_limit', 'float', 20.0,
          "drive velocity limit sent on enable; 0: keep the drive's own", 'rad/s',
          0.0, 1.0e4, read_only=True),
    Param('actuation.current_limit', 'float', 10.0,
          'drive current limit sent with velocity_limit', 'A', 0.0, 1.0e3, read_only=True),
    Param('actuation.accel_limit', 'float', 200.0, 'simulated drives: acceleration limit',
          'rad/s^2', 0.001, 1.0e6, read_only=True),
    Param('actuation.send_timeout', 'float', 0.01, 'timeout of each CAN send', 's',
          0.0001, 1.0, read_only=True),
    Param('actuation.diagnostics_period', 'float', 1.0, 'period of /diagnostics', 's',
          0.01, 60.0, read_only=True),
], notes='The spool mapping: L = rest_length - winding_sign * spool_radius * (angle - '
         'zero_angle); with `angle_min`/`angle_max` it also fixes the cable length range. '
         'actuator_node declares them all (`zero_angle` writable by the node itself, for '
         '`~/zero`), motor_sim_node those of the simulator, trial_runner those of the limits, '
         "tip_controller those of the limits (its spool mapping follows the actuator's "
         "values), workspace_node the spool mapping (it follows the actuator's values), "
         "tracker_sim_node the true robot's motor names and spool mapping.")
