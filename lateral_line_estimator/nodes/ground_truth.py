"""
The ``ground_truth`` node: publish a flume rig's set points as the bags' ground truth.

For a lab recording its own flume sessions (``lateral-line dataset``, ``evaluate
--bag``): the rig's operator, or a script driving the rig, sets this node's parameters
whenever the rig moves (``ros2 param set /fish1/ground_truth alpha 0.349``, ``... flow_on
true``), and ``ros2 bag record`` records its two topics next to the driver's:

- ``ground_truth/relative_states`` (std_msgs/Float64MultiArray): the seven parameters
  ``d, A, f, phi, alpha, beta, gamma`` in the layout of the estimator's
  ``relative_states``, SI units (m, rad, Hz), standard deviations 0;
- ``ground_truth/flow_on`` (std_msgs/Bool): ``flow_on``.

Both are reliable, keep last 10, as ``lateral-line record`` writes them (docs/bags.md),
and transient local, so a recorder started later gets the current set points at once.
The node publishes once at start, at once after every change (rclpy applies the
parameters of a ``SetParameters`` request one by one, each a message), and again every
``publish_period_s``: a bag's frames get the
last truth logged at or before their stamps, so the truth must come before the frames
it labels and keep coming while the session runs. docs/datasets.md has the parameters.
"""

from functools import partial
import sys

from lateral_line_estimator.estimation.estimator import Estimate, EstimateSet
from lateral_line_estimator.layout import NOMINAL, STATE_SPECS, STATES
from lateral_line_estimator.nodes.estimate_messages import relative_states_message
from lateral_line_estimator.nodes.parameters import declare_parameters, NodeParameter
from lateral_line_estimator.nodes.run import run_node
from lateral_line_estimator.offline.bagio import FLOW_ON_TOPIC, GROUND_TRUTH_TOPIC
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool, Float64MultiArray

#: Bounds of each state's set point, SI: far outside the study's grids, inside what a rig
#: can hold (a metre of vertical distance, a tail beat up to 10 Hz, any angle: +-3.2 rad
#: takes +-pi).
_SET_POINT_BOUNDS = {'d': (-1.0, 1.0), 'f': (0.0, 10.0)}
_ANGLE_BOUNDS = (-3.2, 3.2)

#: Every parameter; all apply at run time (the point of the node). config/params.yaml
#: holds the defaults.
PARAMETERS = (
    *(NodeParameter(state, float(getattr(NOMINAL, state)),
                    f'{STATE_SPECS[state].description}, {STATE_SPECS[state].unit}',
                    _SET_POINT_BOUNDS.get(state, _ANGLE_BOUNDS), runtime=True)
      for state in STATES),
    NodeParameter('flow_on', False, 'the flow (and the leader) runs: false during the '
                                    'still-water lead-in the tare needs', runtime=True),
    NodeParameter('publish_period_s', 0.5, 'publish the set points again this often (s), '
                                           'besides at once on every change', (0.01, 60.0),
                  runtime=True),
)

TRUTH_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)


class GroundTruthNode(Node):
    """Publishes its parameters as ``ground_truth/relative_states`` and ``flow_on``."""

    def __init__(self, **node_options):
        super().__init__('ground_truth', **node_options)
        self._values = {}
        self._values.update(declare_parameters(self, PARAMETERS, {
            parameter.name: partial(self._values.__setitem__, parameter.name)
            for parameter in PARAMETERS}))
        self._states_publisher = self.create_publisher(Float64MultiArray, GROUND_TRUTH_TOPIC,
                                                       TRUTH_QOS)
        self._flow_publisher = self.create_publisher(Bool, FLOW_ON_TOPIC, TRUTH_QOS)
        self._timer = self.create_timer(self._values['publish_period_s'], self.publish)
        self.add_post_set_parameters_callback(self._changed)
        self.publish()

    def _truth(self):
        return EstimateSet(0, {state: Estimate(self._values[state], 0.0) for state in STATES})

    def _changed(self, parameters):
        # rclpy runs the newest post-set callback first, before the appliers: take the
        # changed values here.
        self._values.update({item.name: item.value for item in parameters})
        period_ns = round(self._values['publish_period_s'] * 1e9)
        if period_ns != self._timer.timer_period_ns:
            # A new period counts from now, not from the last call of the old one.
            self._timer.timer_period_ns = period_ns
            self._timer.reset()
        self.get_logger().info(
            'set points: ' + ', '.join(f'{item.name} {item.value}' for item in parameters))
        self.publish()

    def publish(self):
        """Publish the set points and the flow now."""
        self._states_publisher.publish(relative_states_message(self._truth()))
        self._flow_publisher.publish(Bool(data=bool(self._values['flow_on'])))


def main(args=None):
    """Publish until SIGINT or SIGTERM; a bad parameter exits with 1."""
    return run_node('ground_truth', GroundTruthNode, args)


if __name__ == '__main__':
    sys.exit(main())
