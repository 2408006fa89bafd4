"""kinematics_node: cable lengths -> PCC tip pose, backbone, configuration, markers and TF.

Subscribes ``cable_lengths`` (sensor_msgs/JointState, metres, named by ``robot.cable_names``)
and publishes, stamped with the stamp of the input (the node clock's time when the input
carries none): ``tip_pose`` (PoseStamped), ``backbone`` (Path), ``configuration``
(JointState with ``section_<k>/<field>`` entries) and ``markers`` (MarkerArray), all in
``base_frame``; and, with ``publish_tf`` (the default) where tf2_msgs can be imported,
``base_frame -> section_1 -> ... -> section_N`` on ``/tf`` with the same stamp and
``section_N -> tip_frame`` (identity) on ``/tf_static`` (see :mod:`cdsm_ros.ros.tf`). Every
frame id carries ``frame_prefix`` (``arm1/`` -> ``arm1/cdsm_base``). Input the model refuses
publishes nothing and logs a throttled warning. Cable lengths far outside what the robot
can have (relative to its cable offset d and bend angles, see
:mod:`cdsm_ros.kinematics.length_scale`), typically millimetres sent as metres, are still
computed where the geometry is valid, with a warning that names the likely unit mistake, at
most once per ``WARN_PERIOD`` per distinct cause.

At rest the actuator sends the same measured lengths at its control rate: an input
bit-identical to the previous accepted one (same model and frames) is not computed again,
its outputs are only restamped (:attr:`KinematicsNode.last_outputs` stays the same object),
so every subscriber still gets one message per input with the input's stamp. Each output is
built and published only while its topic has a subscriber (the backbone is not even sampled
without a ``backbone`` or ``markers`` subscriber; a volatile subscriber never gets
messages from before it matched, so this changes nothing it can see), and while no output
has one the node does not even take ``cable_lengths`` (a lazy subscription, as
image_pipeline's nodes have): the publishers' matched events subscribe it when the first
subscriber of any output comes (its first message follows the next input) and unsubscribe
it when the last goes. Refusals and unit warnings are therefore only logged while
something listens to the outputs.

Changing the geometry at run time (``robot.*``, ``base_frame``, ``tip_frame``,
``frame_prefix``): a set of several parameters at once (SetParametersAtomically) is applied
whole or refused whole. One parameter at a time, as ``ros2 param load`` and ``ros2 param
set`` send them, is **staged**: accepted if its own value is valid (type, range, a length a
consistent set can have), and applied together with the other staged values as soon as the
staged set is consistent; until then the last consistent model keeps running and a warning
says what is pending (:attr:`KinematicsNode.pending`), and every further change of these
parameters joins the staged set. So a file that changes the section count loads in any
order. A value invalid on its own is refused with the reason. ``publish_tf`` is not staged.
"""

from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Dict, List, Optional

from geometry_msgs.msg import PoseStamped, TransformStamped
from nav_msgs.msg import Path
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from cdsm_ros import topics
from cdsm_ros.kinematics.cables import CABLES_PER_SECTION, PAPER_CABLE_ANGLES
from cdsm_ros.kinematics.length_scale import check_length_scale, UnitMistake
from cdsm_ros.kinematics.model import ForwardResult, RobotModel
from cdsm_ros.kinematics.pcc import backbone_transforms
from cdsm_ros.params import FRAMES
from cdsm_ros.ros.conversions import configuration_msg, joint_positions, path_msg
from cdsm_ros.ros.conversions import pose_stamped, robot_markers, stamp_is_zero
from cdsm_ros.ros.node_support import robot_parameter_docs, spec_parameter_docs
from cdsm_ros.ros.parameters import declare_robot_parameters, declare_spec
from cdsm_ros.ros.runtime import run
from cdsm_ros.ros.tf import frame_problem, FrameNames, frames_problem, load_tf_message
from cdsm_ros.ros.tf import NO_TF_HINT, section_tf, static_tf, TfBroadcaster

WARN_PERIOD = 2.0       # s between repeated warnings about refused input
PENDING_PERIOD = 10.0   # s between reminders that a staged parameter set is pending

#: Parameters that make up the model and its frames: changed together (staged, see above).
FRAME_PARAMETERS = ('base_frame', 'tip_frame', 'frame_prefix')


@dataclass(eq=False)
class Outputs:
    """The model's result for one input and its messages, built when first published.

    ``header`` (frame ``base_frame``) is the header object of ``tip``, ``path`` (and of its
    every pose), ``config`` and ``markers``: setting its stamp restamps them all. Each of
    ``tf`` has a header of its own (its parent frame).
    """

    key: bytes                      # the input lengths' bytes
    model: RobotModel               # the model and frames it was computed with
    frames: FrameNames
    result: ForwardResult           # its backbone sampled once a path or markers are asked
    mistake: Optional[UnitMistake]  # what unit mistake the lengths look like (None: none)
    header: Header
    tip: Optional[PoseStamped] = None
    path: Optional[Path] = None
    config: Optional[JointState] = None
    tf: Optional[List[TransformStamped]] = None
    markers: Optional[MarkerArray] = None


