"""
The ``estimator`` node: the driver's frames in, relative-state estimates out.

Input (parameter ``input_topics``): ``frame`` (default) subscribes to the driver's
whole-frame ``lateral_line/frame`` (``nodes.frame_message``), one message per frame;
``sensors`` to the nine ``pressure/<sensor>`` topics and ``imu/data_raw``, which is what
bags recorded before the frame topic hold. Thin wiring around the ROS-free core:
:class:`FrameSynchronizer` assembles the driver's per-sensor messages into frames by
exact stamp, or takes a whole frame as it is, through the same hold and withhold rules
(the same frames give the same estimates either way); :class:`OnlineEstimator` turns
each frame into
estimates, and ``estimate_messages`` builds ``relative_estimates`` (stamped, typed:
values, standard deviations and flags per state), ``relative_pose`` and the deprecated
``relative_states``, each published only while it has a subscriber: the first two as
their serialized bytes rewritten in place (``EstimateSerializer``), the last into a
message built once and refilled. Diagnostics go to the absolute ``/diagnostics``.
docs/estimator.md documents topics, parameters, flags and the tare procedure: the tare
must be taken in still water, at start and after every ``tare`` service call; until it
is done every estimate is invalid (NaN in ``relative_states``, variance 1e6 in the pose).
When frames stop for longer than ``max_gap_s`` (a pulled cable), it publishes an estimate
with every state invalid (flag ``NO_FRAMES``) every ``max_gap_s`` until they resume.

Why one frame message: at 50 Hz the per-sensor input cost about ten executor cycles per
frame (each a wait set rebuilt in Python, a take, a deserialisation, a callback), far
more than the estimator's update; benchmarks/README.md has the profile.
"""

from collections import deque
import math
import statistics
import sys
import time
from typing import Callable, NamedTuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from lateral_line_estimator.estimation.bundle import BundleError, load_bundle
from lateral_line_estimator.estimation.estimator import OnlineEstimator
from lateral_line_estimator.estimation.frame_sync import FrameSynchronizer
from lateral_line_estimator.estimation.settings import (DEFAULTS, ESTIMATOR_PARAMETERS,
                                                        EstimatorSettings)
from lateral_line_estimator.frame_record import FRAME_TOPIC, FrameError
from lateral_line_estimator.layout import SENSOR_TOPICS, SENSORS
from lateral_line_estimator.nodes.diagnostics import diagnostic_array, DIAGNOSTICS_TOPIC
from lateral_line_estimator.nodes.estimate_messages import (EstimateSerializer,
                                                            relative_states_message)
from lateral_line_estimator.nodes.frame_message import decode_serialized_frame
from lateral_line_estimator.nodes.matched_publisher import MatchedPublisher
from lateral_line_estimator.nodes.parameters import declare_parameters, NodeParameter
from lateral_line_estimator.nodes.run import run_node
from lateral_line_estimator.paths import default_models_dir
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure, Imu, PointCloud2
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

#: Update latencies kept for the diagnostics' median and maximum.
LATENCY_HISTORY = 500
#: With whole frames nothing waits to be assembled: the timer only watches for a lost
#: stream, this many times per ``max_gap_s``.
WATCHDOG_CHECKS_PER_GAP = 2
#: Seconds between two warnings about malformed frame messages.
BAD_FRAME_LOG_PERIOD_S = 5.0
#: Seconds between two error lines about failed updates, or warnings about restarts.
REPEATED_LOG_PERIOD_S = 10.0
#: Sensor-data QoS (best effort, volatile) with a 1 s queue at 50 Hz instead of 5
#: messages: an executor stalled for 0.1 s (a loaded Pi) would otherwise lose frames.
SENSOR_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)


def stamp_ns(header):
    """Return a std_msgs/Header stamp as integer ns."""
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


class _Output(NamedTuple):
    """One estimate topic: its MatchedPublisher and what it publishes of an EstimateSet."""

    publisher: MatchedPublisher
    build: Callable