class KinematicsNode(Node):
    """Run the forward model on every ``cable_lengths`` message."""

    #: Its executor (:func:`~cdsm_ros.ros.runtime.node_executor`): it wakes at the input
    #: rate (the actuator's 100 Hz), and at rest the executor is most of its cost.
    EXECUTOR = staticmethod(EventsExecutor)

    def __init__(self, **kwargs) -> None:
        super().__init__('kinematics_node', **kwargs)
        params = declare_robot_parameters(self)
        params.update(declare_spec(self, FRAMES, FRAME_PARAMETERS))
        self._publish_tf = declare_spec(self, FRAMES, ['publish_tf'])['publish_tf']
        self._group = frozenset(params)          # the staged parameters (see the module doc)
        self._params = params                    # the consistent set in use
        self._staged: Dict[str, object] = {}     # accepted, waiting for a consistent set
        self.pending = ''                        # why the staged set is not applied ('' none)
        self._model = RobotModel.from_params(params)      # bad start-up values raise here
        problem = frames_problem(params, self._model.geometry.n_sections)
        if problem:
            raise ValueError(problem)
        self._frames = FrameNames.from_params(params, self._model.geometry.n_sections)
        self._input: Optional[Subscription] = None     # cable_lengths, while listened to
        self._pub_tip = self._output(PoseStamped, topics.TIP_POSE)
        self._pub_path = self._output(Path, topics.BACKBONE)
        self._pub_config = self._output(JointState, topics.CONFIGURATION)
        self._pub_markers = self._output(MarkerArray, topics.MARKERS)
        self._tf_type = load_tf_message()
        self._tf: Optional[TfBroadcaster] = None
        if self._publish_tf and self._tf_type is None:
            self.get_logger().warning(NO_TF_HINT)
        self._update_tf()
        self._watch()
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        self.refused = 0        # count of refused inputs
        self.last_refusal = ''  # reason of the latest refusal
        self.unit_warnings = 0          # inputs that looked given in the wrong unit
        self.last_unit_warning = ''     # the latest such warning
        self._unit_warned: Dict[str, float] = {}    # cause -> monotonic time last logged
        self._last: Optional[Outputs] = None        # the latest accepted input's outputs
        self.get_logger().info(
            f'{self._model.geometry.n_sections} section(s), cables {self._model.cable_names}, '
            f'd = {self._model.geometry.cable_offset.tolist()} m, frames {self._frames.base} '
            f'-> {self._frames.tip}, TF {"on" if self._tf else "off"}')

    @property
    def model(self) -> RobotModel:
        """The model in use (the last consistent parameter set)."""
        return self._model

    @property
    def frames(self) -> FrameNames:
        """The frame ids in use, prefix included."""
        return self._frames

    @property
    def tf_enabled(self) -> bool:
        """True while TF is broadcast (``publish_tf`` and tf2_msgs importable)."""
        return self._tf is not None

    @property
    def staged(self) -> Dict[str, object]:
        """Parameter values accepted but not applied yet (empty when none is pending)."""
        return dict(self._staged)

    # --- outputs ------------------------------------------------------------------------------

    def _output(self, msg_type, topic: str) -> Publisher:
        return self.create_publisher(
            msg_type, topic, 10,
            event_callbacks=PublisherEventCallbacks(matched=lambda _: self._watch()))

    @property
    def listened(self) -> bool:
        """True while some output (a topic or /tf) has a subscriber."""
        pubs = (self._pub_tip, self._pub_path, self._pub_config, self._pub_markers)
        return any(p.get_subscription_count() > 0 for p in pubs) or \
            (self._tf is not None and self._tf.subscribed)

    @property
    def taking_input(self) -> bool:
        """True while the node subscribes ``cable_lengths`` (see the module docstring)."""
        return self._input is not None

    def _watch(self) -> None:
        """Subscribe cable_lengths while an output is listened to, else unsubscribe it."""
        wanted = self.listened
        if wanted and self._input is None:
            self._input = self.create_subscription(JointState, topics.CABLE_LENGTHS,
                                                   self._on_lengths, 10)
        elif not wanted and self._input is not None:
            self.destroy_subscription(self._input)
            self._input = None

    def _on_lengths(self, msg: JointState) -> None:
        lengths = None
        try:
            lengths = joint_positions(msg, self._model.cable_names)
            out = self._outputs(lengths)
        except ValueError as exc:
            if lengths is not None:
                self._report_units(self._units_mistake(lengths))
            self.refused += 1
            self.last_refusal = str(exc)
            self.get_logger().warning(f'cable_lengths refused, nothing published: {exc}',
                                      throttle_duration_sec=WARN_PERIOD)
            return
        self._report_units(out.mistake)
        if self.pending:
            self.get_logger().warning(f'parameter change pending: {self.pending}',
                                      throttle_duration_sec=PENDING_PERIOD)
        out.header.stamp = self.get_clock().now().to_msg() if stamp_is_zero(msg.header.stamp) \
            else msg.header.stamp
        # Each message is built on the first input that has a subscriber for it; a topic
        # nobody subscribes gets nothing (a volatile subscriber that comes later would not
        # get past messages anyway), and a repeated input only restamps what was built.
        g = self._model.geometry
        wants_path = self._pub_path.get_subscription_count() > 0
        wants_markers = self._pub_markers.get_subscription_count() > 0
        if self._pub_tip.get_subscription_count() > 0:
            if out.tip is None:
                out.tip = pose_stamped(out.result.tip, out.header)
            self._pub_tip.publish(out.tip)
        if (wants_path or wants_markers) and out.result.backbone is None:
            # Sampled only for a backbone or markers subscriber (for the tip alone it is a
            # third of the model's cost per input), from the configuration already solved.
            out.result = out.result._replace(backbone=backbone_transforms(
                out.result.config, out.model.backbone_samples))
        result = out.result
        if wants_path:
            if out.path is None:
                out.path = path_msg(result.backbone, out.header)
            self._pub_path.publish(out.path)
        if self._pub_config.get_subscription_count() > 0:
            if out.config is None:
                out.config = configuration_msg(result.config, out.header)
            self._pub_config.publish(out.config)
        if self._tf is not None and self._tf.subscribed:
            if out.tf is None:
                out.tf = section_tf(result.config, out.header, self._frames)
            for transform in out.tf:        # each has its own header (its parent frame)
                transform.header.stamp = out.header.stamp
            self._tf.send(out.tf)
        if wants_markers:                                       # markers are the costly part
            if out.markers is None:
                out.markers = robot_markers(result.backbone, result.section_ends,
                                            g.cable_offset, g.cable_angles,
                                            self._model.backbone_samples, out.header)
            self._pub_markers.publish(out.markers)

    @property
    def last_outputs(self) -> Optional[Outputs]:
        """The model's result and messages for the latest accepted input (None: none yet)."""
        return self._last

    def _outputs(self, lengths: np.ndarray) -> Outputs:
        """Return the outputs of ``lengths``: the last ones if they are bit-identical.

        A suite at rest sends the same measured lengths at the control rate; the model in use
        gives them the same result, so it is computed once (raises ValueError if refused).
        """
        key = lengths.tobytes()
        last = self._last
        if last is not None and last.key == key and last.model is self._model \
                and last.frames is self._frames:
            return last
        result = self._model.forward(lengths, backbone=False)      # sampled when asked for
        self._last = Outputs(key, self._model, self._frames, result,
                             self._units_mistake(lengths, result.config.bend_angle),
                             Header(frame_id=self._frames.base))
        return self._last

    def _units_mistake(self, lengths, bend_angle=None) -> Optional[UnitMistake]:
        """Return the unit mistake ``lengths`` look like (None: they look right).

        Parameters
        ----------
        lengths : numpy.ndarray, shape (n_cables,)
            The input cable lengths [m].
        bend_angle : numpy.ndarray, shape (n_sections,), optional
            Their bend angles [rad] (None when the model refused them).
        """
        return check_length_scale(lengths, self._model.geometry.cable_offset,
                                  bend_angle=bend_angle)

    def _report_units(self, mistake: Optional[UnitMistake]) -> None:
        """Count an input that looks given in mm; warn once per WARN_PERIOD per cause."""
        if mistake is None:
            return
        self.unit_warnings += 1
        self.last_unit_warning = mistake.message(
            lambda u: f'lengths in {u} ({topics.CABLE_LENGTHS} is in metres)')
        now = time.monotonic()
        last = self._unit_warned.get(mistake.cause)
        if last is None or now - last >= WARN_PERIOD:
            self._unit_warned[mistake.cause] = now
            self.get_logger().warning(self.last_unit_warning)

    def _update_tf(self) -> None:
        """Create or destroy the TF publishers as ``publish_tf`` says; send the static part."""
        wanted = self._publish_tf and self._tf_type is not None
        if wanted and self._tf is None:
            self._tf = TfBroadcaster(self, self._tf_type, on_matched=lambda _: self._watch())
        elif not wanted and self._tf is not None:
            self._tf.destroy()
            self._tf = None
            self._watch()                   # /tf may have been the only output listened to
        if self._tf is not None:
            header = Header(stamp=self.get_clock().now().to_msg())
            self._tf.send_static(static_tf(header, self._frames))

    # --- parameters ---------------------------------------------------------------------------

    def _candidate(self, changes: List[Parameter]) -> Dict[str, object]:
        """Return the group's values if ``changes`` were accepted: in use, staged, changes."""
        params = dict(self._params)
        params.update(self._staged)
        params.update({p.name: p.value for p in changes})
        return params

    @staticmethod
    def _inconsistency(params: Dict[str, object]) -> Optional[str]:
        """Say why ``params`` (a whole group) is not a usable set; None if it is."""
        try:
            model = RobotModel.from_params(params)
        except (ValueError, TypeError) as exc:
            return str(exc)
        return frames_problem(params, model.geometry.n_sections)

    def _own_problem(self, param: Parameter) -> Optional[str]:
        """Say what is wrong with one parameter's value on its own; None if nothing.

        The value is checked in the simplest set around it that could be consistent (the
        section count its length implies, the paper's cables and 20 mm otherwise), so the
        reason is about this value, never about the other parameters.
        """
        name, value = param.name, param.value
        if name in FRAME_PARAMETERS:
            return frame_problem(name, value)
        sections = {
            'robot.section_count': lambda v: v,
            'robot.cable_offset': len,
            'robot.cable_angles': lambda v: len(v) / CABLES_PER_SECTION,
            'robot.cable_names': lambda v: len(v) / CABLES_PER_SECTION,
        }
        if name not in sections:                    # robot.backbone_samples
            return self._inconsistency({**self._params, name: value})
        try:
            n = sections[name](value)
        except TypeError:
            return f'{name} = {value!r} has the wrong type'
        if name == 'robot.section_count' and (n != int(n) or n < 1):
            return f'{name} = {value!r} is not allowed: it must be an integer >= 1'
        if n != int(n) or n < 1:
            per = 'one' if name == 'robot.cable_offset' else str(CABLES_PER_SECTION)
            return f'{name} has {len(value)} value(s); it needs {per} per section'
        n = int(n)
        around = {
            'robot.section_count': n,
            'robot.cable_offset': [0.02] * n,
            'robot.cable_angles': [float(a) for a in PAPER_CABLE_ANGLES] * n,
            'robot.cable_names': [f'cable_{i + 1}' for i in range(CABLES_PER_SECTION * n)],
            'robot.backbone_samples': self._params['robot.backbone_samples'],
        }
        around[name] = value
        try:
            RobotModel.from_params(around)
        except (ValueError, TypeError) as exc:
            return str(exc)
        return None

    def _validate(self, changes: List[Parameter]) -> SetParametersResult:
        group = [p for p in changes if p.name in self._group]
        if not group:
            return SetParametersResult(successful=True)
        problem = self._inconsistency(self._candidate(group))
        if problem is None:
            return SetParametersResult(successful=True)
        if len(group) > 1:
            return SetParametersResult(successful=False,
                                       reason=f'refused as a whole: {problem}')
        own = self._own_problem(group[0])
        if own is not None:
            return SetParametersResult(successful=False, reason=own)
        return SetParametersResult(successful=True)      # staged by _apply

    def _apply(self, changes: List[Parameter]) -> None:
        for p in changes:
            if p.name == 'publish_tf':
                self._publish_tf = bool(p.value)
                if self._publish_tf and self._tf_type is None:
                    self.get_logger().warning(NO_TF_HINT)
                self._update_tf()
        group = [p for p in changes if p.name in self._group]
        if not group:
            return
        params = self._candidate(group)
        problem = self._inconsistency(params)
        if problem is not None:
            self._staged.update({p.name: p.value for p in group})
            self.pending = (f'staged {sorted(self._staged)}, not applied: {problem}; the '
                            f'model in use is the last consistent one '
                            f'({self._model.geometry.n_sections} section(s))')
            self.get_logger().warning(
                f'{", ".join(f"{p.name} = {p.value!r}" for p in group)} accepted; '
                f'{self.pending}')
            return
        applied = sorted(set(self._staged) | {p.name for p in group})
        self._params, self._staged, self.pending = params, {}, ''
        self._model = RobotModel.from_params(params)
        self._frames = FrameNames.from_params(params, self._model.geometry.n_sections)
        self._update_tf()
        self.get_logger().info(
            f'parameters applied: {applied}; {self._model.geometry.n_sections} section(s), '
            f'frames {self._frames.base} -> {self._frames.tip}')


#: The parameters as the node declares them, for ``kinematics_node --help``.
HELP_PARAMETERS = {'kinematics_node': [*robot_parameter_docs(), *spec_parameter_docs(FRAMES)]}


def main(args=None) -> int:
    """Run kinematics_node (``--help`` for the usage)."""
    return run([KinematicsNode], args, command='kinematics_node')     # on KinematicsNode.EXECUTOR


if __name__ == '__main__':
    raise SystemExit(main())