class EstimatorNode(Node):
    """Subscribe to the sensors, estimate, publish; see the module docstring."""

    def __init__(self, **node_options):
        super().__init__('estimator', **node_options)
        # The watchdog and the diagnostics run on wall time, so that they go on when a
        # replayed /clock stops; every stamp they publish comes from the node's clock.
        self._steady_clock = Clock(clock_type=ClockType.STEADY_TIME)
        settings = self._declare_parameters()
        models_dir = settings.models_dir or default_models_dir()
        self.bundle = load_bundle(models_dir, states=settings.states or None)
        self.estimator = OnlineEstimator(self.bundle, **settings.estimator_options())
        self.sync = FrameSynchronizer(**settings.sync_options())
        self._serializer = EstimateSerializer(settings.frame_id)
        self._states_message = None
        self._latencies_s = deque(maxlen=LATENCY_HISTORY)
        self._latest = None
        self._last_flagged = {}
        self.input_topics = settings.input_topics
        self.bad_frame_messages = 0
        # Updates that raised: a bug or an input nobody foresaw costs its frame, not the node.
        self.update_errors = 0
        self._update_errors_reported = 0
        self._restarts_reported = 0
        # Monotonic times (s) of the last frame and of the last "no frames" estimate.
        self._last_frame_s = None
        self._last_lost_s = None
        pose_publisher = MatchedPublisher(self, PoseWithCovarianceStamped, 'relative_pose', 10)
        estimates_publisher = MatchedPublisher(self, PointCloud2, 'relative_estimates', 10)
        # Deprecated (no stamp, no flags): kept for one release next to relative_estimates.
        states_publisher = MatchedPublisher(self, Float64MultiArray, 'relative_states', 10)
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                                            10)
        self._outputs = [
            _Output(estimates_publisher, lambda estimate_set:
                    self._serializer.relative_estimates(estimate_set)),
            _Output(pose_publisher, lambda estimate_set:
                    self._serializer.relative_pose(estimate_set)),
            _Output(states_publisher, self._relative_states)]
        if self.input_topics == 'frame':
            # Raw: the frame's bytes are read in place (nodes.frame_message), without
            # rclpy's conversion to a Python message.
            self.create_subscription(PointCloud2, FRAME_TOPIC, self._on_frame, SENSOR_QOS,
                                     raw=True)
            sync_period_s = settings.max_gap_s / WATCHDOG_CHECKS_PER_GAP
        else:
            for sensor, topic in zip(SENSORS, SENSOR_TOPICS):
                self.create_subscription(
                    FluidPressure, f'pressure/{topic}',
                    lambda message, sensor=sensor: self._on_pressure(sensor, message),
                    SENSOR_QOS)
            self.create_subscription(Imu, 'imu/data_raw', self._on_imu, SENSOR_QOS)
            sync_period_s = self.sync.timeout_s / 2
        self.create_service(Trigger, 'tare', self._on_tare)
        self.create_timer(sync_period_s, self._on_sync_timer, clock=self._steady_clock)
        self.publish_rate_hz = settings.publish_rate_hz
        if self.publish_rate_hz > 0:
            self.create_timer(1.0 / self.publish_rate_hz, self._on_publish_timer)
        self._diagnostics_timer = self.create_timer(
            settings.diagnostics_period_s, self._publish_diagnostics, clock=self._steady_clock)
        self.get_logger().info(
            f'estimating {list(self.estimator.states)} with bundle {self.bundle.path}'
            f'{" (trained on simulated data)" if self.bundle.simulated else ""}; '
            f'taring over {self.estimator.settings.tare_samples} samples '
            f'({self.estimator.settings.tare_samples / self.estimator.settings.rate_hz:.1f} s): '
            'keep the water still')

    def _declare_parameters(self):
        """
        Declare every parameter of :data:`ESTIMATOR_PARAMETERS`; return the settings.

        Runtime parameters (``frame_id``, ``diagnostics_period_s``) are applied when
        they change; every other one is read-only, since the bundle, the estimator and
        the synchroniser are built from it once.
        """
        parameters = [NodeParameter(info.name, getattr(DEFAULTS, info.name), info.description,
                                    info.bounds, info.runtime)
                      for info in ESTIMATOR_PARAMETERS]
        values = declare_parameters(self, parameters, {
            'frame_id': self._set_frame_id,
            'diagnostics_period_s': self._set_diagnostics_period})
        return EstimatorSettings.from_parameters(values)

    @property
    def frame_id(self):
        """Return the frame id the estimates are published in."""
        return self._serializer.frame_id

    def _set_frame_id(self, frame_id):
        self._serializer = EstimateSerializer(frame_id)

    def _set_diagnostics_period(self, period_s):
        self._diagnostics_timer.timer_period_ns = int(round(period_s * 1e9))

    def _on_pressure(self, sensor, message):
        self._handle(self.sync.add_pressure(sensor, stamp_ns(message.header),
                                            message.fluid_pressure, time.monotonic()))

    def _on_frame(self, data):
        try:
            frame = decode_serialized_frame(data)
        except FrameError as error:
            self.bad_frame_messages += 1
            self.get_logger().warning(f'{FRAME_TOPIC}: {error} (ignored)',
                                      throttle_duration_sec=BAD_FRAME_LOG_PERIOD_S)
            return
        self._handle(self.sync.add_frame(*frame, time.monotonic()))

    def _on_imu(self, message):
        accel = (message.linear_acceleration.x, message.linear_acceleration.y,
                 message.linear_acceleration.z)
        gyro = (message.angular_velocity.x, message.angular_velocity.y,
                message.angular_velocity.z)
        self._handle(self.sync.add_imu(stamp_ns(message.header), accel, gyro, time.monotonic()))

    def _on_sync_timer(self):
        now_s = time.monotonic()
        self._handle(self.sync.poll(now_s))
        # No frames for max_gap_s: say so, once per max_gap_s, instead of falling silent.
        gap_s = self.estimator.max_gap_ns * 1e-9
        if (self._last_frame_s is not None and now_s - self._last_frame_s > gap_s
                and (self._last_lost_s is None or now_s - self._last_lost_s >= gap_s)):
            self._last_lost_s = now_s
            lost = self.estimator.stream_lost(self.get_clock().now().nanoseconds)
            self._last_flagged = lost.flagged()
            self._publish(lost)

    @property
    def stream_lost(self):
        """Return True while frames have stopped for longer than ``max_gap_s``."""
        return self._last_lost_s is not None

    def _handle(self, frames):
        if frames:
            self._last_frame_s, self._last_lost_s = time.monotonic(), None
        for frame in frames:
            start = time.perf_counter()
            try:
                estimate_set = self.estimator.update(frame)
            except Exception as error:  # noqa: B902 - no frame may stop the estimates
                self._update_failed(error, frame.stamp_ns)
                continue
            if estimate_set is None:  # averaged with the frames to come (a faster board)
                continue
            self._latencies_s.append(time.perf_counter() - start)
            self._latest = estimate_set
            self._last_flagged = self._latest.flagged()
            if self.publish_rate_hz == 0:
                self._publish(self._latest)

    def _update_failed(self, error, stamp_ns):
        """Count and log an update that raised; its frame publishes nothing."""
        self.update_errors += 1
        self.get_logger().error(
            f'estimate update failed on the frame stamped {stamp_ns} ns ({error!r}); '
            f'{self.update_errors} so far, estimating goes on',
            throttle_duration_sec=REPEATED_LOG_PERIOD_S)

    def _on_publish_timer(self):
        if self._latest is not None:
            self._publish(self._latest)
            self._latest = None

    def _publish(self, estimate_set):
        # A message no subscriber has matched reaches nobody: skip building and writing it.
        for publisher, build in self._outputs:
            if publisher.subscriptions:
                publisher.publish(build(estimate_set))

    def _relative_states(self, estimate_set):
        # Refilled, not built anew (cheaper): published before the next call.
        self._states_message = relative_states_message(estimate_set, self._states_message)
        return self._states_message

    def _on_tare(self, request, response):
        self.estimator.request_tare()
        samples = self.estimator.settings.tare_samples
        response.success = True
        response.message = (f'taring over the next {samples} samples '
                            f'({samples / self.estimator.settings.rate_hz:.1f} s): the water '
                            'must be still; estimates are invalid until it is done')
        self.get_logger().info(response.message)
        return response

    def _publish_diagnostics(self):
        counts = self.sync.counts
        latencies_ms = [1e3 * value for value in self._latencies_s]
        new_errors = self.update_errors - self._update_errors_reported
        self._update_errors_reported = self.update_errors
        new_restarts = counts.stream_restarts - self._restarts_reported
        self._restarts_reported = counts.stream_restarts
        rate = self.estimator.sample_rate
        if new_restarts:
            self.get_logger().warning(
                f'frame stamps jumped back by more than max_gap_s {new_restarts} time(s): '
                'a new stream each time (a looped bag, a clock stepped back, or two '
                'publishers on one topic?)', throttle_duration_sec=REPEATED_LOG_PERIOD_S)
        if self.stream_lost:
            level, summary = 'ERROR', 'no frames: is the serial driver running and the cable in?'
        elif new_errors:
            level, summary = 'ERROR', (f'the update failed on {new_errors} frame(s) since the '
                                       'last report (see the log)')
        elif rate.wrong:
            level, summary = 'ERROR', (
                f'frames arrive at {rate.measured_hz:.1f} Hz, the bundle was trained at '
                f'{rate.rate_hz:g} Hz: every state WRONG_RATE (set the board to that rate '
                'or a whole multiple of it, or train a bundle at this one)')
        elif new_restarts:
            level, summary = 'WARN', (f'the stream restarted {new_restarts} time(s) since the '
                                      'last report: its stamps jumped back')
        elif not self.estimator.tared:
            level, summary = 'WARN', ('taring: keep the water still' if self.estimator.taring
                                      else 'not tared')
        elif self._last_flagged:
            level, summary = 'WARN', 'some states flagged'
        else:
            level, summary = 'OK', 'estimating'
        values = {
            'frames_complete': counts.complete,
            'frames_partial': counts.partial,
            'frames_dropped': counts.dropped,
            'late_messages': counts.late_messages,
            'input_topics': self.input_topics,
            'bad_frame_messages': self.bad_frame_messages,
            'update_errors': self.update_errors,
            'stream_gaps': self.estimator.gaps,
            'stream_restarts': counts.stream_restarts,
            'sample_rate_hz': rate.measured_hz if math.isfinite(rate.measured_hz) else 'n/a',
            'samples_filled': self.estimator.filled_samples,
            'frames_merged': self.estimator.decimator.merged_frames,
            'imu_withheld': self.estimator.imu_withheld,
            'sensors_withheld': ' '.join(self.sync.withheld_sensors) or 'none',
            'update_latency_median_ms': statistics.median(latencies_ms) if latencies_ms
            else 'n/a',
            'update_latency_max_ms': max(latencies_ms) if latencies_ms else 'n/a',
            'tare': ('taring' if self.estimator.taring
                     else 'done' if self.estimator.tared else 'none'),
            'bundle': self.bundle.path,
            'trained_on_simulated_data': self.bundle.simulated,
            'states': ' '.join(self.estimator.states),
            'states_flagged': ' '.join(
                f'{state}:{flags.name}' for state, flags in self._last_flagged.items())
            or 'none',
        }
        name = self.get_fully_qualified_name()
        status = {'name': f'{name}: estimator', 'level': level, 'message': summary,
                  'hardware_id': f'{name}: {self.bundle.path}', 'values': values}
        self._diagnostics_publisher.publish(
            diagnostic_array(self.get_clock().now().to_msg(), [status]))


def _report_fatal(error):
    rclpy.logging.get_logger('estimator').fatal(f'cannot start: {error}')


def main(args=None):
    """Run the estimator node; a bad bundle or parameter exits with code 1 and one message."""
    return run_node('estimator', EstimatorNode, args, errors=(BundleError, ValueError),
                    report=_report_fatal)


if __name__ == '__main__':
    sys.exit(main())
